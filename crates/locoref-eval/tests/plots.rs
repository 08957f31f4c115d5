mod common;

use common::{grid10, synthetic_instance};
use locoref_eval::grid::splitmix64;
use locoref_eval::plots::palette::{series_colours, SeriesKind};
use locoref_eval::plots::{
    ensure_font, plot_c50_deltas, plot_c50_polar, plot_nominal, plot_robustness_curve,
    plot_robustness_curve_set, plot_survival_curves, plot_training_curves_set, PlotFormat,
    RobustnessCurve, RobustnessCurveSet, TrainingCurves, TrainingCurvesSet,
};
use locoref_eval::stats::{c50_deltas, NominalRecord};
use locoref_eval::{Direction, EvalError, ResultSet};
use locoref_test_support::scratch;
use std::path::Path;

fn set(name: &str, shift: u32, seeds: usize) -> ResultSet {
    let g = grid10();
    let instances = (0..seeds)
        .map(|k| {
            synthetic_instance(
                &format!("seed{k}"),
                &g,
                move |d, j| {
                    let base = 14 + d.index() as u32 + shift + k as u32;
                    base.saturating_sub(j as u32 * 2).min(10)
                },
                10,
                &[],
            )
        })
        .collect();
    ResultSet::new(name, instances)
}

/// Decodes an RGB PNG of size `w` × `h` into its pixels, row by row.
fn decode_png(path: &Path, w: u32, h: u32) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (w, h));
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    buf
}

/// Decodes a PNG, checks its size, and returns the fraction of non-white pixels.
fn check_png(path: &Path, w: u32, h: u32) -> f64 {
    let px = decode_png(path, w, h);
    let ink = px.chunks(3).filter(|p| p.iter().any(|&c| c < 200)).count();
    ink as f64 / (w * h) as f64
}

fn check_svg(path: &Path, needles: &[&str]) {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(
        text.starts_with("<svg") || text.contains("<svg "),
        "not an SVG"
    );
    assert!(text.trim_end().ends_with("</svg>"));
    for n in needles {
        assert!(text.contains(n), "SVG lacks {n}");
    }
}

#[test]
fn font_is_found_on_this_machine() {
    let p = ensure_font().expect("a system font (Debian: fonts-dejavu-core)");
    assert!(p.is_file());
}

#[test]
fn survival_curves_png_and_svg() {
    let dir = scratch!("plot_survival");
    let sets = [set("Proposed", 4, 3), set("MPC+WBIC", 0, 1)];
    let png = dir.join("survival.png");
    let svg = dir.join("survival.svg");
    plot_survival_curves(&sets, &png).unwrap();
    plot_survival_curves(&sets, &svg).unwrap();
    let ink = check_png(&png, 1500, 950);
    assert!(ink > 0.01 && ink < 0.6, "ink {ink}");
    check_svg(
        &svg,
        &["Proposed", "MPC+WBIC", "Forward", "Down", "Survival (%)"],
    );
}

#[test]
fn c50_delta_heatmap_png_and_svg() {
    let dir = scratch!("plot_heatmap");
    let reference = set("Unablated", 4, 3);
    let arms = [
        set("No foothold", 0, 1),
        set("Fixed cadence", 2, 1),
        set("Fixed GRF", 6, 1),
    ];
    let png = dir.join("c50_delta.png");
    plot_c50_deltas(&reference, &arms, &png).unwrap();
    let ink = check_png(&png, 1000, 170 + 70 * 3);
    assert!(ink > 0.05, "ink {ink}");
    let svg = dir.join("c50_delta.svg");
    plot_c50_deltas(&reference, &arms, &svg).unwrap();
    check_svg(&svg, &["No foothold", "Fixed GRF", "Fwd", "Down"]);
    assert!(plot_c50_deltas(&reference, &[], &svg).is_err());
}

