//! Figures of the protocols beyond the paper's grid: c50 against push heading (polar), c50
//! against push duration, and recovery time against magnitude.

use super::palette::series_rgb;
use super::{capitalised, e, panel_layout, render, DrawResult, Figure, FAMILY};
use crate::grid::{magnitude_key, Direction, DirectionKind};
use crate::stats::{ResultSet, C50};
use crate::EvalError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One set's c50 at each horizontal heading: (heading in degrees, c50).
type PolarCurve = Vec<(f64, C50)>;

struct PolarFigure {
    names: Vec<String>,
    curves: Vec<PolarCurve>,
    r_max: f64,
}

/// Plot coordinates of heading `deg` at radius `r`: forward up, left to the left (top view).
fn polar_xy(deg: f64, r: f64) -> (f64, f64) {
    let h = deg.to_radians();
    (-r * h.sin(), r * h.cos())
}

impl Figure for PolarFigure {
    fn size(&self) -> (u32, u32) {
        (900, 960)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        e(root.fill(&WHITE))?;
        let r = self.r_max * 1.12;
        let mut chart = e(ChartBuilder::on(root)
            .caption(
                "c50 against push heading (top view, forward up; hollow = censored)",
                (FAMILY, 22),
            )
            .margin(20)
            .build_cartesian_2d(-r..r, -r..r))?;
        let grey = RGBColor(200, 200, 200);
        // rings at whole m/s with their labels, spokes every 45°
        let step = if self.r_max > 6.0 { 2.0 } else { 1.0 };
        let mut ring = step;
        while ring <= self.r_max + 1e-9 {
            let pts: Vec<(f64, f64)> = (0..=120).map(|k| polar_xy(k as f64 * 3.0, ring)).collect();
            e(chart.draw_series(LineSeries::new(pts, grey)))?;
            e(chart.draw_series(std::iter::once(Text::new(
                format!("{ring:.0} m/s"),
                polar_xy(-8.0, ring),
                (FAMILY, 14),
            ))))?;
            ring += step;
        }
        for (k, label) in ["Fwd", "", "Left", "", "Back", "", "Right", ""]
            .iter()
            .enumerate()
        {
            let deg = k as f64 * 45.0;
            e(chart.draw_series(LineSeries::new(
                [(0.0, 0.0), polar_xy(deg, self.r_max)],
                grey,
            )))?;
            if !label.is_empty() {
                let (x, y) = polar_xy(deg, self.r_max * 1.06);
                e(chart.draw_series(std::iter::once(Text::new(
                    label.to_string(),
                    (x - 0.04 * r, y),
                    (FAMILY, 17),
                ))))?;
            }
        }
        let colours = series_rgb(&self.names);
        for (si, (name, curve)) in self.names.iter().zip(&self.curves).enumerate() {
            if curve.is_empty() {
                continue;
            }
            let c = colours[si];
            let mut pts: Vec<(f64, f64)> =
                curve.iter().map(|(h, v)| polar_xy(*h, v.value)).collect();
            if curve.len() > 2 {
                pts.push(pts[0]);
            }
            e(chart.draw_series(LineSeries::new(pts, c.stroke_width(2))))?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
                });
            e(chart.draw_series(curve.iter().map(|(h, v)| {
                let style = if v.censored {
                    c.stroke_width(2)
                } else {
                    c.filled()
                };
                Circle::new(polar_xy(*h, v.value), 5, style)
            })))?;
        }
        e(chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((FAMILY, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw())?;
        Ok(())
    }
}

/// c50 against push heading for several result sets on one polar plot (their horizontal
/// linear directions; a set without any is refused).
pub fn plot_c50_polar(sets: &[ResultSet], path: &Path) -> Result<(), EvalError> {
    let mut curves = Vec::new();
    for s in sets {
        let mut c: PolarCurve = s
            .c50_by_direction()?
            .into_iter()
            .filter_map(|d| d.direction.heading_deg().map(|h| (h, d.c50)))
            .collect();
        c.sort_by(|a, b| a.0.total_cmp(&b.0));
        if c.is_empty() {
            return Err(EvalError::InvalidArgument {
                name: "sets",
                reason: format!(
                    "result set `{}` has no horizontal push directions for the polar c50 figure",
                    s.controller
                ),
            });
        }
        curves.push(c);
    }
    if curves.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "sets",
            reason: "at least one result set is needed".into(),
        });
    }
    let r_max = curves
        .iter()
        .flatten()
        .map(|(_, c)| c.value)
        .fold(1.0, f64::max)
        .ceil();
    render(
        &PolarFigure {
            names: sets.iter().map(|s| s.controller.clone()).collect(),
            curves,
            r_max,
        },
        path,
    )
}

