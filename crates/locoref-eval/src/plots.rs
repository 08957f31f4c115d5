//! Figures (PNG and SVG) with plotters: survival curves (Fig. 4), c50-delta heatmap (Fig. 5),
//! nominal metrics (Fig. 6), training curves (Fig. 3), the ablation study (Fig. 5 beside the
//! paper). Every controller kind has one colour in every figure ([`palette`]).
//!
//! Text is rendered with plotters' `ab_glyph` backend from a system TrueType font located at run
//! time (see [`ensure_font`]); no font file is bundled.

use crate::grid::{Direction, DirectionKind};
use crate::io::atomic_write;
use crate::stats::{c50_deltas, C50Delta, NominalRecord, ResultSet};
use crate::EvalError;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod ablation;
mod heading_duration_recovery;
pub mod palette;
mod terrain;
pub use ablation::{plot_ablation, AblationFigure, AblationRow};
pub use heading_duration_recovery::{
    plot_c50_durations, plot_c50_polar, plot_recovery, DurationSweep,
};
use palette::{direction_colour, series_rgb};
pub use terrain::{plot_terrain, TerrainFigure, TerrainRow};

/// Environment variable that overrides the font file used for plot text.
pub const FONT_ENV: &str = "LOCOREF_FONT";
/// Font looked for first (Debian package fonts-dejavu-core).
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
/// Font files tried in order when [`FONT_ENV`] is unset.
pub const FONT_CANDIDATES: &[&str] = &[
    DEFAULT_FONT,
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
];

/// Font family name under which the located font is registered.
const FAMILY: &str = "sans-serif";

enum FontFailure {
    Missing(Vec<PathBuf>),
    Bad(PathBuf, String),
}

static FONT: OnceLock<Result<PathBuf, FontFailure>> = OnceLock::new();

fn load_font() -> Result<PathBuf, FontFailure> {
    let candidates: Vec<PathBuf> = match std::env::var_os(FONT_ENV) {
        Some(p) if !p.is_empty() => vec![PathBuf::from(p)],
        _ => FONT_CANDIDATES.iter().map(PathBuf::from).collect(),
    };
    let Some(path) = candidates.iter().find(|p| p.is_file()) else {
        return Err(FontFailure::Missing(candidates));
    };
    let bytes = std::fs::read(path).map_err(|e| FontFailure::Bad(path.clone(), e.to_string()))?;
    // plotters keeps registered fonts for the life of the process; leak the bytes once.
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    for style in [
        FontStyle::Normal,
        FontStyle::Bold,
        FontStyle::Italic,
        FontStyle::Oblique,
    ] {
        plotters::style::register_font(FAMILY, style, bytes).map_err(|_| {
            FontFailure::Bad(path.clone(), "not a valid TrueType/OpenType font".into())
        })?;
    }
    Ok(path.clone())
}

/// Locates and registers the plot font once per process; returns its path.
///
/// Uses `$LOCOREF_FONT` if set, else the first existing file of [`FONT_CANDIDATES`]
/// (on Debian: package `fonts-dejavu-core`). Fails with [`EvalError::FontMissing`] naming every path tried.
pub fn ensure_font() -> Result<PathBuf, EvalError> {
    match FONT.get_or_init(load_font) {
        Ok(p) => Ok(p.clone()),
        Err(FontFailure::Missing(searched)) => Err(EvalError::FontMissing {
            searched: searched.clone(),
        }),
        Err(FontFailure::Bad(path, reason)) => Err(EvalError::BadFont {
            path: path.clone(),
            reason: reason.clone(),
        }),
    }
}

/// Output format of a figure, chosen by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotFormat {
    /// Raster PNG (RGB, 8 bit).
    Png,
    /// Vector SVG.
    Svg,
}

impl PlotFormat {
    /// Format from the extension of `path` (`.png` or `.svg`, case-insensitive).
    pub fn from_path(path: &Path) -> Result<PlotFormat, EvalError> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("png") => Ok(PlotFormat::Png),
            Some("svg") => Ok(PlotFormat::Svg),
            _ => Err(EvalError::InvalidArgument {
                name: "path",
                reason: format!("{}: figure files must end in .png or .svg", path.display()),
            }),
        }
    }
}

type DrawResult = Result<(), String>;

/// A figure that can be drawn on any plotters backend.
trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult;
}

fn e<T, E: std::fmt::Debug>(r: Result<T, E>) -> Result<T, String> {
    r.map_err(|e| format!("{e:?}"))
}

fn render<F: Figure>(fig: &F, path: &Path) -> Result<(), EvalError> {
    let format = PlotFormat::from_path(path)?;
    ensure_font()?;
    let (w, h) = fig.size();
    let plot_err = |reason: String| EvalError::Plot {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = match format {
        PlotFormat::Svg => {
            let mut s = String::new();
            {
                let root = SVGBackend::with_string(&mut s, (w, h)).into_drawing_area();
                fig.draw(&root).map_err(plot_err)?;
                e(root.present()).map_err(plot_err)?;
            }
            s.into_bytes()
        }
        PlotFormat::Png => {
            let mut rgb = vec![0u8; w as usize * h as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
                fig.draw(&root).map_err(plot_err)?;
                e(root.present()).map_err(plot_err)?;
            }
            encode_png(&rgb, w, h).map_err(plot_err)?
        }
    };
    atomic_write(path, &bytes)
}

fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(|e| e.to_string())?;
        writer.write_image_data(rgb).map_err(|e| e.to_string())?;
        writer.finish().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// One drawn curve: (magnitude, mean survival %, sample SD).
type Curve = Vec<(f64, f64, Option<f64>)>;

struct SurvivalFigure<'a> {
    sets: &'a [ResultSet],
    /// The panels' directions.
    dirs: Vec<Direction>,
    /// `curves[direction][set]`.
    curves: Vec<Vec<Curve>>,
    x_max: f64,
}

