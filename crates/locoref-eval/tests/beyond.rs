//! The protocols beyond the paper's grid: direction sets (`--directions`), their names, vectors
//! and serialised form; recovery metrics on scripted trajectories; and their statistics.

use locoref_eval::grid::{parse_directions, Direction, DirectionKind};
use locoref_eval::recovery::{
    quantile, recovery_from_samples, CellRecovery, MotionSample, RecoveryConfig, RecoveryRecord,
};
use locoref_eval::{CellSpec, GridSpec};

#[test]
fn cardinal_is_the_paper_six_and_horizontal_4_is_its_horizontal_cells_exactly() {
    assert_eq!(
        parse_directions("cardinal", DirectionKind::Linear).unwrap(),
        Direction::ALL.to_vec()
    );
    assert_eq!(
        parse_directions("cardinal", DirectionKind::Angular).unwrap(),
        Direction::ANGULAR.to_vec()
    );
    let h4 = parse_directions("horizontal:4", DirectionKind::Linear).unwrap();
    assert_eq!(
        h4,
        vec![
            Direction::Forward,
            Direction::Left,
            Direction::Backward,
            Direction::Right
        ]
    );
    // the same cells bit for bit: Δv_b, identity, cache name
    for d in &h4 {
        let cell = CellSpec::new(*d, 2.5);
        let paper = Direction::ALL.iter().find(|p| *p == d).unwrap();
        assert_eq!(cell.dv_b(), CellSpec::new(*paper, 2.5).dv_b());
        assert_eq!(cell.key(), CellSpec::new(*paper, 2.5).key());
        assert_eq!(cell.file_stem(), CellSpec::new(*paper, 2.5).file_stem());
        assert!(d.is_paper());
    }
}

#[test]
fn horizontal_n_spaces_unit_vectors_counter_clockwise_from_forward() {
    let h = parse_directions("horizontal:16", DirectionKind::Linear).unwrap();
    assert_eq!(h.len(), 16);
    for (k, d) in h.iter().enumerate() {
        let v = d.unit_vector();
        let a = std::f64::consts::TAU * k as f64 / 16.0;
        assert!((v[0] - a.cos()).abs() < 1e-8 && (v[1] - a.sin()).abs() < 1e-8);
        assert_eq!(v[2], 0.0);
        assert!((d.heading_deg().unwrap() - 22.5 * k as f64).abs() < 1e-6);
        let norm = (v[0] * v[0] + v[1] * v[1]).sqrt();
        assert!((norm - 1.0).abs() < 1e-8);
    }
    assert_eq!(h[1].name(), "heading_022.5");
    assert_eq!(h[1].short_label(), "22.5°");
    assert_eq!(h[4], Direction::Left);
    assert_eq!(h[15].name(), "heading_337.5");
    // the grid accepts them and the cells are distinct
    let mut g = GridSpec::quick();
    g.directions = h;
    g.validate().unwrap();
    let mut keys: Vec<u64> = g.grid_cells().iter().map(|c| c.key()).collect();
    keys.sort_unstable();
    keys.dedup();
    assert_eq!(keys.len(), g.num_grid_cells());
}

#[test]
fn explicit_vectors_are_normalised_and_keep_a_readable_name() {
    let d = parse_directions("1,1,0; 0,-1,1", DirectionKind::Linear).unwrap();
    assert_eq!(d.len(), 2);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let v0 = d[0].unit_vector();
    assert!((v0[0] - s).abs() < 1e-8 && (v0[1] - s).abs() < 1e-8 && v0[2] == 0.0);
    assert_eq!(d[0].name(), "heading_045.0");
    let v1 = d[1].unit_vector();
    assert!(v1[0] == 0.0 && (v1[1] + s).abs() < 1e-8 && (v1[2] - s).abs() < 1e-8);
    assert_eq!(d[1].name(), "vec_0.0000_-0.7071_0.7071");
    // a name parses back to the direction
    assert_eq!(d[1].name().parse::<Direction>().unwrap(), d[1]);
    let cell = CellSpec::new(d[1], 2.0);
    let dv = cell.dv_b();
    assert!((dv[1] + 2.0 * s).abs() < 1e-8 && (dv[2] - 2.0 * s).abs() < 1e-8);
    // an axis given as a vector is the paper's direction
    assert_eq!(
        parse_directions("0,0,-3", DirectionKind::Linear).unwrap(),
        vec![Direction::Down]
    );
    assert_eq!(
        parse_directions("0,0,1", DirectionKind::Angular).unwrap(),
        vec![Direction::YawPos]
    );
}

