mod common;

use common::{grid10, synthetic_instance};
use locoref_eval::stats::{c50_deltas, instance_c50, nominal_means, NominalRecord};
use locoref_eval::{c50_from_curve, grid_score, Direction, GridSpec, MeanSd, ResultSet, C50};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

fn c50(points: &[(f64, f64)]) -> C50 {
    c50_from_curve(points).unwrap()
}

#[test]
fn c50_interpolates_linearly_at_the_crossing() {
    // Between (2, 80) and (3, 40): 2 + (80 - 50) / (80 - 40) = 2.75.
    let c = c50(&[(1.0, 100.0), (2.0, 80.0), (3.0, 40.0), (4.0, 0.0)]);
    assert!(!c.censored);
    assert!(close(c.value, 2.75), "{c:?}");
    // Exactly 50 % is not below: the crossing is the next segment, starting at 50 → c50 = 1.
    let c = c50(&[(1.0, 50.0), (2.0, 0.0)]);
    assert!(close(c.value, 1.0) && !c.censored, "{c:?}");
}

#[test]
fn c50_uses_the_first_crossing_and_ignores_recrossings() {
    // First drop below 50 between (1.0, 80) and (1.5, 40): 1.0 + 30/40 · 0.5 = 1.375;
    // the recovery to 60 at 2.0 and the second drop are ignored.
    let c = c50(&[
        (0.5, 100.0),
        (1.0, 80.0),
        (1.5, 40.0),
        (2.0, 60.0),
        (2.5, 10.0),
    ]);
    assert!(close(c.value, 1.375) && !c.censored, "{c:?}");
    // Input order does not matter.
    let c2 = c50(&[
        (2.5, 10.0),
        (1.5, 40.0),
        (0.5, 100.0),
        (2.0, 60.0),
        (1.0, 80.0),
    ]);
    assert_eq!(c, c2);
}

#[test]
fn c50_below_half_at_first_magnitude_interpolates_from_implied_full_survival_at_zero() {
    // From (0, 100) to (0.5, 20): 50 · 0.5 / 80 = 0.3125.
    let c = c50(&[(0.5, 20.0), (1.0, 0.0)]);
    assert!(close(c.value, 0.3125) && !c.censored, "{c:?}");
}

#[test]
fn c50_is_right_censored_when_the_curve_never_drops_below_half() {
    let c = c50(&[(1.0, 100.0), (3.0, 90.0), (5.0, 55.0)]);
    assert_eq!(
        c,
        C50 {
            value: 5.0,
            censored: true
        }
    );
    let c = c50(&[(1.0, 100.0), (5.0, 50.0)]);
    assert_eq!(
        c,
        C50 {
            value: 5.0,
            censored: true
        }
    );
    assert!(c50_from_curve(&[]).is_none());
}

/// Backward: 100 % up to 3.0, then 90, 80, 70, 70 at 5.0 (never below 50 on the grid).
fn backward_counts(j: usize) -> u32 {
    [10, 10, 10, 10, 10, 10, 9, 8, 7, 7][j]
}

#[test]
fn c50_extension_points_resolve_a_censored_direction() {
    let g = grid10();
    let with_ext = synthetic_instance(
        "s0",
        &g,
        |d, j| {
            if d == Direction::Backward {
                backward_counts(j)
            } else {
                10 - j as u32
            }
        },
        10,
        &[(Direction::Backward, 5.5, 6), (Direction::Backward, 6.0, 3)],
    );
    // Grid only: censored at 5.0.
    let no_ext = without_extension(&with_ext);
    let set = ResultSet::new("no-ext", vec![no_ext]);
    assert_eq!(
        set.c50(Direction::Backward).unwrap(),
        Some(C50 {
            value: 5.0,
            censored: true
        })
    );
    // With extension: between (5.5, 60) and (6.0, 30): 5.5 + 10/30 · 0.5 = 5.6667.
    let set = ResultSet::new("ext", vec![with_ext.clone()]);
    let c = set.c50(Direction::Backward).unwrap().unwrap();
    assert!(close(c.value, 5.5 + 0.5 / 3.0) && !c.censored, "{c:?}");
    assert_eq!(instance_c50(&with_ext, Direction::Backward), Some(c));
    // Extension cells do not change the grid score.
    assert_eq!(
        grid_score(&with_ext),
        grid_score(&without_extension(&with_ext))
    );
    // Forward: 10 - j survivors of 10 → 100, 90, ... at 0.5 .. 5.0; below 50 first at j = 6 (40 %,
    // 3.5 m/s) from (3.0, 50): c50 = 3.0.
    let f = set.c50(Direction::Forward).unwrap().unwrap();
    assert!(close(f.value, 3.0) && !f.censored, "{f:?}");
}

fn without_extension(i: &locoref_eval::InstanceResults) -> locoref_eval::InstanceResults {
    let mut i = i.clone();
    i.extension.clear();
    i
}