impl Figure for SurvivalFigure<'_> {
    fn size(&self) -> (u32, u32) {
        let (rows, cols) = panel_layout(self.dirs.len());
        if (rows, cols) == (2, 3) {
            (1500, 950)
        } else {
            (500 * cols as u32, 80 + 435 * rows as u32)
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        e(root.fill(&WHITE))?;
        let angular = self.dirs.iter().all(|d| d.kind() == DirectionKind::Angular);
        let root = e(root.titled(
            if angular {
                "Survival under rotational kicks (mean ± 1 SD across instances)"
            } else {
                "Survival under additive velocity disturbances (mean ± 1 SD across instances)"
            },
            (FAMILY, 26),
        ))?;
        let panels = root.split_evenly(panel_layout(self.dirs.len()));
        for (di, (panel, &d)) in panels.iter().zip(&self.dirs).enumerate() {
            let mut chart = e(ChartBuilder::on(panel)
                .caption(capitalised(&d.name()), (FAMILY, 22))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(55)
                .build_cartesian_2d(0.0..self.x_max, 0.0..105.0))?;
            e(chart
                .configure_mesh()
                .x_desc(if angular { "Δω (rad/s)" } else { "Δv (m/s)" })
                .y_desc("Survival (%)")
                .y_labels(11)
                .y_label_formatter(&|v| format!("{v:.0}"))
                .label_style((FAMILY, 15))
                .axis_desc_style((FAMILY, 16))
                .bold_line_style(RGBColor(225, 225, 225))
                .light_line_style(TRANSPARENT)
                .draw())?;
            // 50 % reference line (the c50 threshold).
            e(chart.draw_series(DashedLineSeries::new(
                [(0.0, 50.0), (self.x_max, 50.0)],
                6,
                4,
                ShapeStyle::from(RGBColor(90, 90, 90)).stroke_width(1),
            )))?;
            let colours = series_rgb(&self.sets.iter().map(|s| &s.controller).collect::<Vec<_>>());
            for (si, set) in self.sets.iter().enumerate() {
                let pts = &self.curves[di][si];
                if pts.is_empty() {
                    continue;
                }
                let c = colours[si];
                if pts.iter().any(|p| p.2.is_some()) {
                    let upper = pts
                        .iter()
                        .map(|p| (p.0, (p.1 + p.2.unwrap_or(0.0)).min(100.0)));
                    let lower = pts
                        .iter()
                        .rev()
                        .map(|p| (p.0, (p.1 - p.2.unwrap_or(0.0)).max(0.0)));
                    let band: Vec<(f64, f64)> = upper.chain(lower).collect();
                    e(chart
                        .draw_series(std::iter::once(Polygon::new(band, c.mix(0.18).filled()))))?;
                }
                let line = e(chart.draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, p.1)),
                    ShapeStyle::from(c).stroke_width(2),
                )))?;
                if di == 0 {
                    line.label(set.controller.clone()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3))
                    });
                }
                e(chart.draw_series(pts.iter().map(|p| Circle::new((p.0, p.1), 3, c.filled()))))?;
            }
            if di == 0 {
                e(chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::LowerLeft)
                    .label_font((FAMILY, 15))
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(180, 180, 180))
                    .draw())?;
            }
        }
        Ok(())
    }
}

/// Rows and columns of a figure with `n` direction panels: the paper's 2 × 3 for six, else
/// the squarest grid.
fn panel_layout(n: usize) -> (usize, usize) {
    if n == 6 {
        return (2, 3);
    }
    let cols = (n as f64).sqrt().ceil().max(1.0) as usize;
    (n.div_ceil(cols).max(1), cols)
}

fn capitalised(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().chain(c).collect(),
        None => String::new(),
    }
}

/// Fig. 4: survival vs magnitude, six direction panels, one line (mean) and ±1 SD band per result set.
///
/// Grid magnitudes only (extension cells are not drawn). The format follows the extension of `path`.
pub fn plot_survival_curves(sets: &[ResultSet], path: &Path) -> Result<(), EvalError> {
    if sets.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "sets",
            reason: "at least one result set is needed".into(),
        });
    }
    let mut curves = Vec::new();
    let mut x_max: f64 = 0.0;
    let dirs = crate::report::table_directions(sets);
    for &d in &dirs {
        let mut per_set = Vec::new();
        for s in sets {
            let pts: Curve = s
                .mean_curve(d, false)?
                .into_iter()
                .map(|p| (p.magnitude, p.survival.mean, p.survival.sd))
                .collect();
            x_max = pts.iter().map(|p| p.0).fold(x_max, f64::max);
            per_set.push(pts);
        }
        curves.push(per_set);
    }
    let fig = SurvivalFigure {
        sets,
        dirs,
        curves,
        x_max: if x_max > 0.0 { x_max * 1.05 } else { 1.0 },
    };
    render(&fig, path)
}

struct HeatmapFigure {
    reference: String,
    rows: Vec<(String, Vec<C50Delta>)>,
    limit: f64,
}

fn diverging(t: f64) -> RGBColor {
    // t in [-1, 1]: red (loss) .. white .. blue (gain).
    let t = t.clamp(-1.0, 1.0);
    let (end, a) = if t < 0.0 {
        ((214.0, 39.0, 40.0), -t)
    } else {
        ((31.0, 119.0, 180.0), t)
    };
    let mix = |w: f64, c: f64| (w + (c - w) * a).round() as u8;
    RGBColor(mix(255.0, end.0), mix(255.0, end.1), mix(255.0, end.2))
}

