//! Fig. 5 of the paper: the training-time channel ablations, the grid-survival change per arm
//! (left) and the c50 change per direction (right), each measurement beside the paper's.

use super::palette::series_rgb;
use super::{category_index, diverging, e, render, CategoryAxis, DrawResult, Figure, FAMILY};
use crate::grid::Direction;
use crate::EvalError;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// One arm of [`AblationFigure`].
#[derive(Debug, Clone, PartialEq)]
pub struct AblationRow {
    /// Row label.
    pub label: String,
    /// Name that picks the arm's colour ([`super::palette::SeriesKind::of_name`]).
    pub series: String,
    /// Measured grid-survival change (points); `None`: pending.
    pub grid_delta: Option<f64>,
    /// The paper's grid-survival change (points).
    pub paper_grid_delta: f64,
    /// Measured (Δc50 m/s, censored) per direction of [`AblationFigure::directions`]; `None`:
    /// pending.
    pub c50: Vec<Option<(f64, bool)>>,
    /// The paper's Δc50 per direction (m/s).
    pub paper_c50: Vec<f64>,
}

/// Fig. 5: one row per arm, top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct AblationFigure {
    /// The reference's name (the title).
    pub reference: String,
    /// The heat map's columns.
    pub directions: Vec<Direction>,
    /// The arms.
    pub rows: Vec<AblationRow>,
}

const PAPER_GREY: RGBColor = RGBColor(175, 175, 175);
const PENDING_GREY: RGBColor = RGBColor(236, 236, 236);

fn anchored(size: u32, colour: &'static RGBColor, h: HPos) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size).into_font())
        .color(colour)
        .pos(Pos::new(h, VPos::Center))
}

fn signed(v: f64) -> String {
    format!("{v:+.2}").replace('-', "−")
}