#[test]
fn nominal_panels_png_and_svg() {
    let dir = scratch!("plot_nominal");
    let mut recs = Vec::new();
    for (c, name) in ["Unablated", "Fixed cadence", "No foothold"]
        .iter()
        .enumerate()
    {
        for e in 0..5u32 {
            recs.push(NominalRecord {
                controller: name.to_string(),
                episode: e,
                forward_speed: 0.75 + 0.05 * c as f64 + 0.01 * e as f64,
                torque_rms: 6.0 - c as f64 * 0.5 + 0.1 * e as f64,
                mean_abs_power: 120.0 - 10.0 * c as f64 + e as f64,
                cost_of_transport: 1.0 - 0.1 * c as f64 + 0.01 * e as f64,
                fell: false,
            });
        }
    }
    let png = dir.join("nominal.png");
    plot_nominal(&recs, &png).unwrap();
    let ink = check_png(&png, 1300, 950);
    assert!(ink > 0.005, "ink {ink}");
    let svg = dir.join("nominal.svg");
    plot_nominal(&recs, &svg).unwrap();
    check_svg(&svg, &["Fixed cadence", "torque RMS", "Mechanical CoT"]);
}

#[test]
fn figure_format_follows_the_extension() {
    assert_eq!(
        PlotFormat::from_path(Path::new("a/b.PNG")).unwrap(),
        PlotFormat::Png
    );
    assert_eq!(
        PlotFormat::from_path(Path::new("b.svg")).unwrap(),
        PlotFormat::Svg
    );
    let dir = scratch!("plot_bad_ext");
    let err = plot_survival_curves(&[set("X", 0, 1)], &dir.join("fig.jpg")).unwrap_err();
    assert!(err.to_string().contains("fig.jpg"), "{err}");
    assert!(!dir.join("fig.jpg").exists());
}

#[test]
fn missing_font_error_names_the_package_and_paths() {
    let err = EvalError::FontMissing {
        searched: vec!["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf".into()],
    };
    let msg = err.to_string();
    assert!(
        msg.contains("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"),
        "{msg}"
    );
    assert!(
        msg.contains("fonts-dejavu-core") && msg.contains("LOCOREF_FONT"),
        "{msg}"
    );
    let _ = Direction::ALL;
}

#[test]
fn robustness_curve_png_and_svg_and_bad_lengths() {
    let dir = scratch!("plot-robustness");
    let mut curve = RobustnessCurve {
        transitions: vec![10e6, 20e6, 30e6],
        grid_survival: vec![74.2, 76.7, 85.6],
        c50: Direction::ALL
            .iter()
            .map(|&d| (d, vec![Some(3.0), None, Some(3.5 + d.index() as f64 * 0.1)]))
            .collect(),
        references: vec![("backbone".into(), 73.5)],
        ceilings: vec![1.0, 2.0, 3.0],
        switches: vec![8e6, 24e6],
        title: "run".into(),
    };
    let png = dir.join("r.png");
    plot_robustness_curve(&curve, &png).unwrap();
    assert!(check_png(&png, 1500, 560) > 0.01, "the figure has ink");
    let svg = dir.join("r.svg");
    plot_robustness_curve(&curve, &svg).unwrap();
    check_svg(
        &svg,
        &[
            "Robustness vs training transitions",
            "backbone (73.5 %)",
            "Backward",
        ],
    );
    curve.c50[2].1.pop();
    let e = plot_robustness_curve(&curve, &svg).unwrap_err().to_string();
    assert!(e.contains("one entry per progress evaluation"), "{e}");
    curve.transitions.clear();
    let e = plot_robustness_curve(&curve, &svg).unwrap_err().to_string();
    assert!(e.contains("no progress evaluations"), "{e}");
}

fn training_run(title: &str, n: usize, offset: f64) -> TrainingCurves {
    TrainingCurves {
        transitions: (1..=n).map(|k| k as f64 * 131072.0).collect(),
        episode_length_s: (0..n).map(|k| Some(5.0 + k as f64 + offset)).collect(),
        timeout_fraction: (0..n)
            .map(|k| (k > 0).then_some(0.5 + offset / 10.0))
            .collect(),
        mean_reward: (0..n).map(|k| 0.7 + 0.01 * k as f64 + offset).collect(),
        falls_per_1000: (0..n).map(|k| 0.3 - 0.01 * k as f64).collect(),
        ceilings: vec![1.0, 2.0, 3.0],
        switches: vec![0.3e6, 0.6e6],
        title: title.into(),
    }
}

