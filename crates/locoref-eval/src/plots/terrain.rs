//! The terrain suite's figure (issue 44): per terrain and controller the quick grid's survival
//! (bars; undisturbed survival as a marker) above the tracked speed of the undisturbed episodes.

use super::palette::series_rgb;
use super::{category_index, e, render, CategoryAxis, DrawResult, Figure, FAMILY};
use crate::EvalError;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One controller's row of [`TerrainFigure`]; `None` where a cell is not measured yet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TerrainRow {
    /// Legend label (its colour follows the name, [`super::palette::SeriesKind::of_name`]).
    pub label: String,
    /// Quick-grid survival (%) per terrain.
    pub grid: Vec<Option<f64>>,
    /// Undisturbed survival (%) per terrain.
    pub undisturbed: Vec<Option<f64>>,
    /// Mean realized forward speed of the undisturbed episodes (m/s) per terrain.
    pub speed: Vec<Option<f64>>,
}

/// Survival and tracked speed per terrain (columns) per controller (rows).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TerrainFigure {
    /// Terrain labels, left to right.
    pub terrains: Vec<String>,
    /// The controllers.
    pub rows: Vec<TerrainRow>,
    /// The commanded forward speed (m/s), drawn as a reference line.
    pub commanded_speed: f64,
}

impl TerrainFigure {
    fn check(&self) -> Result<(), EvalError> {
        let n = self.terrains.len();
        let bad = |reason: String| EvalError::InvalidArgument {
            name: "terrain figure",
            reason,
        };
        if n == 0 || self.rows.is_empty() {
            return Err(bad("needs at least one terrain and one row".into()));
        }
        for r in &self.rows {
            if r.grid.len() != n || r.undisturbed.len() != n || r.speed.len() != n {
                return Err(bad(format!(
                    "row `{}` must have {n} values (one per terrain) in grid, undisturbed and speed",
                    r.label
                )));
            }
        }
        Ok(())
    }

    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        speed: bool,
        legend: bool,
    ) -> DrawResult {
        let n = self.terrains.len();
        let m = self.rows.len();
        let values = |r: &TerrainRow| {
            if speed {
                r.speed.clone()
            } else {
                r.grid.clone()
            }
        };
        let top = if speed {
            let hi = self
                .rows
                .iter()
                .flat_map(|r| r.speed.iter().flatten().copied())
                .fold(self.commanded_speed, f64::max);
            1.15 * hi
        } else {
            105.0
        };
        let mut chart = e(ChartBuilder::on(area)
            .caption(
                if speed {
                    "Tracked speed: mean realized forward speed of the undisturbed episodes"
                } else {
                    "Survival: quick grid (bars) and undisturbed episodes (markers)"
                },
                (FAMILY, 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(CategoryAxis { n }, 0.0..top))?;
        let labels = self.terrains.clone();
        let xfmt = |v: &f64| category_index(*v, n).map_or_else(String::new, |i| labels[i].clone());
        e(chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&xfmt)
            .y_desc(if speed {
                "forward speed (m/s)"
            } else {
                "survival (%)"
            })
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .bold_line_style(RGBColor(225, 225, 225))
            .light_line_style(TRANSPARENT)
            .draw())?;
        let reference = if speed { self.commanded_speed } else { 50.0 };
        e(chart.draw_series(DashedLineSeries::new(
            [(-0.5, reference), (n as f64 - 0.5, reference)],
            6,
            4,
            ShapeStyle::from(RGBColor(90, 90, 90)).stroke_width(1),
        )))?;
        let colours = series_rgb(&self.rows.iter().map(|r| &r.label).collect::<Vec<_>>());
        let width = 0.8 / m as f64;
        for (k, r) in self.rows.iter().enumerate() {
            let c = colours[k];
            let x0 = |i: usize| i as f64 - 0.4 + k as f64 * width;
            let bars = values(r)
                .into_iter()
                .enumerate()
                .filter_map(|(i, v)| v.map(|v| (i, v)))
                .map(|(i, v)| Rectangle::new([(x0(i), 0.0), (x0(i) + 0.9 * width, v)], c.filled()))
                .collect::<Vec<_>>();
            let s = e(chart.draw_series(bars))?;
            if legend {
                s.label(r.label.clone()).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled())
                });
            }
            if !speed {
                let marks = r
                    .undisturbed
                    .iter()
                    .enumerate()
                    .filter_map(|(i, v)| v.map(|v| (i, v)))
                    .map(|(i, v)| Circle::new((x0(i) + 0.45 * width, v), 3, BLACK.stroke_width(1)))
                    .collect::<Vec<_>>();
                e(chart.draw_series(marks))?;
            }
        }
        if legend {
            e(chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .label_font((FAMILY, 14))
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(180, 180, 180))
                .draw())?;
        }
        Ok(())
    }
}

impl Figure for TerrainFigure {
    fn size(&self) -> (u32, u32) {
        ((160 * self.terrains.len() as u32).max(900), 1000)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        e(root.fill(&WHITE))?;
        let (a, b) = root.split_vertically(500);
        self.panel(&a, false, true)?;
        self.panel(&b, true, false)
    }
}

/// Draws [`TerrainFigure`] to `path` (PNG or SVG by its extension).
pub fn plot_terrain(fig: &TerrainFigure, path: &Path) -> Result<(), EvalError> {
    fig.check()?;
    render(fig, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_must_match_the_terrains_and_both_formats_are_written() {
        let row = |label: &str, n: usize| TerrainRow {
            label: label.into(),
            grid: vec![Some(80.0); n],
            undisturbed: vec![Some(100.0); n],
            speed: (0..n).map(|i| (i > 0).then_some(0.79)).collect(),
        };
        let mut fig = TerrainFigure {
            terrains: vec!["plane".into(), "slope 10° up".into()],
            rows: vec![row("backbone", 2), row("proposed", 2)],
            commanded_speed: 0.8,
        };
        let dir = locoref_test_support::tempdir::unique_dir("locoref-terrain-figure");
        std::fs::create_dir_all(&dir).unwrap();
        if crate::plots::ensure_font().is_ok() {
            for f in ["terrain.png", "terrain.svg"] {
                plot_terrain(&fig, &dir.join(f)).unwrap();
                assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 1000);
            }
            let svg = std::fs::read_to_string(dir.join("terrain.svg")).unwrap();
            assert!(svg.contains("slope 10° up") && svg.contains("proposed"));
        }
        fig.rows[1].speed.pop();
        let err = plot_terrain(&fig, &dir.join("x.svg"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`proposed`") && err.contains("2 values"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