#[test]
fn bad_direction_sets_are_refused_naming_the_option() {
    for (spec, kind, needle) in [
        ("bogus", DirectionKind::Linear, "three numbers"),
        ("1,0", DirectionKind::Linear, "2 components"),
        ("1,0,0,0", DirectionKind::Linear, "4 components"),
        ("0,0,0", DirectionKind::Linear, "zero"),
        ("1,0,0;0,0,0", DirectionKind::Linear, "vector 2"),
        ("1,0,nan", DirectionKind::Linear, "not finite"),
        ("horizontal:0", DirectionKind::Linear, "at least 1"),
        ("horizontal:x", DirectionKind::Linear, "whole number"),
        ("horizontal:-2", DirectionKind::Linear, "whole number"),
        ("horizontal:4", DirectionKind::Angular, "rotational kick"),
        ("1,0,0;2,0,0", DirectionKind::Linear, "same direction"),
    ] {
        let e = parse_directions(spec, kind).unwrap_err().to_string();
        assert!(e.contains("`directions`"), "{spec}: {e}");
        assert!(e.contains(needle), "{spec}: {e}");
    }
}

#[test]
fn paper_directions_serialise_as_before_and_others_with_their_vector() {
    assert_eq!(serde_json::to_string(&Direction::Left).unwrap(), "\"left\"");
    let h = Direction::heading(std::f64::consts::FRAC_PI_4);
    let v = serde_json::to_value(h).unwrap();
    assert_eq!(v["name"], "heading_045.0");
    assert_eq!(v["kind"], "linear");
    let back: Direction = serde_json::from_value(v).unwrap();
    assert_eq!(back, h);
    let k = serde_json::to_value(Direction::PitchNeg).unwrap();
    assert_eq!(k["name"], "pitch_neg");
    assert_eq!(k["vector"], serde_json::json!([0.0, -1.0, 0.0]));
    assert_eq!(
        serde_json::from_value::<Direction>(k).unwrap(),
        Direction::PitchNeg
    );
    // a name that does not match its vector is refused
    let bad = serde_json::json!({"name": "left", "kind": "linear", "vector": [1.0, 0.0, 0.0]});
    assert!(serde_json::from_value::<Direction>(bad).is_err());
    // a grid cannot mix pushes and kicks
    let mut g = GridSpec::quick();
    g.directions = vec![Direction::Forward, Direction::YawPos];
    assert!(g.validate().unwrap_err().to_string().contains("mixes"));
}

const DT: f64 = 0.002;

/// A scripted trajectory: onset at t = 1 s, then `n` samples; forward speed and yaw rate
/// given per time since onset, lateral drift `y(τ)`, heading `yaw(τ)`.
fn script(
    n: usize,
    speed: impl Fn(f64) -> f64,
    yaw_rate: impl Fn(f64) -> f64,
    y: impl Fn(f64) -> f64,
    yaw: impl Fn(f64) -> f64,
) -> Vec<MotionSample> {
    (0..=n)
        .map(|k| {
            let tau = k as f64 * DT;
            MotionSample {
                t: 1.0 + tau,
                pos_xy_w: [0.8 * tau, y(tau)],
                yaw: yaw(tau),
                forward_speed: speed(tau),
                yaw_rate: yaw_rate(tau),
            }
        })
        .collect()
}

fn raw() -> RecoveryConfig {
    RecoveryConfig {
        smoothing: 0.0,
        ..RecoveryConfig::default()
    }
}

#[test]
fn recovery_time_is_the_first_time_from_which_both_stay_in_band_for_the_hold() {
    // speed off by 0.5 m/s until 1.2 s after onset, a yaw-rate excursion 1.5–1.6 s, then calm
    let s = script(
        2750,
        |t| if t < 1.2 { 0.3 } else { 0.85 },
        |t| if (1.5..1.6).contains(&t) { 0.3 } else { 0.02 },
        |t| 0.1 * (t / 2.0).min(1.0),
        |t| 0.05 * t.min(1.0),
    );
    let r = recovery_from_samples(raw(), DT, 0.8, 5.5, &s).unwrap();
    assert!(!r.censored);
    // the band is first entered at 1.2 s but left at 1.5 s (< 0.5 s later): recovery at 1.6 s
    assert!((r.recovery_time - 1.6).abs() < 2.0 * DT, "{r:?}");
    assert!((r.peak_lateral - 0.1).abs() < 1e-9, "{r:?}");
    assert!((r.final_heading_error - 0.05).abs() < 1e-9);
    // an immediate return: recovered at the first sample after onset
    let calm = script(2750, |_| 0.82, |_| 0.0, |_| 0.0, |_| 0.0);
    let r = recovery_from_samples(raw(), DT, 0.8, 5.5, &calm).unwrap();
    assert!(r.recovery_time <= DT + 1e-12 && !r.censored, "{r:?}");
}