#[test]
fn mean_curve_extension_stops_where_an_instance_has_no_point() {
    let g = grid10();
    let back = |d: Direction, j: usize| {
        if d == Direction::Backward {
            backward_counts(j)
        } else {
            0
        }
    };
    // s0 drops below 50 % at 5.5 (its extension ends there); s1 continues.
    let s0 = synthetic_instance("s0", &g, back, 10, &[(Direction::Backward, 5.5, 4)]);
    let s1 = synthetic_instance(
        "s1",
        &g,
        back,
        10,
        &[
            (Direction::Backward, 5.5, 8),
            (Direction::Backward, 6.0, 6),
            (Direction::Backward, 6.5, 2),
        ],
    );
    let set = ResultSet::new("two", vec![s0, s1]);
    let curve = set.mean_curve(Direction::Backward, true).unwrap();
    assert_eq!(curve.len(), 11);
    let last = curve.last().unwrap();
    assert!(last.extension && close(last.magnitude, 5.5) && close(last.survival.mean, 60.0));
    // Mean curve never below 50 over the common points → censored at 5.5.
    assert_eq!(
        set.c50(Direction::Backward).unwrap(),
        Some(C50 {
            value: 5.5,
            censored: true
        })
    );
}

#[test]
fn grid_score_matches_hand_computation_and_excludes_control_and_extension() {
    let g = grid10();
    // Instance a: survival 100, 90, ..., 10 % along magnitudes in every direction → G = 55.
    let a = synthetic_instance(
        "a",
        &g,
        |_, j| 10 - j as u32,
        0,
        &[(Direction::Left, 5.5, 10)],
    );
    assert!(close(grid_score(&a), 55.0));
    // Instance b: like a, but forward survives 100 % everywhere: (6·55 + 45) / 6 = 62.5.
    let b = synthetic_instance(
        "b",
        &g,
        |d, j| {
            if d == Direction::Forward {
                10
            } else {
                10 - j as u32
            }
        },
        10,
        &[],
    );
    assert!(close(grid_score(&b), (5.0 * 55.0 + 100.0) / 6.0));
    // Instance c: Fwd, Left, Up at 40 %, Back, Right, Down at 50 % → 45.
    let c = synthetic_instance(
        "c",
        &g,
        |d, _| if d.index() % 2 == 0 { 4 } else { 5 },
        10,
        &[],
    );
    assert!(close(grid_score(&c), 45.0));
    let set = ResultSet::new("P", vec![a, b, c]);
    let ms = set.grid_score().unwrap();
    // Mean (55 + 62.5 + 45) / 3 = 54.1667.
    // Deviations 0.8333, 8.3333, −9.1667; squares sum 154.1667; / 2 = 77.0833; sqrt = 8.77971.
    assert!(close(ms.mean, 54.166_666_666_666_67) && ms.n == 3, "{ms:?}");
    assert!((ms.sd.unwrap() - 8.779_711).abs() < 1e-6, "{ms:?}");
}

#[test]
fn mean_and_sample_sd_across_instances() {
    let ms = MeanSd::from_values(&[77.0, 78.0, 79.5]).unwrap();
    assert!(close(ms.mean, 78.166_666_666_666_67));
    // Sample variance: (1.1667² + 0.1667² + 1.3333²) / 2 = 1.583333…
    assert!(close(ms.sd.unwrap(), 1.583_333_333_333_333_3_f64.sqrt()));
    assert_eq!(ms.format(2), "78.17 ± 1.26");
    let one = MeanSd::from_values(&[50.35]).unwrap();
    assert_eq!(one.sd, None);
    assert_eq!(one.format(2), "50.35");
    assert!(MeanSd::from_values(&[]).is_none());
}

#[test]
fn per_cell_mean_and_sd_across_instances() {
    let g = GridSpec {
        directions: vec![Direction::Left, Direction::Up],
        magnitudes: vec![1.0, 2.0],
        episodes_per_cell: 10,
        include_undisturbed: false,
        extension: None,
    };
    // Left 2.0 survives 10, 8, 9 of 10 in three instances → 90 ± 10.
    let mk = |name: &str, k: u32| {
        synthetic_instance(
            name,
            &g,
            move |d, j| {
                if d == Direction::Left && j == 1 {
                    k
                } else {
                    10
                }
            },
            0,
            &[],
        )
    };
    let set = ResultSet::new("P", vec![mk("a", 10), mk("b", 8), mk("c", 9)]);
    let cells = set.cell_summaries().unwrap();
    assert_eq!(cells.len(), 4);
    let left2 = cells
        .iter()
        .find(|c| c.direction == Direction::Left && close(c.magnitude, 2.0))
        .unwrap();
    assert!(close(left2.survival.mean, 90.0) && close(left2.survival.sd.unwrap(), 10.0));
    let up1 = &cells[2];
    assert!(close(up1.survival.mean, 100.0) && close(up1.survival.sd.unwrap(), 0.0));
    assert!(set.undisturbed_survival().is_none());
}