#[test]
fn training_curves_of_several_runs_one_colour_and_label_each() {
    let dir = scratch!("plot-training-set");
    let mut set = TrainingCurvesSet {
        runs: vec![
            training_run("proposed-s0", 8, 0.0),
            training_run("proposed-s1", 5, 0.2),
        ],
        title: "2 runs".into(),
    };
    let png = dir.join("t.png");
    plot_training_curves_set(&set, &png).unwrap();
    assert!(check_png(&png, 1300, 900) > 0.01, "the figure has ink");
    let svg = dir.join("t.svg");
    plot_training_curves_set(&set, &svg).unwrap();
    check_svg(
        &svg,
        &[
            "Training curves (unsmoothed): 2 runs",
            "proposed-s0",
            "proposed-s1",
            "Timeout fraction",
            "Falls per 1000 transitions",
        ],
    );
    // the two runs are drawn in different colours (the palette's first two)
    let text = std::fs::read_to_string(&svg).unwrap();
    let strokes: std::collections::BTreeSet<&str> = text
        .match_indices("polyline fill=\"none\" opacity=\"1\" stroke=\"")
        .map(|(i, m)| &text[i + m.len()..])
        .filter(|rest| rest[7..].starts_with("\" stroke-width=\"2\""))
        .map(|rest| &rest[..7])
        .collect();
    assert_eq!(
        strokes.len(),
        2,
        "one data-line colour per run: {strokes:?}"
    );
    // a run without falls drops the fourth panel for all
    set.runs[1].falls_per_1000.clear();
    plot_training_curves_set(&set, &png).unwrap();
    check_png(&png, 1500, 520);
    set.runs[1].mean_reward.pop();
    let e = plot_training_curves_set(&set, &svg)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("proposed-s1") && e.contains("one entry per iteration"),
        "{e}"
    );
    set.runs.clear();
    let e = plot_training_curves_set(&set, &svg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("at least one training run"), "{e}");
}