impl Figure for HeatmapFigure {
    fn size(&self) -> (u32, u32) {
        (1000, 170 + 70 * self.rows.len() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        e(root.fill(&WHITE))?;
        let n = self.rows.len();
        let title = format!(
            "Δc50 relative to {} (m/s; * = censored, bound only)",
            self.reference
        );
        // Cells are unit squares centred on integer category positions (a row of the axis per
        // arm, bottom row last), so that any number of rows, one included, has area.
        let mut chart = e(ChartBuilder::on(root)
            .caption(title, (FAMILY, 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(230)
            .build_cartesian_2d(CategoryAxis { n: 6 }, CategoryAxis { n }))?;
        let names: Vec<String> = self.rows.iter().map(|r| r.0.clone()).collect();
        let xfmt = |v: &f64| match category_index(*v, 6) {
            Some(i) => Direction::ALL[i].short_label().to_string(),
            None => String::new(),
        };
        let yfmt = |v: &f64| match category_index(*v, n) {
            Some(i) => names[n - 1 - i].clone(),
            None => String::new(),
        };
        e(chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(6)
            .y_labels(n)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .label_style((FAMILY, 17))
            .draw())?;
        for (ri, (_, deltas)) in self.rows.iter().enumerate() {
            let y = (n - 1 - ri) as f64;
            for d in deltas {
                let x = d.direction.index() as f64;
                let fill = diverging(d.delta / self.limit);
                e(chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    fill.filled(),
                ))))?;
                let label = format!("{:+.2}{}", d.delta, if d.censored { "*" } else { "" });
                let style = TextStyle::from((FAMILY, 18).into_font()).color(&BLACK).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                );
                e(chart.draw_series(std::iter::once(Text::new(label, (x, y), style))))?;
            }
        }
        Ok(())
    }
}

/// Fig. 5: heatmap of c50 deltas (arm − reference), rows = arms, columns = directions.
///
/// Colour is diverging (red = lower c50, blue = higher), scaled to the largest |Δ|; each cell is
/// annotated with its value, "*" marking deltas where either threshold is censored.
pub fn plot_c50_deltas(
    reference: &ResultSet,
    arms: &[ResultSet],
    path: &Path,
) -> Result<(), EvalError> {
    if arms.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "arms",
            reason: "at least one arm is needed".into(),
        });
    }
    let mut rows = Vec::new();
    for a in arms {
        // the heatmap's columns are the paper's six
        let deltas = c50_deltas(reference, a)?;
        rows.push((
            a.controller.clone(),
            deltas
                .into_iter()
                .filter(|d| d.direction.is_paper())
                .collect::<Vec<C50Delta>>(),
        ));
    }
    let limit = rows
        .iter()
        .flat_map(|r| r.1.iter().map(|d| d.delta.abs()))
        .fold(0.1, f64::max);
    render(
        &HeatmapFigure {
            reference: reference.controller.clone(),
            rows,
            limit,
        },
        path,
    )
}

/// An axis of categories 0..n drawn at integer positions, each owning the unit interval
/// around it (room for jitter, or a heat-map cell).
struct CategoryAxis {
    n: usize,
}

impl Ranged for CategoryAxis {
    type ValueType = f64;
    type FormatOption = DefaultFormatting;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let r = self.range();
        let t = (value - r.start) / (r.end - r.start);
        limit.0 + (t * (limit.1 - limit.0) as f64).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, _hint: Hint) -> Vec<f64> {
        (0..self.n).map(|i| i as f64).collect()
    }

    fn range(&self) -> std::ops::Range<f64> {
        -0.5..self.n as f64 - 0.5
    }
}

