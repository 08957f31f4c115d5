mod common;

use common::{grid10, synthetic_instance};
use locoref_eval::plots::{
    ensure_font, plot_c50_deltas, plot_nominal, plot_robustness_curve, plot_survival_curves,
    PlotFormat, RobustnessCurve,
};
use locoref_eval::stats::NominalRecord;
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

/// Decodes a PNG, checks its size, and returns the fraction of non-white pixels.
fn check_png(path: &Path, w: u32, h: u32) -> f64 {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (w, h));
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let px = &buf[..info.buffer_size()];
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
            });
        }
    }
    let png = dir.join("nominal.png");
    plot_nominal(&recs, &png).unwrap();
    let ink = check_png(&png, 1300, 950);
    assert!(ink > 0.005, "ink {ink}");
    let svg = dir.join("nominal.svg");
    plot_nominal(&recs, &svg).unwrap();
    check_svg(&svg, &["Fixed cadence", "Torque RMS", "Cost of transport"]);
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