#[test]
fn training_curves_stay_inside_their_panels_at_one_iteration_spikes() {
    // An unsmoothed log has dips of a few iterations (a pool start's staggered episodes when
    // not left out, or a bad iteration) between neighbours less than a pixel apart. Drawn as one thick polyline, the
    // inner join of such a spike reaches far past it: in the PNG it ran out of the panel,
    // through the figure's title. Nothing of the runs' colours may land in the title band.
    let dir = scratch!("plot-training-spikes");
    // Three runs of 650 iterations (the plan's), a pixel or less apart, with dips recovering
    // over a few iterations (as in the logs: 19.5 s, then 2.8, 7.0, 11.7 s) at pseudo-random
    // iterations: the failure needs particular pixel geometry, which some of them hit.
    let n = 650;
    let mut draws = 0u64;
    let mut uniform = move || {
        draws += 1;
        (splitmix64(draws) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut runs = Vec::new();
    for r in 0..3 {
        let mut run = training_run(&format!("spiky-{r}"), n, 0.0);
        let (mut len, mut falls) = (Vec::new(), Vec::new());
        while len.len() < n {
            if uniform() < 0.03 {
                for &f in &[0.15, 0.4, 0.65][..(n - len.len()).min(3)] {
                    len.push(Some(2.5 + f * 17.0 * uniform().max(0.5)));
                    falls.push(0.3 * (1.0 - f) * uniform());
                }
            } else {
                len.push(Some(18.0 + 2.0 * uniform()));
                falls.push(0.02 + 0.03 * uniform());
            }
        }
        run.episode_length_s = len;
        run.falls_per_1000 = falls;
        runs.push(run);
    }
    let set = TrainingCurvesSet {
        runs,
        title: "spikes".into(),
    };
    let png = dir.join("t.png");
    plot_training_curves_set(&set, &png).unwrap();
    let (w, h) = (1300usize, 900usize);
    let px = decode_png(&png, w as u32, h as u32);
    let colours = series_colours(&["spiky-0", "spiky-1", "spiky-2"]);
    let is_run = |x: usize, y: usize| {
        colours
            .iter()
            .any(|c| px[3 * (y * w + x)..3 * (y * w + x) + 3] == *c)
    };
    let run_pixels = |rows: std::ops::Range<usize>| {
        rows.flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| is_run(x, y))
            .count()
    };
    // nothing in the title band above the first row of panels (their captions start below
    // it), nor in the bottom rows under the lower panels' axis labels
    for (rows, place) in [
        (0..34, "in the title band"),
        (h - 8..h, "below the lower panels"),
    ] {
        let stray = run_pixels(rows);
        assert_eq!(stray, 0, "{stray} pixels of the runs' lines {place}");
    }
    assert!(run_pixels(0..h) > 0, "the runs are drawn at all");
}

fn progress_run(title: &str, transitions: &[f64], survival: &[f64]) -> RobustnessCurve {
    RobustnessCurve {
        transitions: transitions.to_vec(),
        grid_survival: survival.to_vec(),
        c50: Direction::ALL
            .iter()
            .map(|&d| {
                let v = survival
                    .iter()
                    .map(|s| (d != Direction::Up || *s > 75.0).then_some(s / 20.0))
                    .collect();
                (d, v)
            })
            .collect(),
        references: Vec::new(),
        ceilings: Vec::new(),
        switches: Vec::new(),
        title: title.into(),
    }
}

#[test]
fn robustness_curves_of_several_runs_with_their_mean() {
    let dir = scratch!("plot-robustness-set");
    let mut set = RobustnessCurveSet {
        runs: vec![
            progress_run("s0", &[10e6, 20e6, 30e6], &[70.0, 80.0, 90.0]),
            progress_run("s1", &[10e6, 20e6], &[74.0, 76.0]),
            progress_run("s2", &[10e6, 20e6, 30e6], &[72.0, 78.0, 84.0]),
        ],
        references: vec![("backbone".into(), 73.5)],
        ceilings: vec![1.0, 2.0, 3.0],
        switches: vec![8e6, 24e6],
        title: "3 runs".into(),
    };
    // the mean is taken only where every run evaluated (s1 has no 30 M evaluation)
    assert_eq!(set.common_transitions(), vec![10e6, 20e6]);
    let mean = set.mean_grid_survival();
    assert_eq!(mean.len(), 2);
    assert!((mean[0].0 - 10.0).abs() < 1e-12 && (mean[0].1 - 72.0).abs() < 1e-12);
    assert!((mean[1].0 - 20.0).abs() < 1e-12 && (mean[1].1 - 78.0).abs() < 1e-12);
    let png = dir.join("r.png");
    plot_robustness_curve_set(&set, &png).unwrap();
    assert!(check_png(&png, 1500, 560) > 0.01, "the figure has ink");
    let svg = dir.join("r.svg");
    plot_robustness_curve_set(&set, &svg).unwrap();
    check_svg(
        &svg,
        &[
            "Robustness vs training transitions: 3 runs",
            "mean of 3 runs",
            "c50 per direction, mean of 3 runs",
            "backbone (73.5 %)",
            "s1",
            "Forward",
        ],
    );
    set.runs[2].grid_survival.pop();
    let e = plot_robustness_curve_set(&set, &svg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("run `s2`"), "{e}");
    set.runs.clear();
    let e = plot_robustness_curve_set(&set, &svg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("at least one run"), "{e}");
}

/// Pixels of `png` (size `w` × `h`) exactly of colour `c`.
fn pixels_of(png: &Path, w: u32, h: u32, c: [u8; 3]) -> usize {
    decode_png(png, w, h)
        .chunks(3)
        .filter(|p| *p == c.as_slice())
        .count()
}

#[test]
fn c50_delta_heatmap_fills_its_cells_for_any_number_of_arms() {
    // With one arm the cells once had no height: the values floated over an empty axis.
    let dir = scratch!("plot_heatmap_rows");
    let reference = set("unablated", 4, 1);
    let arms: Vec<ResultSet> = (0..4)
        .map(|k| set(&format!("arm{k}"), [0, 9, 2, 7][k], 1))
        .collect();
    for k in 1..=arms.len() {
        let png = dir.join(format!("c50_delta_{k}.png"));
        plot_c50_deltas(&reference, &arms[..k], &png).unwrap();
        let (w, h) = (1000, 170 + 70 * k as u32);
        // the largest |Δ| sets the scale: its cell is the diverging map's end colour, a cell
        // at least 100 × 60 pixels less its label
        let deltas: Vec<f64> = arms[..k]
            .iter()
            .flat_map(|a| c50_deltas(&reference, a).unwrap())
            .filter(|d| d.direction.is_paper())
            .map(|d| d.delta)
            .collect();
        let worst = deltas
            .iter()
            .copied()
            .fold(0.0, |m: f64, d| if d.abs() > m.abs() { d } else { m });
        assert!(
            worst.abs() > 0.1,
            "test data with a clear effect: {deltas:?}"
        );
        let end = if worst < 0.0 {
            [214, 39, 40]
        } else {
            [31, 119, 180]
        };
        let n_end = deltas
            .iter()
            .filter(|d| (d.abs() - worst.abs()).abs() < 1e-12)
            .count();
        let filled = pixels_of(&png, w, h, end);
        assert!(
            filled >= n_end * 4000,
            "{k} arm(s): {filled} pixels of the end colour for {n_end} cell(s)"
        );
        // and every cell is coloured: at most a sixth of the plot area left white
        let px = decode_png(&png, w, h);
        let (x0, x1, y0, y1) = (
            260usize,
            980usize,
            h as usize - 60 - 65 * k,
            h as usize - 60,
        );
        let white = (y0..y1)
            .flat_map(|y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| px[3 * (y * w as usize + x)..][..3] == [255, 255, 255])
            .count();
        assert!(
            white * 6 < (x1 - x0) * (y1 - y0),
            "{k} arm(s): {white} white pixels in the cell area"
        );
    }
}

#[test]
fn every_figure_draws_one_row_one_series_one_point() {
    let dir = scratch!("plot_one_row");
    let one = [set("proposed", 4, 1)];
    let png = dir.join("s.png");
    plot_survival_curves(&one, &png).unwrap();
    assert!(pixels_of(&png, 1500, 950, SeriesKind::Proposed.colour().unwrap()) > 500);
    plot_c50_polar(&one, &png).unwrap();
    assert!(pixels_of(&png, 900, 960, SeriesKind::Proposed.colour().unwrap()) > 200);
    let rec = NominalRecord {
        controller: "proposed".into(),
        episode: 0,
        forward_speed: 0.8,
        torque_rms: 10.0,
        mean_abs_power: 400.0,
        cost_of_transport: 4.0,
        fell: false,
    };
    plot_nominal(std::slice::from_ref(&rec), &png).unwrap();
    // one episode, one mean: four panels of a dot under a diamond
    assert!(check_png(&png, 1300, 950) > 0.005);
    let run = training_run("proposed-s0", 1, 0.0);
    plot_training_curves_set(
        &TrainingCurvesSet {
            runs: vec![run],
            title: "one".into(),
        },
        &png,
    )
    .unwrap();
    assert!(pixels_of(&png, 1300, 900, SeriesKind::Proposed.colour().unwrap()) > 20);
}

#[test]
fn a_controller_kind_has_one_colour_in_every_figure() {
    // backbone was green in the survival figure and red in the polar one (its place in the
    // figure's list picked the colour)
    let dir = scratch!("plot_kind_colours");
    let backbone = SeriesKind::Backbone.colour().unwrap();
    let proposed = SeriesKind::Proposed.colour().unwrap();
    let survival = dir.join("survival.png");
    plot_survival_curves(&[set("proposed", 4, 1), set("backbone", 0, 1)], &survival).unwrap();
    let polar = dir.join("polar.png");
    plot_c50_polar(&[set("backbone", 0, 1), set("mpc_wbic", 2, 1)], &polar).unwrap();
    let heat = dir.join("nominal.png");
    let rec = |c: &str, v: f64| NominalRecord {
        controller: c.into(),
        episode: 0,
        forward_speed: v,
        torque_rms: v,
        mean_abs_power: v,
        cost_of_transport: v,
        fell: false,
    };
    plot_nominal(&[rec("mpc_wbic", 1.0), rec("backbone", 2.0)], &heat).unwrap();
    for (png, w, h) in [
        (&survival, 1500, 950),
        (&polar, 900, 960),
        (&heat, 1300, 950),
    ] {
        let n = pixels_of(png, w, h, backbone);
        assert!(
            n > 100,
            "{}: {n} pixels of the backbone's colour",
            png.display()
        );
    }
    assert!(pixels_of(&survival, 1500, 950, proposed) > 100);
    assert_eq!(
        pixels_of(&polar, 900, 960, proposed),
        0,
        "no proposed set drawn"
    );
}