/// The category a tick value names: `v` within 1e-6 of an integer in 0..n.
fn category_index(v: f64, n: usize) -> Option<usize> {
    let i = v.round();
    ((v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n).then_some(i as usize)
}

struct NominalFigure {
    controllers: Vec<String>,
    // per controller: per-episode values of the four metrics.
    values: Vec<Vec<[f64; 4]>>,
    // per controller: the mean commanded forward speed, where known (a cross in the speed panel).
    commanded: Vec<Option<f64>>,
}

const NOMINAL_PANELS: [&str; 4] = [
    "Realized forward speed (m/s)",
    "Joint-torque RMS (N·m)",
    "Mean mechanical power Σ|τ·dq/dt| (W)",
    "Mechanical CoT = ∫Σ|τ·dq/dt| dt / (m g D_xy)",
];

impl Figure for NominalFigure {
    fn size(&self) -> (u32, u32) {
        (1300, 950)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        e(root.fill(&WHITE))?;
        let episodes = self.values.iter().map(Vec::len).max().unwrap_or(0);
        let crosses = self.commanded.iter().any(Option::is_some);
        let root = e(root.titled(
            &format!(
                "Nominal locomotion, {episodes} undisturbed episode{} each (circles: episodes, diamonds: means{})",
                if episodes == 1 { "" } else { "s" },
                if crosses { ", ×: commanded speed" } else { "" }
            ),
            (FAMILY, 24),
        ))?;
        let n = self.controllers.len();
        let colours = series_rgb(&self.controllers);
        let panels = root.split_evenly((2, 2));
        for (k, (panel, title)) in panels.iter().zip(NOMINAL_PANELS).enumerate() {
            let commanded: Vec<f64> = if k == 0 {
                self.commanded.iter().flatten().copied().collect()
            } else {
                Vec::new()
            };
            let all: Vec<f64> = self
                .values
                .iter()
                .flatten()
                .map(|v| v[k])
                .chain(commanded)
                .collect();
            let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let pad = if hi > lo {
                0.12 * (hi - lo)
            } else {
                0.1 * hi.abs().max(1.0)
            };
            let mut chart = e(ChartBuilder::on(panel)
                .caption(title, (FAMILY, 21))
                .margin(14)
                .x_label_area_size(45)
                .y_label_area_size(65)
                .build_cartesian_2d(CategoryAxis { n }, (lo - pad)..(hi + pad)))?;
            let names = &self.controllers;
            let xfmt =
                |v: &f64| category_index(*v, n).map_or_else(String::new, |i| names[i].clone());
            e(chart
                .configure_mesh()
                .disable_x_mesh()
                .x_label_formatter(&xfmt)
                .label_style((FAMILY, 15))
                .bold_line_style(RGBColor(225, 225, 225))
                .light_line_style(TRANSPARENT)
                .draw())?;
            for (ci, vals) in self.values.iter().enumerate() {
                let c = colours[ci];
                let m = vals.len();
                e(chart.draw_series(vals.iter().enumerate().map(|(j, v)| {
                    let jitter = if m > 1 {
                        (j as f64 / (m - 1) as f64 - 0.5) * 0.3
                    } else {
                        0.0
                    };
                    Circle::new((ci as f64 + jitter, v[k]), 4, c.mix(0.6).filled())
                })))?;
                if m > 0 {
                    let mean = vals.iter().map(|v| v[k]).sum::<f64>() / m as f64;
                    let s = 9;
                    let diamond = vec![(0, -s), (s, 0), (0, s), (-s, 0)];
                    e(chart.draw_series(std::iter::once(
                        EmptyElement::at((ci as f64, mean))
                            + Polygon::new(diamond.clone(), c.filled())
                            + PathElement::new(
                                diamond.into_iter().cycle().take(5).collect::<Vec<_>>(),
                                BLACK.stroke_width(1),
                            ),
                    )))?;
                }
                if let (0, Some(v)) = (k, self.commanded[ci]) {
                    e(chart.draw_series(std::iter::once(Cross::new(
                        (ci as f64 + 0.25, v),
                        7,
                        BLACK.stroke_width(2),
                    ))))?;
                }
            }
        }
        Ok(())
    }
}

/// The controllers of `records` in order of first appearance, with each one's per-episode
/// values of the four metrics.
fn nominal_values(records: &[NominalRecord]) -> (Vec<String>, Vec<Vec<[f64; 4]>>) {
    let mut controllers: Vec<String> = Vec::new();
    for r in records {
        if !controllers.contains(&r.controller) {
            controllers.push(r.controller.clone());
        }
    }
    let values = controllers
        .iter()
        .map(|c| {
            records
                .iter()
                .filter(|r| &r.controller == c)
                .map(|r| {
                    [
                        r.forward_speed,
                        r.torque_rms,
                        r.mean_abs_power,
                        r.cost_of_transport,
                    ]
                })
                .collect()
        })
        .collect();
    (controllers, values)
}

/// Fig. 6: nominal metrics panels (speed, torque RMS, power, CoT); dots per trial, a diamond per controller mean.
pub fn plot_nominal(records: &[NominalRecord], path: &Path) -> Result<(), EvalError> {
    plot_nominal_commanded(records, &[], path)
}

/// Fig. 6 with the commanded speed: as [`plot_nominal`], and a cross in the speed panel at
/// the mean of each controller's commanded forward speeds (`commanded`: controller and one
/// episode's commanded v_x, m/s; controllers without any get no cross).
pub fn plot_nominal_commanded(
    records: &[NominalRecord],
    commanded: &[(String, f64)],
    path: &Path,
) -> Result<(), EvalError> {
    if records.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "records",
            reason: "no nominal records".into(),
        });
    }
    let (controllers, values) = nominal_values(records);
    let commanded = controllers
        .iter()
        .map(|c| {
            let v: Vec<f64> = commanded
                .iter()
                .filter(|(n, _)| n == c)
                .map(|(_, v)| *v)
                .collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect();
    render(
        &NominalFigure {
            controllers,
            values,
            commanded,
        },
        path,
    )
}

/// Training curves of one run (Fig. 3 layout): per iteration, the transition count, mean
/// episode length (s), timeout fraction and mean reward per step, with the curriculum.
#[derive(Clone, Debug, Default)]
pub struct TrainingCurves {
    /// Global transitions after each iteration.
    pub transitions: Vec<f64>,
    /// Mean length of the episodes that ended in the iteration (s), if any ended (`None`
    /// also leaves out an iteration, breaking the line there).
    pub episode_length_s: Vec<Option<f64>>,
    /// Fraction of the ended episodes that reached the time limit (`None`: left out).
    pub timeout_fraction: Vec<Option<f64>>,
    /// Mean reward per transition.
    pub mean_reward: Vec<f64>,
    /// Falls per 1000 transitions of each iteration's rollout (empty: panel left out).
    pub falls_per_1000: Vec<f64>,
    /// Disturbance ceilings of the curriculum (m/s).
    pub ceilings: Vec<f64>,
    /// Transition counts at which the ceiling switches.
    pub switches: Vec<f64>,
    /// Figure title (the run).
    pub title: String,
}

impl Figure for TrainingCurves {
    fn size(&self) -> (u32, u32) {
        training_size(&[self])
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        draw_training(root, &[self], &self.title, false)
    }
}

/// Fig. 3 for several runs (the paper's three seeds): each run's unsmoothed training curves
/// in its own colour, one legend entry per run (its [`TrainingCurves::title`]), the curriculum
/// of the first run shaded.
#[derive(Clone, Debug, Default)]
pub struct TrainingCurvesSet {
    /// The runs; each one's `title` is its legend label.
    pub runs: Vec<TrainingCurves>,
    /// Figure title.
    pub title: String,
}

impl Figure for TrainingCurvesSet {
    fn size(&self) -> (u32, u32) {
        training_size(&self.runs.iter().collect::<Vec<_>>())
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        draw_training(
            root,
            &self.runs.iter().collect::<Vec<_>>(),
            &self.title,
            true,
        )
    }
}

/// Whether every run logged falls (the fourth panel is drawn only then).
fn all_have_falls(runs: &[&TrainingCurves]) -> bool {
    runs.iter().all(|r| !r.falls_per_1000.is_empty())
}

fn training_size(runs: &[&TrainingCurves]) -> (u32, u32) {
    if all_have_falls(runs) {
        (1300, 900)
    } else {
        (1500, 520)
    }
}

/// Draws the training-curve panels of `runs` (run `i` in colour `i`); `legend` labels each
/// run by its title in the first panel.
fn draw_training<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    runs: &[&TrainingCurves],
    title: &str,
    legend: bool,
) -> DrawResult {
    e(root.fill(&WHITE))?;
    let root = e(root.titled(
        &format!("Training curves (unsmoothed): {title}"),
        (FAMILY, 24),
    ))?;
    let falls = all_have_falls(runs);
    let panels = if falls {
        root.split_evenly((2, 2))
    } else {
        root.split_evenly((1, 3))
    };
    let all = |f: &dyn Fn(&TrainingCurves) -> Vec<f64>| -> Vec<f64> {
        runs.iter().flat_map(|r| f(r)).collect()
    };
    let f_max = all(&|r| r.falls_per_1000.clone())
        .into_iter()
        .fold(0.01, f64::max)
        * 1.05;
    let x_max = all(&|r| r.transitions.clone())
        .into_iter()
        .fold(1.0, f64::max)
        / 1e6;
    let len_max = all(&|r| r.episode_length_s.iter().flatten().cloned().collect())
        .into_iter()
        .fold(1.0, f64::max)
        * 1.05;
    let (r_lo, r_hi) = all(&|r| r.mean_reward.clone())
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
            (lo.min(r), hi.max(r))
        });
    let (r_lo, r_hi) = if r_lo.is_finite() && r_hi > r_lo {
        let pad = 0.05 * (r_hi - r_lo);
        (r_lo - pad, r_hi + pad)
    } else {
        (r_lo.min(0.0) - 0.1, r_hi.max(0.0) + 0.1)
    };
    // per panel: caption, axis label, y range, and the series of one run
    type Get = fn(&TrainingCurves, usize) -> Option<f64>;
    let mut specs: Vec<(&str, &str, f64, f64, Get)> = vec![
        (
            "Episode length",
            "Mean episode length (s)",
            0.0,
            len_max,
            |r, k| r.episode_length_s[k],
        ),
        (
            "Timeout fraction",
            "Timeout fraction (%)",
            0.0,
            105.0,
            |r, k| r.timeout_fraction[k].map(|f| 100.0 * f),
        ),
        ("Mean reward per step", "Reward", r_lo, r_hi, |r, k| {
            Some(r.mean_reward[k])
        }),
    ];
    if falls {
        specs.push((
            "Falls per 1000 transitions",
            "Falls / 1000 transitions",
            0.0,
            f_max,
            |r, k| Some(r.falls_per_1000[k]),
        ));
    }
    let (switches, ceilings) = (&runs[0].switches, &runs[0].ceilings);
    for (p, (panel, (caption, ydesc, y0, y1, get))) in panels.iter().zip(specs).enumerate() {
        let mut chart = transitions_panel(
            panel,
            (caption, ydesc),
            x_max,
            (y0, y1),
            (switches, ceilings),
        )?;
        let colours = series_rgb(&runs.iter().map(|r| &r.title).collect::<Vec<_>>());
        for (i, run) in runs.iter().enumerate() {
            let points: Vec<Option<(f64, f64)>> = (0..run.transitions.len())
                .map(|k| get(run, k).map(|y| (run.transitions[k] / 1e6, y)))
                .collect();
            let c = colours[i];
            // One path per segment, not one polyline: the bitmap backend joins a thick
            // polyline with unbounded inner joins, and at a one-iteration dip between
            // neighbours a pixel apart the join ran out of the panel (through the title).
            // Iterations without a value break the line.
            let style = ShapeStyle::from(c).stroke_width(2);
            let drawn = e(chart.draw_series(points.windows(2).filter_map(|s| match s {
                [Some(a), Some(b)] => Some(PathElement::new(vec![*a, *b], style)),
                _ => None,
            })))?;
            if legend && p == 0 {
                drawn.label(run.title.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
                });
            }
            e(chart.draw_series(
                points
                    .iter()
                    .flatten()
                    .map(|&p| Circle::new(p, 2, c.filled())),
            ))?;
        }
        if legend && p == 0 {
            lower_right_legend(&mut chart)?;
        }
    }
    Ok(())
}