/// One controller's duration sweep: its name and, per pulse duration (s), its result set.
#[derive(Debug, Clone)]
pub struct DurationSweep {
    /// Controller (legend) name.
    pub name: String,
    /// (pulse duration in s, result set), ascending in duration.
    pub points: Vec<(f64, ResultSet)>,
}

/// Pixel size of a figure of `n` direction panels, 500 × 420 each under an 80-pixel title.
fn panels_size(n: usize) -> (u32, u32) {
    let (rows, cols) = panel_layout(n);
    (500 * cols as u32, 80 + 420 * rows as u32)
}

/// A white figure with `title` over `n` direction panels.
fn titled_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    n: usize,
) -> Result<Vec<DrawingArea<DB, Shift>>, String> {
    e(root.fill(&WHITE))?;
    let root = e(root.titled(title, (FAMILY, 24)))?;
    Ok(root.split_evenly(panel_layout(n)))
}

struct DurationFigure {
    dirs: Vec<Direction>,
    names: Vec<String>,
    /// `curves[direction][sweep]`: (duration, c50).
    curves: Vec<Vec<Vec<(f64, C50)>>>,
    d_range: (f64, f64),
    c_max: f64,
}

impl Figure for DurationFigure {
    fn size(&self) -> (u32, u32) {
        panels_size(self.dirs.len())
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let panels = titled_panels(
            root,
            "c50 of impulse-matched force pulses against pulse duration (F·Δt = m·Δv; hollow = censored)",
            self.dirs.len(),
        )?;
        for (di, (panel, d)) in panels.iter().zip(&self.dirs).enumerate() {
            let mut chart = e(ChartBuilder::on(panel)
                .caption(capitalised(&d.name()), (FAMILY, 20))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(55)
                .build_cartesian_2d(
                    (self.d_range.0..self.d_range.1).log_scale(),
                    0.0..self.c_max,
                ))?;
            e(chart
                .configure_mesh()
                .x_desc("pulse duration (s, log)")
                .y_desc("c50 (m/s of matched Δv)")
                .label_style((FAMILY, 14))
                .axis_desc_style((FAMILY, 15))
                .bold_line_style(RGBColor(225, 225, 225))
                .light_line_style(TRANSPARENT)
                .draw())?;
            let colours = series_rgb(&self.names);
            for (si, pts) in self.curves[di].iter().enumerate() {
                if pts.is_empty() {
                    continue;
                }
                let c = colours[si];
                let line = e(chart.draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1.value)),
                    c.stroke_width(2),
                )))?;
                if di == 0 {
                    let name = self.names[si].clone();
                    line.label(name).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
                    });
                }
                e(chart.draw_series(pts.iter().map(|p| {
                    let style = if p.1.censored {
                        c.stroke_width(2)
                    } else {
                        c.filled()
                    };
                    Circle::new((p.0, p.1.value), 4, style)
                })))?;
            }
            if di == 0 {
                e(chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::LowerLeft)
                    .label_font((FAMILY, 14))
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(180, 180, 180))
                    .draw())?;
            }
        }
        Ok(())
    }
}

/// c50 against pulse duration, one panel per direction, one line per controller.
pub fn plot_c50_durations(sweeps: &[DurationSweep], path: &Path) -> Result<(), EvalError> {
    let mut dirs: Vec<Direction> = Vec::new();
    for s in sweeps {
        for (_, set) in &s.points {
            for d in set.directions() {
                if !dirs.contains(&d) {
                    dirs.push(d);
                }
            }
        }
    }
    if dirs.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "sweeps",
            reason: "no duration sweep with results".into(),
        });
    }
    let mut curves = Vec::new();
    let (mut lo, mut hi, mut c_max) = (f64::INFINITY, 0.0f64, 0.0f64);
    for &d in &dirs {
        let mut per = Vec::new();
        for s in sweeps {
            let mut pts = Vec::new();
            for (dur, set) in &s.points {
                if let Some(c) = set.c50(d)? {
                    lo = lo.min(*dur);
                    hi = hi.max(*dur);
                    c_max = c_max.max(c.value);
                    pts.push((*dur, c));
                }
            }
            per.push(pts);
        }
        curves.push(per);
    }
    render(
        &DurationFigure {
            dirs,
            names: sweeps.iter().map(|s| s.name.clone()).collect(),
            curves,
            d_range: (lo / 1.5, hi * 1.5),
            c_max: (c_max * 1.1).max(1.0),
        },
        path,
    )
}