#[test]
fn inconsistent_instances_are_rejected() {
    let a = synthetic_instance("a", &grid10(), |_, _| 10, 10, &[]);
    let b = synthetic_instance("b", &GridSpec::quick(), |_, _| 10, 10, &[]);
    let set = ResultSet::new("mixed", vec![a.clone(), b]);
    let err = set.grid_score().unwrap_err().to_string();
    assert!(
        err.contains("mixed") && err.contains("different grid"),
        "{err}"
    );
    let dup = ResultSet::new("dup", vec![a.clone(), a]);
    assert!(dup.grid_score().unwrap_err().to_string().contains("twice"));
}

#[test]
fn c50_deltas_per_direction() {
    let g = grid10();
    // Reference: left c50 = 3.0 (50 % at 3.0, 40 % at 3.5); arm: left one magnitude step earlier: 2.5.
    let r = synthetic_instance("r", &g, |_, j| 10 - j as u32, 10, &[]);
    let a = synthetic_instance(
        "a",
        &g,
        |d, j| {
            if d == Direction::Left {
                (9 - j as i32).max(0) as u32
            } else if d == Direction::Backward {
                10
            } else {
                10 - j as u32
            }
        },
        10,
        &[],
    );
    let reference = ResultSet::new("ref", vec![r]);
    let arm = ResultSet::new("arm", vec![a]);
    let d = c50_deltas(&reference, &arm).unwrap();
    assert_eq!(d.len(), 6);
    let left = d.iter().find(|x| x.direction == Direction::Left).unwrap();
    // Arm left: 90 % at 0.5, ..., 50 % at 2.5, 40 % at 3.0 → c50 = 2.5; delta = −0.5.
    assert!(close(left.delta, -0.5) && !left.censored, "{left:?}");
    let back = d
        .iter()
        .find(|x| x.direction == Direction::Backward)
        .unwrap();
    assert!(back.censored && close(back.delta, 2.0), "{back:?}");
    let fwd = d
        .iter()
        .find(|x| x.direction == Direction::Forward)
        .unwrap();
    assert!(close(fwd.delta, 0.0) && !fwd.censored);
}

#[test]
fn nominal_means_per_controller_in_first_appearance_order() {
    let rec = |c: &str, e: u32, v: f64, t: f64, p: f64, cot: f64| NominalRecord {
        controller: c.into(),
        episode: e,
        forward_speed: v,
        torque_rms: t,
        mean_abs_power: p,
        cost_of_transport: cot,
        fell: false,
    };
    let records = vec![
        rec("B", 0, 0.8, 5.0, 100.0, 0.8),
        rec("A", 0, 0.7, 4.0, 90.0, 0.9),
        rec("B", 1, 0.9, 7.0, 110.0, 1.0),
    ];
    let m = nominal_means(&records);
    assert_eq!(m.len(), 2);
    assert_eq!(m[0].controller, "B");
    assert_eq!(m[0].episodes, 2);
    assert!(close(m[0].forward_speed, 0.85));
    assert!(close(m[0].torque_rms, 6.0));
    assert!(close(m[0].mean_abs_power, 105.0));
    assert!(close(m[0].cost_of_transport, 0.9));
    assert_eq!(m[1].controller, "A");
    assert!(close(m[1].torque_rms, 4.0));
    assert_eq!(m[0].fell, 0);
}

#[test]
fn nominal_means_are_the_survivors_and_count_the_falls() {
    let rec = |e: u32, v: f64, fell: bool| NominalRecord {
        controller: "C".into(),
        episode: e,
        forward_speed: v,
        torque_rms: 10.0 + e as f64,
        mean_abs_power: 100.0,
        cost_of_transport: 1.0,
        fell,
    };
    // a trial that fell after a few steps at a crawl does not pull the tracked speed down
    let m = &nominal_means(&[rec(0, 0.8, false), rec(1, 0.1, true), rec(2, 0.7, false)])[0];
    assert_eq!((m.episodes, m.fell), (3, 1));
    assert!(close(m.forward_speed, 0.75));
    assert!(close(m.torque_rms, 11.0));
    // every trial fell: the means of all of them rather than of none
    let m = &nominal_means(&[rec(0, 0.2, true), rec(1, 0.4, true)])[0];
    assert_eq!((m.episodes, m.fell), (2, 2));
    assert!(close(m.forward_speed, 0.3));
    // `fell` is written only when true, so a survivor's record reads and writes as before the
    // field; a record without it (an older nominal.json) did not fall
    let survivor = serde_json::to_value(rec(0, 0.8, false)).unwrap();
    assert!(survivor.get("fell").is_none(), "{survivor}");
    let fallen = serde_json::to_value(rec(1, 0.1, true)).unwrap();
    assert_eq!(fallen["fell"], true);
    let old: NominalRecord = serde_json::from_value(survivor).unwrap();
    assert!(!old.fell);
    let means = serde_json::to_value(&nominal_means(&[rec(0, 0.8, false)])[0]).unwrap();
    assert!(means.get("fell").is_none(), "{means}");
}