/// Shades the curriculum phases of a training chart (x in millions of transitions) and labels
/// each with its disturbance ceiling.
/// One panel against training transitions (millions): caption, the curriculum's ceilings
/// shaded between their switches, and the mesh (Fig. 3 and the robustness curve).
fn transitions_panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    (caption, ydesc): (&str, &str),
    x_max: f64,
    (y0, y1): (f64, f64),
    (switches, ceilings): (&[f64], &[f64]),
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String> {
    let mut chart = e(ChartBuilder::on(area)
        .caption(caption, (FAMILY, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, y0..y1))?;
    shade_curriculum(&mut chart, switches, ceilings, x_max, (y0, y1))?;
    e(chart
        .configure_mesh()
        .x_desc("Transitions (millions)")
        .y_desc(ydesc)
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 15))
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(TRANSPARENT)
        .draw())?;
    Ok(chart)
}

fn shade_curriculum<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    switches: &[f64],
    ceilings: &[f64],
    x_max: f64,
    (y0, y1): (f64, f64),
) -> DrawResult {
    let mut edges = vec![0.0];
    edges.extend(switches.iter().map(|s| s / 1e6));
    edges.push(f64::INFINITY);
    for (k, w) in edges.windows(2).enumerate() {
        let (a, b) = (w[0].min(x_max), w[1].min(x_max));
        if b <= a {
            continue;
        }
        let shade = RGBColor(70, 110, 200).mix(0.05 + 0.07 * k as f64);
        e(chart.draw_series(std::iter::once(Rectangle::new(
            [(a, y0), (b, y1)],
            shade.filled(),
        ))))?;
        if let Some(c) = ceilings.get(k) {
            let style = TextStyle::from((FAMILY, 14).into_font()).color(&BLACK);
            e(chart.draw_series(std::iter::once(Text::new(
                format!("≤ {c:.0} m/s"),
                (a + 0.01 * x_max, y1 - 0.06 * (y1 - y0)),
                style,
            ))))?;
        }
    }
    Ok(())
}