/// `(magnitude, median, p90)` of the recovery time of one set in one direction.
type RecoveryCurve = Vec<(f64, f64, f64)>;

struct RecoveryFigure {
    dirs: Vec<Direction>,
    names: Vec<String>,
    curves: Vec<Vec<RecoveryCurve>>,
    x_max: f64,
    y_max: f64,
}

impl Figure for RecoveryFigure {
    fn size(&self) -> (u32, u32) {
        panels_size(self.dirs.len())
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let panels = titled_panels(
            root,
            "Recovery time of surviving episodes: median (solid) and 90th percentile (dashed)",
            self.dirs.len(),
        )?;
        for (di, (panel, d)) in panels.iter().zip(&self.dirs).enumerate() {
            let mut chart = e(ChartBuilder::on(panel)
                .caption(capitalised(&d.name()), (FAMILY, 20))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(55)
                .build_cartesian_2d(0.0..self.x_max, 0.0..self.y_max))?;
            e(chart
                .configure_mesh()
                .x_desc(match d.kind() {
                    DirectionKind::Linear => "Δv (m/s)",
                    DirectionKind::Angular => "Δω (rad/s)",
                })
                .y_desc("recovery time (s)")
                .label_style((FAMILY, 14))
                .axis_desc_style((FAMILY, 15))
                .bold_line_style(RGBColor(225, 225, 225))
                .light_line_style(TRANSPARENT)
                .draw())?;
            let colours = series_rgb(&self.names);
            for (si, pts) in self.curves[di].iter().enumerate() {
                if pts.is_empty() {
                    continue;
                }
                let c = colours[si];
                e(chart.draw_series(DashedLineSeries::new(
                    pts.iter().map(|p| (p.0, p.2)),
                    6,
                    4,
                    c.stroke_width(1),
                )))?;
                e(chart.draw_series(pts.iter().map(|p| Circle::new((p.0, p.1), 3, c.filled()))))?;
                let line = e(chart.draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    c.stroke_width(2),
                )))?;
                if di == 0 {
                    let name = self.names[si].clone();
                    line.label(name).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
                    });
                }
            }
            if di == 0 {
                e(chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperLeft)
                    .label_font((FAMILY, 14))
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(180, 180, 180))
                    .draw())?;
            }
        }
        Ok(())
    }
}

/// Recovery time (median and 90th percentile over surviving episodes, pooled over instances)
/// against magnitude, one panel per direction, one colour per set. Sets without recovery
/// measurements are refused.
pub fn plot_recovery(sets: &[ResultSet], path: &Path) -> Result<(), EvalError> {
    let dirs = crate::report::table_directions(sets);
    let mut curves = Vec::new();
    let (mut x_max, mut y_max) = (0.0f64, 0.5f64);
    for &d in &dirs {
        let mut per = Vec::new();
        for s in sets {
            let mut pts = Vec::new();
            for m in s.magnitudes() {
                let recs: Vec<crate::recovery::RecoveryRecord> = s
                    .instances
                    .iter()
                    .flat_map(|i| i.cells.iter())
                    .filter(|c| {
                        c.direction == Some(d) && magnitude_key(c.magnitude) == magnitude_key(m)
                    })
                    .flat_map(|c| c.outcomes.iter())
                    .filter(|o| o.survived)
                    .filter_map(|o| o.recovery)
                    .collect();
                if let Some(r) = crate::recovery::CellRecovery::from_records(&recs) {
                    x_max = x_max.max(m);
                    y_max = y_max.max(r.recovery_time.p90);
                    pts.push((m, r.recovery_time.median, r.recovery_time.p90));
                }
            }
            per.push(pts);
        }
        curves.push(per);
    }
    if x_max == 0.0 {
        return Err(EvalError::InvalidArgument {
            name: "sets",
            reason: "no cell measured recovery (run locoref eval with --recovery)".into(),
        });
    }
    render(
        &RecoveryFigure {
            dirs,
            names: sets.iter().map(|s| s.controller.clone()).collect(),
            curves,
            x_max: x_max * 1.05,
            y_max: y_max * 1.1,
        },
        path,
    )
}