impl AblationFigure {
    fn draw_bars<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult {
        let n = self.rows.len();
        let values: Vec<f64> = self
            .rows
            .iter()
            .flat_map(|r| r.grid_delta.into_iter().chain([r.paper_grid_delta]))
            .collect();
        let lo = values.iter().copied().fold(0.0, f64::min);
        let hi = values.iter().copied().fold(0.0, f64::max);
        let pad = (0.3 * (hi - lo)).max(0.5);
        let mut chart = e(ChartBuilder::on(area)
            .caption(
                "Grid-survival change (bars: measured; grey: paper)",
                (FAMILY, 20),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(170)
            .build_cartesian_2d((lo - pad)..(hi + pad), CategoryAxis { n }))?;
        let labels: Vec<String> = self.rows.iter().map(|r| r.label.clone()).collect();
        let yfmt =
            |v: &f64| category_index(*v, n).map_or_else(String::new, |i| labels[n - 1 - i].clone());
        e(chart
            .configure_mesh()
            .disable_y_mesh()
            .x_desc("Δ grid survival (percentage points)")
            .y_labels(n)
            .y_label_formatter(&yfmt)
            .label_style((FAMILY, 16))
            .axis_desc_style((FAMILY, 16))
            .bold_line_style(RGBColor(225, 225, 225))
            .light_line_style(TRANSPARENT)
            .draw())?;
        let colours = series_rgb(&self.rows.iter().map(|r| &r.series).collect::<Vec<_>>());
        let label_at = |v: f64, y: f64, text: String, size: u32, c: &'static RGBColor| {
            let off = 0.02 * (hi - lo + 2.0 * pad);
            if v < 0.0 {
                Text::new(text, (v - off, y), anchored(size, c, HPos::Right))
            } else {
                Text::new(text, (v + off, y), anchored(size, c, HPos::Left))
            }
        };
        for (i, r) in self.rows.iter().enumerate() {
            let y = (n - 1 - i) as f64;
            match r.grid_delta {
                Some(d) => {
                    e(chart.draw_series(std::iter::once(Rectangle::new(
                        [(0.0, y + 0.03), (d, y + 0.36)],
                        colours[i].filled(),
                    ))))?;
                    e(chart.draw_series(std::iter::once(label_at(
                        d,
                        y + 0.2,
                        signed(d),
                        16,
                        &BLACK,
                    ))))?;
                }
                None => {
                    e(chart.draw_series(std::iter::once(Text::new(
                        "pending".to_string(),
                        (0.02 * pad, y + 0.2),
                        anchored(15, &RGBColor(110, 110, 110), HPos::Left),
                    ))))?;
                }
            }
            let p = r.paper_grid_delta;
            e(chart.draw_series(std::iter::once(Rectangle::new(
                [(0.0, y - 0.36), (p, y - 0.03)],
                PAPER_GREY.filled(),
            ))))?;
            e(chart.draw_series(std::iter::once(label_at(
                p,
                y - 0.2,
                format!("paper {}", signed(p)),
                14,
                &RGBColor(100, 100, 100),
            ))))?;
        }
        e(chart.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, -0.5), (0.0, n as f64 - 0.5)],
            BLACK.stroke_width(1),
        ))))?;
        Ok(())
    }

    fn draw_cells<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult {
        let n = self.rows.len();
        let m = self.directions.len();
        let limit = self
            .rows
            .iter()
            .flat_map(|r| {
                r.c50
                    .iter()
                    .flatten()
                    .map(|c| c.0.abs())
                    .chain(r.paper_c50.iter().map(|p| p.abs()))
            })
            .fold(0.1, f64::max);
        let mut chart = e(ChartBuilder::on(area)
            .caption(
                "Δc50 per direction (m/s; negative worse; paper in parentheses; * censored)",
                (FAMILY, 20),
            )
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(10)
            .build_cartesian_2d(CategoryAxis { n: m }, CategoryAxis { n }))?;
        let dirs = &self.directions;
        let xfmt =
            |v: &f64| category_index(*v, m).map_or_else(String::new, |i| dirs[i].short_label());
        e(chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(m)
            .y_labels(n)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&|_| String::new())
            .label_style((FAMILY, 17))
            .draw())?;
        for (i, r) in self.rows.iter().enumerate() {
            let y = (n - 1 - i) as f64;
            for (k, (c, p)) in r.c50.iter().zip(&r.paper_c50).enumerate() {
                let x = k as f64;
                let fill = c.map_or(PENDING_GREY, |(d, _)| diverging(d / limit));
                e(chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    fill.filled(),
                ))))?;
                let (text, size) = match c {
                    Some((d, censored)) => (
                        format!("{}{}", signed(*d), if *censored { "*" } else { "" }),
                        19,
                    ),
                    None => ("pending".to_string(), 14),
                };
                e(chart.draw_series(std::iter::once(Text::new(
                    text,
                    (x, y + 0.14),
                    anchored(size, &BLACK, HPos::Center),
                ))))?;
                e(chart.draw_series(std::iter::once(Text::new(
                    format!("({})", signed(*p)),
                    (x, y - 0.22),
                    anchored(14, &RGBColor(80, 80, 80), HPos::Center),
                ))))?;
            }
        }
        // cell borders, so that pending and near-zero cells keep their shape
        for i in 0..=n {
            let y = i as f64 - 0.5;
            e(chart.draw_series(std::iter::once(PathElement::new(
                vec![(-0.5, y), (m as f64 - 0.5, y)],
                WHITE.stroke_width(2),
            ))))?;
        }
        for k in 0..=m {
            let x = k as f64 - 0.5;
            e(chart.draw_series(std::iter::once(PathElement::new(
                vec![(x, -0.5), (x, n as f64 - 0.5)],
                WHITE.stroke_width(2),
            ))))?;
        }
        Ok(())
    }
}

impl Figure for AblationFigure {
    fn size(&self) -> (u32, u32) {
        (1700, 190 + 95 * self.rows.len() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        e(root.fill(&WHITE))?;
        let root = e(root.titled(
            &format!(
                "Training-time channel ablations against {} (one seed per arm)",
                self.reference
            ),
            (FAMILY, 24),
        ))?;
        let (w, _) = root.dim_in_pixel();
        let (left, right) = root.split_horizontally((w as f64 * 0.43) as u32);
        self.draw_bars(&left)?;
        self.draw_cells(&right)
    }
}

/// Fig. 5: grid-survival change per arm and Δc50 per direction, each beside the paper's;
/// pending arms (no measurement yet) keep their rows with the paper's values only.
pub fn plot_ablation(fig: &AblationFigure, path: &Path) -> Result<(), EvalError> {
    if fig.rows.is_empty() || fig.directions.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "fig",
            reason: "the ablation figure needs at least one arm and one direction".into(),
        });
    }
    for r in &fig.rows {
        if r.c50.len() != fig.directions.len() || r.paper_c50.len() != fig.directions.len() {
            return Err(EvalError::InvalidArgument {
                name: "fig",
                reason: format!(
                    "arm `{}`: one measured and one paper Δc50 per direction are needed",
                    r.label
                ),
            });
        }
    }
    render(fig, path)
}