/// Fig. 3: episode length, timeout fraction and reward vs transitions with the curriculum shaded.
/// The format follows the extension of `path`.
pub fn plot_training_curves(curves: &TrainingCurves, path: &Path) -> Result<(), EvalError> {
    check_training_lengths(curves)?;
    render(curves, path)
}

fn check_training_lengths(curves: &TrainingCurves) -> Result<(), EvalError> {
    if curves.transitions.len() != curves.episode_length_s.len()
        || curves.transitions.len() != curves.timeout_fraction.len()
        || curves.transitions.len() != curves.mean_reward.len()
        || !(curves.falls_per_1000.is_empty()
            || curves.falls_per_1000.len() == curves.transitions.len())
    {
        return Err(EvalError::InvalidArgument {
            name: "curves",
            reason: format!(
                "{}: all training-curve series need one entry per iteration",
                curves.title
            ),
        });
    }
    Ok(())
}

/// Fig. 3 with several runs (one colour per run); the format follows the extension of `path`.
pub fn plot_training_curves_set(set: &TrainingCurvesSet, path: &Path) -> Result<(), EvalError> {
    if set.runs.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "runs",
            reason: "at least one training run is needed".into(),
        });
    }
    for r in &set.runs {
        check_training_lengths(r)?;
    }
    render(set, path)
}

/// Several training runs overlaid (same seed, different recipes): falls per 1000 transitions,
/// mean reward, clip fraction and explained variance against transitions, curriculum shaded.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingComparison {
    /// One entry per run: label, transitions, and four series (falls/1k, reward, clip
    /// fraction, explained variance; `None` where not logged).
    pub runs: Vec<ComparedRun>,
    /// Transition counts at which the disturbance ceiling switches.
    pub switches: Vec<f64>,
    /// Disturbance ceilings (m/s).
    pub ceilings: Vec<f64>,
}

/// One run of a [`TrainingComparison`].
#[derive(Debug, Clone, PartialEq)]
pub struct ComparedRun {
    /// Legend label.
    pub label: String,
    /// Global transitions after each iteration.
    pub transitions: Vec<f64>,
    /// Falls per 1000 transitions per iteration.
    pub falls_per_1000: Vec<f64>,
    /// Mean reward per transition.
    pub mean_reward: Vec<f64>,
    /// PPO clip fraction.
    pub clip_fraction: Vec<f64>,
    /// Explained variance of the critic.
    pub explained_variance: Vec<Option<f64>>,
}

impl Figure for TrainingComparison {
    fn size(&self) -> (u32, u32) {
        (1300, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        e(root.fill(&WHITE))?;
        let root = e(root.titled(
            "Training runs compared at equal transitions (unsmoothed)",
            (FAMILY, 24),
        ))?;
        let panels = root.split_evenly((2, 2));
        let x_max = self
            .runs
            .iter()
            .flat_map(|r| r.transitions.iter().cloned())
            .fold(1.0, f64::max)
            / 1e6;
        type Get = fn(&ComparedRun, usize) -> Option<f64>;
        let specs: [(&str, &str, Get); 4] = [
            (
                "Falls per 1000 transitions",
                "Falls / 1000 transitions",
                |r, k| Some(r.falls_per_1000[k]),
            ),
            ("Mean reward per step", "Reward", |r, k| {
                Some(r.mean_reward[k])
            }),
            ("Clip fraction", "Fraction of clipped ratios", |r, k| {
                Some(r.clip_fraction[k])
            }),
            (
                "Critic explained variance",
                "1 − Var(R − V)/Var(R)",
                |r, k| r.explained_variance[k].map(|v| v.max(-1.0)),
            ),
        ];
        for (panel, (caption, ydesc, get)) in panels.iter().zip(specs) {
            let lines: Vec<Vec<(f64, f64)>> = self
                .runs
                .iter()
                .map(|r| {
                    (0..r.transitions.len())
                        .filter_map(|k| get(r, k).map(|y| (r.transitions[k] / 1e6, y)))
                        .filter(|p| p.1.is_finite())
                        .collect()
                })
                .collect();
            let (lo, hi) = lines
                .iter()
                .flatten()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p.1), hi.max(p.1))
                });
            let (y0, y1) = if lo.is_finite() && hi > lo {
                let pad = 0.05 * (hi - lo);
                (lo - pad, hi + pad)
            } else {
                (lo.min(0.0) - 0.1, hi.max(0.0) + 0.1)
            };
            let mut chart = transitions_panel(
                panel,
                (caption, ydesc),
                x_max,
                (y0, y1),
                (&self.switches, &self.ceilings),
            )?;
            let colours = series_rgb(&self.runs.iter().map(|r| &r.label).collect::<Vec<_>>());
            for (i, (run, line)) in self.runs.iter().zip(&lines).enumerate() {
                let c = colours[i];
                e(chart.draw_series(LineSeries::new(
                    line.iter().cloned(),
                    ShapeStyle::from(c).stroke_width(2),
                )))?
                .label(run.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
                });
            }
            e(chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FAMILY, 14))
                .position(SeriesLabelPosition::UpperRight)
                .draw())?;
        }
        Ok(())
    }
}