#[test]
fn recovery_is_censored_when_the_hold_does_not_fit_before_the_window_ends() {
    // in band only from 5.2 s: 0.3 s before the 5.5 s window ends, shorter than the hold
    let s = script(
        2750,
        |t| if t < 5.2 { 0.0 } else { 0.8 },
        |_| 0.0,
        |_| 0.0,
        |_| 0.0,
    );
    let r = recovery_from_samples(raw(), DT, 0.8, 5.5, &s).unwrap();
    assert!(r.censored);
    assert_eq!(r.recovery_time, 5.5);
    // from 4.9 s it fits exactly (0.5 s hold ends at 5.4 s)
    let s = script(
        2750,
        |t| if t < 4.9 { 0.0 } else { 0.8 },
        |_| 0.0,
        |_| 0.0,
        |_| 0.0,
    );
    let r = recovery_from_samples(raw(), DT, 0.8, 5.5, &s).unwrap();
    assert!(
        !r.censored && (r.recovery_time - 4.9).abs() < 2.0 * DT,
        "{r:?}"
    );
}

#[test]
fn lateral_displacement_is_measured_from_the_pre_push_heading_and_heading_error_wraps() {
    // heading at onset 90° (walking +y): lateral is the x offset
    let s: Vec<MotionSample> = (0..=100)
        .map(|k| {
            let tau = k as f64 * DT;
            MotionSample {
                t: tau,
                pos_xy_w: [-0.3 * (tau / 0.2).min(1.0), 0.8 * tau],
                yaw: std::f64::consts::FRAC_PI_2 + if k == 100 { 3.0 } else { 0.0 },
                forward_speed: 0.8,
                yaw_rate: 0.0,
            }
        })
        .collect();
    let r = recovery_from_samples(raw(), DT, 0.8, 5.5, &s).unwrap();
    assert!((r.peak_lateral - 0.3).abs() < 1e-9, "{r:?}");
    // 90° + 3 rad − 90° = 3 rad (inside ±π), and a turn past π wraps
    assert!((r.final_heading_error - 3.0).abs() < 1e-9);
    let mut s2 = s.clone();
    s2.last_mut().unwrap().yaw = std::f64::consts::FRAC_PI_2 + 4.0;
    let r2 = recovery_from_samples(raw(), DT, 0.8, 5.5, &s2).unwrap();
    assert!((r2.final_heading_error - (4.0 - std::f64::consts::TAU)).abs() < 1e-9);
}

#[test]
fn smoothing_averages_out_a_trot_oscillation_that_the_raw_band_would_reject() {
    // ±0.15 m/s oscillation at 2.5 Hz (one 0.4 s gait cycle) around the command
    let osc = |t: f64| 0.8 + 0.15 * (std::f64::consts::TAU * 2.5 * t).sin();
    let s = script(2750, osc, |_| 0.0, |_| 0.0, |_| 0.0);
    assert!(
        recovery_from_samples(raw(), DT, 0.8, 5.5, &s)
            .unwrap()
            .censored
    );
    let r = recovery_from_samples(RecoveryConfig::default(), DT, 0.8, 5.5, &s).unwrap();
    assert!(!r.censored && r.recovery_time < 0.5, "{r:?}");
}

#[test]
fn cell_statistics_are_quantiles_with_censoring_flagged() {
    assert_eq!(quantile(&[], 0.5), None);
    assert_eq!(quantile(&[3.0, 1.0, 2.0], 0.5), Some(2.0));
    assert!((quantile(&[1.0, 2.0, 3.0, 4.0], 0.9).unwrap() - 3.7).abs() < 1e-12);
    let rec = |t: f64, censored: bool| RecoveryRecord {
        recovery_time: t,
        censored,
        peak_lateral: t / 10.0,
        final_heading_error: -t / 100.0,
    };
    // 8 recovered, 2 censored at the window: the median is not censored, the p90 is
    let mut rs: Vec<RecoveryRecord> = (1..=8).map(|k| rec(k as f64 * 0.5, false)).collect();
    rs.push(rec(5.5, true));
    rs.push(rec(5.5, true));
    let c = CellRecovery::from_records(&rs).unwrap();
    assert_eq!((c.episodes, c.censored), (10, 2));
    assert!((c.recovery_time.median - 2.75).abs() < 1e-12);
    assert_eq!(c.recovery_time_censored, [false, true]);
    assert!((c.abs_final_heading_error.median - 0.0275).abs() < 1e-12);
    assert!((c.peak_lateral.p90 - 0.55).abs() < 1e-12);
    assert_eq!(CellRecovery::from_records(&[]), None);
}

#[test]
fn recovery_configuration_is_checked() {
    assert!(RecoveryConfig::default().validate().is_ok());
    for bad in [
        RecoveryConfig {
            hold: 0.0,
            ..RecoveryConfig::default()
        },
        RecoveryConfig {
            speed_tolerance: -0.1,
            ..RecoveryConfig::default()
        },
        RecoveryConfig {
            smoothing: f64::NAN,
            ..RecoveryConfig::default()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
}