/// Draws a [`TrainingComparison`]; the format follows the extension of `path`.
pub fn plot_training_comparison(cmp: &TrainingComparison, path: &Path) -> Result<(), EvalError> {
    for r in &cmp.runs {
        let n = r.transitions.len();
        if r.falls_per_1000.len() != n
            || r.mean_reward.len() != n
            || r.clip_fraction.len() != n
            || r.explained_variance.len() != n
        {
            return Err(EvalError::InvalidArgument {
                name: "runs",
                reason: format!(
                    "run `{}`: every series needs one entry per iteration",
                    r.label
                ),
            });
        }
    }
    render(cmp, path)
}

/// The robustness-vs-transitions curve of a training run: the quick-grid survival (eq. 11) and
/// the c50 per direction of its progress evaluations, with reference controllers' scores.
#[derive(Debug, Clone)]
pub struct RobustnessCurve {
    /// Training transitions of each progress evaluation.
    pub transitions: Vec<f64>,
    /// Grid survival (%) of each progress evaluation.
    pub grid_survival: Vec<f64>,
    /// c50 (m/s) per direction, one value per progress evaluation (`None`: not available).
    pub c50: Vec<(Direction, Vec<Option<f64>>)>,
    /// Reference grid survivals (label, %), drawn as dashed lines (e.g. the backbone's).
    pub references: Vec<(String, f64)>,
    /// Disturbance ceilings of the curriculum (m/s).
    pub ceilings: Vec<f64>,
    /// Transition counts at which the ceiling switches.
    pub switches: Vec<f64>,
    /// Figure title (the run).
    pub title: String,
}

impl Figure for RobustnessCurve {
    fn size(&self) -> (u32, u32) {
        (1500, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let pts: Vec<(f64, f64)> = self
            .transitions
            .iter()
            .zip(&self.grid_survival)
            .map(|(&t, &s)| (t / 1e6, s))
            .collect();
        let c50: Vec<DirectionLine> = self
            .c50
            .iter()
            .map(|(d, vals)| {
                let pts = self
                    .transitions
                    .iter()
                    .zip(vals)
                    .filter_map(|(&t, v)| v.map(|v| (t / 1e6, v)))
                    .collect();
                (*d, pts)
            })
            .collect();
        draw_robustness(
            root,
            &self.title,
            &[(
                "this run".to_string(),
                series_rgb(&[&self.title])[0],
                2,
                pts,
            )],
            ("c50 per direction", &c50),
            &self.references,
            (&self.switches, &self.ceilings),
        )
    }
}

/// The robustness-vs-transitions curves of several runs (the paper's three seeds) in one
/// figure: each run's grid survival in its own colour with the mean across runs (at the
/// transitions every run evaluated) in black, and the mean c50 per direction across runs.
#[derive(Debug, Clone, Default)]
pub struct RobustnessCurveSet {
    /// The runs; each one's `title` is its legend label (its references and curriculum unused).
    pub runs: Vec<RobustnessCurve>,
    /// Reference grid survivals (label, %), drawn as dashed lines.
    pub references: Vec<(String, f64)>,
    /// Disturbance ceilings of the curriculum (m/s).
    pub ceilings: Vec<f64>,
    /// Transition counts at which the ceiling switches.
    pub switches: Vec<f64>,
    /// Figure title.
    pub title: String,
}

impl RobustnessCurveSet {
    /// Transition counts at which every run has a progress evaluation (ascending).
    pub fn common_transitions(&self) -> Vec<f64> {
        let Some(first) = self.runs.first() else {
            return Vec::new();
        };
        first
            .transitions
            .iter()
            .cloned()
            .filter(|t| self.runs.iter().all(|r| r.transitions.contains(t)))
            .collect()
    }

    /// The mean of `value(run, evaluation index)` across runs at each common transition count
    /// where every run has a value.
    fn mean_at_common(
        &self,
        value: impl Fn(&RobustnessCurve, usize) -> Option<f64>,
    ) -> Vec<(f64, f64)> {
        self.common_transitions()
            .into_iter()
            .filter_map(|t| {
                let vals: Option<Vec<f64>> = self
                    .runs
                    .iter()
                    .map(|r| {
                        let k = r.transitions.iter().position(|&x| x == t)?;
                        value(r, k)
                    })
                    .collect();
                let vals = vals?;
                Some((t / 1e6, vals.iter().sum::<f64>() / vals.len() as f64))
            })
            .collect()
    }

    /// Mean grid survival (%) across runs at each common transition count (millions, %).
    pub fn mean_grid_survival(&self) -> Vec<(f64, f64)> {
        self.mean_at_common(|r, k| Some(r.grid_survival[k]))
    }
}

impl Figure for RobustnessCurveSet {
    fn size(&self) -> (u32, u32) {
        (1500, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let colours = series_rgb(&self.runs.iter().map(|r| &r.title).collect::<Vec<_>>());
        let mut lines: Vec<SurvivalLine> = self
            .runs
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let pts = r
                    .transitions
                    .iter()
                    .zip(&r.grid_survival)
                    .map(|(&t, &s)| (t / 1e6, s))
                    .collect();
                (r.title.clone(), colours[i], 2, pts)
            })
            .collect();
        if self.runs.len() >= 2 {
            lines.push((
                format!("mean of {} runs", self.runs.len()),
                BLACK,
                3,
                self.mean_grid_survival(),
            ));
        }
        let c50: Vec<DirectionLine> = Direction::ALL
            .iter()
            .map(|&d| {
                let pts = self.mean_at_common(|r, k| {
                    r.c50.iter().find(|(x, _)| *x == d).and_then(|(_, v)| v[k])
                });
                (d, pts)
            })
            .filter(|(_, pts)| !pts.is_empty())
            .collect();
        let caption = if self.runs.len() >= 2 {
            format!("c50 per direction, mean of {} runs", self.runs.len())
        } else {
            "c50 per direction".to_string()
        };
        draw_robustness(
            root,
            &self.title,
            &lines,
            (&caption, &c50),
            &self.references,
            (&self.switches, &self.ceilings),
        )
    }
}

/// The legend box of a chart in its lower right corner.
fn lower_right_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
) -> DrawResult {
    e(chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font((FAMILY, 14))
        .position(SeriesLabelPosition::LowerRight)
        .draw())
}

/// A labelled grid-survival line of the robustness figure: label, colour, stroke width, points
/// (millions of transitions, %).
type SurvivalLine = (String, RGBColor, u32, Vec<(f64, f64)>);

/// The c50 points of one direction (millions of transitions, m/s).
type DirectionLine = (Direction, Vec<(f64, f64)>);

/// Draws the two robustness panels: grid survival lines with dashed references, and c50 per
/// direction (points in millions of transitions).
fn draw_robustness<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    lines: &[SurvivalLine],
    (c50_caption, c50): (&str, &[DirectionLine]),
    references: &[(String, f64)],
    curriculum: (&[f64], &[f64]),
) -> DrawResult {
    e(root.fill(&WHITE))?;
    let root = e(root.titled(
        &format!("Robustness vs training transitions: {title}"),
        (FAMILY, 24),
    ))?;
    let panels = root.split_evenly((1, 2));
    let x_max = lines
        .iter()
        .flat_map(|l| l.3.iter().map(|p| p.0))
        .fold(1.0, f64::max)
        * 1.05;
    let lo = lines
        .iter()
        .flat_map(|l| l.3.iter().map(|p| p.1))
        .chain(references.iter().map(|r| r.1))
        .fold(100.0, f64::min);
    let y0 = (lo - 10.0).clamp(0.0, 90.0).floor();
    let c_max = c50
        .iter()
        .flat_map(|(_, v)| v.iter().map(|p| p.1))
        .fold(1.0, f64::max)
        * 1.1;
    // panel 1: grid survival
    let mut chart = transitions_panel(
        &panels[0],
        ("Quick-grid survival (eq. 11)", "Grid survival (%)"),
        x_max,
        (y0, 100.0),
        curriculum,
    )?;
    for (i, (label, v)) in references.iter().enumerate() {
        let c = RGBColor(90, 90, 90).mix(1.0 - 0.25 * i as f64);
        let v = *v;
        e(chart.draw_series(DashedLineSeries::new(
            [(0.0, v), (x_max, v)],
            8,
            5,
            ShapeStyle::from(c).stroke_width(2),
        )))?
        .label(format!("{label} ({v:.1} %)"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    for (label, c, width, pts) in lines {
        let (c, width) = (*c, *width);
        e(chart.draw_series(LineSeries::new(
            pts.iter().cloned(),
            ShapeStyle::from(c).stroke_width(width),
        )))?
        .label(label.clone())
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(width + 1))
        });
        e(chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled()))))?;
    }
    lower_right_legend(&mut chart)?;
    // panel 2: c50 per direction
    let mut chart = transitions_panel(
        &panels[1],
        (c50_caption, "c50 (m/s)"),
        x_max,
        (0.0, c_max),
        curriculum,
    )?;
    for (i, (d, pts)) in c50.iter().enumerate() {
        let c = direction_colour(i);
        e(chart.draw_series(LineSeries::new(
            pts.iter().cloned(),
            ShapeStyle::from(c).stroke_width(2),
        )))?
        .label(capitalised(&d.name()))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3)));
        e(chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled()))))?;
    }
    lower_right_legend(&mut chart)?;
    Ok(())
}

/// Draws a [`RobustnessCurve`]; the format follows the extension of `path`.
pub fn plot_robustness_curve(curve: &RobustnessCurve, path: &Path) -> Result<(), EvalError> {
    let n = curve.transitions.len();
    if n == 0 {
        return Err(EvalError::InvalidArgument {
            name: "curve",
            reason: "no progress evaluations to draw".into(),
        });
    }
    if curve.grid_survival.len() != n || curve.c50.iter().any(|(_, v)| v.len() != n) {
        return Err(EvalError::InvalidArgument {
            name: "curve",
            reason: "grid survival and every c50 series need one entry per progress evaluation"
                .into(),
        });
    }
    render(curve, path)
}

/// Draws a [`RobustnessCurveSet`]; the format follows the extension of `path`.
pub fn plot_robustness_curve_set(set: &RobustnessCurveSet, path: &Path) -> Result<(), EvalError> {
    if set.runs.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "runs",
            reason: "at least one run with progress evaluations is needed".into(),
        });
    }
    for r in &set.runs {
        let n = r.transitions.len();
        if n == 0 || r.grid_survival.len() != n || r.c50.iter().any(|(_, v)| v.len() != n) {
            return Err(EvalError::InvalidArgument {
                name: "runs",
                reason: format!(
                    "run `{}`: needs at least one progress evaluation, and one grid survival and c50 entry per evaluation",
                    r.title
                ),
            });
        }
    }
    render(set, path)
}
