mod common;

use common::{grid10, small_grid, synthetic_instance, LogisticRunner, MIDPOINTS};
use locoref_eval::report::{
    nominal_markdown, parse_results_json, read_results_json, results_csv, results_json,
    write_results_json,
};
use locoref_eval::stats::NominalRecord;
use locoref_eval::{
    compare, load_result_set, markdown_report, run_grid, save_result_set, Direction, EvalError,
    ResultSet, C50,
};
use locoref_test_support::scratch;

/// Three instances with grid scores 55, 62.5 and 45 (mean 54.17 ± 8.78), backward censored,
/// left c50 = 3.0, undisturbed 100 %.
fn proposed() -> ResultSet {
    let g = grid10();
    let a = synthetic_instance(
        "seed0",
        &g,
        |_, j| 10 - j as u32,
        10,
        &[(Direction::Left, 5.5, 10)],
    );
    let b = synthetic_instance(
        "seed1",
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
    let c = synthetic_instance(
        "seed2",
        &g,
        |d, _| if d.index() % 2 == 0 { 4 } else { 5 },
        10,
        &[],
    );
    ResultSet::new("Proposed", vec![a, b, c])
}

/// One fixed controller: 50 % everywhere except backward 100 % (→ "> 5.0").
fn mpc() -> ResultSet {
    let g = grid10();
    let a = synthetic_instance(
        "fixed",
        &g,
        |d, j| match d {
            Direction::Backward => 10,
            Direction::Left => 9u32.saturating_sub(j as u32),
            _ => 5,
        },
        10,
        &[],
    );
    ResultSet::new("MPC+WBIC", vec![a])
}

#[test]
fn json_round_trip_preserves_every_cell() {
    // Real runner output (floats from the runner) and synthetic sets both round-trip exactly.
    let dir = scratch!("json_round_trip");
    let runner = LogisticRunner::new(MIDPOINTS);
    let inst = run_grid(
        &runner,
        &small_grid(),
        "seed0",
        3,
        &dir.join("cache"),
        2,
        |_, _| {},
    )
    .unwrap();
    let inst1 = run_grid(
        &runner,
        &small_grid(),
        "seed1",
        3,
        &dir.join("cache"),
        2,
        |_, _| {},
    )
    .unwrap();
    let set = ResultSet::new("Fake", vec![inst, inst1]);
    let path = dir.join("results.json");
    write_results_json(&set, &path).unwrap();
    assert_eq!(read_results_json(&path).unwrap(), set);
    let p = proposed();
    assert_eq!(
        parse_results_json(&results_json(&p).unwrap(), None).unwrap(),
        p
    );
    // The file uses plain key names and carries a derived summary.
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(v["controller"], "Fake");
    assert!(v["summary"]["grid_score"]["mean"].is_number());
    let cell = &v["instances"][0]["cells"][0];
    assert_eq!(cell["direction"], "forward");
    assert_eq!(cell["magnitude"], 1.0);
    assert!(cell["survival_pct"].is_number() && cell["outcomes"][0]["seed"].is_u64());
    assert!(v["instances"][0]["undisturbed"]["direction"].is_null());
}

#[test]
fn save_and_load_a_results_folder() {
    let dir = scratch!("save_load");
    let p = proposed();
    save_result_set(&p, &dir).unwrap();
    for f in ["results.json", "results.csv", "report.md"] {
        assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 0, "{f}");
    }
    assert_eq!(load_result_set(&dir).unwrap(), p);
    assert_eq!(load_result_set(&dir.join("results.json")).unwrap(), p);
}

#[test]
fn malformed_results_name_the_file_and_field() {
    let dir = scratch!("malformed_results");
    let path = dir.join("results.json");
    write_results_json(&proposed(), &path).unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    v["instances"][1]["cells"][3]["survived"] = serde_json::json!(2);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    let err = read_results_json(&path).unwrap_err();
    assert!(matches!(err, EvalError::InvalidResults { .. }));
    let msg = err.to_string();
    assert!(
        msg.contains(&path.display().to_string()) && msg.contains("instances[1].cells[3].survived"),
        "{msg}"
    );
    std::fs::write(
        &path,
        "{\"format\": \"locoref-eval-results-v1\", \"controller\": 3}",
    )
    .unwrap();
    let msg = read_results_json(&path).unwrap_err().to_string();
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    let missing = dir.join("nope.json");
    let msg = read_results_json(&missing).unwrap_err().to_string();
    assert!(msg.contains("nope.json"), "{msg}");
}

#[test]
fn csv_has_one_row_per_instance_and_cell() {
    let p = proposed();
    let csv = results_csv(&p);
    let lines: Vec<&str> = csv.lines().collect();
    // 3 instances × (60 grid + 1 undisturbed) + 1 extension row + header.
    assert_eq!(lines.len(), 1 + 3 * 61 + 1);
    assert_eq!(
        lines[0],
        "controller,instance,base_seed,kind,direction,magnitude,episodes,survived,survival_pct"
    );
    assert_eq!(lines[1], "Proposed,seed0,0,grid,forward,0.5,10,10,100");
    assert!(lines.contains(&"Proposed,seed0,0,undisturbed,none,0,10,10,100"));
    assert!(lines.contains(&"Proposed,seed0,0,extension,left,5.5,10,10,100"));
    assert!(lines.contains(&"Proposed,seed2,0,grid,backward,5,10,5,50"));
    let quoted = results_csv(&ResultSet::new("a,\"b\"", vec![]));
    assert_eq!(quoted.lines().count(), 1);
}

#[test]
fn markdown_report_contains_the_expected_numbers() {
    let md = markdown_report(&proposed()).unwrap();
    // Table IV: mean ± sample SD of (55, 62.5, 45).
    assert!(md.contains("| Proposed | 3 | 54.17 ± 8.78 |"), "{md}");
    // c50 on the mean curves (seed0: 100 − 10 j %, seed1: same but forward 100 %, seed2: 40 % for
    // Fwd/Left/Up and 50 % for Back/Right/Down):
    // Fwd  (240 − 10 j)/3 never < 50 → "> 5.0".
    // Back (250 − 20 j)/3: 50 at 3.0, 43.3 at 3.5 → 3.00. Right and Down likewise.
    // Left (240 − 20 j)/3: 53.3 at 2.5, 46.7 at 3.0 → 2.5 + 3.33/6.67 · 0.5 = 2.75. Up likewise.
    // seed0's left extension point is not used: the other instances lack it.
    assert!(
        md.contains("| Proposed | > 5.0 | 3.00 | 2.75 | 3.00 | 2.75 | 3.00 |"),
        "{md}"
    );
    // Undisturbed: 100 % for every instance.
    assert!(md.contains("| Proposed | 100.00 ± 0.00 | 30 |"), "{md}");
    // Per-instance grid scores.
    assert!(md.contains("| Proposed | seed0 | 0 | 55.00 |"), "{md}");
    assert!(md.contains("| Proposed | seed1 | 0 | 62.50 |"), "{md}");
    // Per-direction survival: Forward 0.5 m/s = 100, 100, 40 → 80.0 ± 34.6.
    assert!(md.contains("| 0.5 | 80.0 ± 34.6 |"), "{md}");
    // The extension row for left is shown only where every instance has it: not here.
    assert!(!md.contains("5.5 (ext.)"), "{md}");
}

#[test]
fn single_instance_reports_a_single_value_and_censored_c50() {
    let md = markdown_report(&mpc()).unwrap();
    // 4 directions at 50 %, backward 100 %, left 90, 80, …, 0, 0 → (4·500 + 1000 + 450) / 60.
    let g = (4.0 * 500.0 + 1000.0 + 450.0) / 60.0;
    assert!(md.contains(&format!("| MPC+WBIC | 1 | {g:.2} |")), "{md}");
    assert!(md.contains("> 5.0"), "{md}");
    // Left: 90 … 50 % at 2.5, 40 % at 3.0 → c50 = 2.50.
    assert_eq!(
        mpc().c50(Direction::Left).unwrap(),
        Some(C50 {
            value: 2.5,
            censored: false
        })
    );
    assert!(
        md.contains("| MPC+WBIC | > 5.0 | > 5.0 | 2.50 | > 5.0 | > 5.0 | > 5.0 |"),
        "{md}"
    );
}

#[test]
fn compare_renders_sets_side_by_side() {
    let sets = [proposed(), mpc()];
    let md = compare(&sets).unwrap();
    assert!(md.contains("| Proposed | 3 | 54.17 ± 8.78 |"), "{md}");
    assert!(md.contains("| MPC+WBIC | 1 | 57.50 |"), "{md}");
    assert!(md.contains("## Δc50 relative to Proposed (m/s)"), "{md}");
    // MPC − Proposed: Fwd 5.0 − 5.0 (both censored), Back 5.0 − 3.0 (censored), Left 2.50 − 2.75,
    // Right 5.0 − 3.0, Up 5.0 − 2.75, Down 5.0 − 3.0.
    assert!(
        md.contains("| MPC+WBIC | +0.00* | +2.00* | -0.25 | +2.00* | +2.25* | +2.00* |"),
        "{md}"
    );
    assert!(md.contains("| Δv (m/s) | Proposed | MPC+WBIC |"), "{md}");
    assert!(compare(&[]).is_err());
}

#[test]
fn extension_rows_are_marked_in_reports() {
    let g = grid10();
    let a = synthetic_instance(
        "s",
        &g,
        |_, _| 10,
        10,
        &[(Direction::Backward, 5.5, 8), (Direction::Backward, 6.0, 2)],
    );
    let md = markdown_report(&ResultSet::new("X", vec![a])).unwrap();
    assert!(md.contains("| 5.5 (ext.) | 80.0 |"), "{md}");
    assert!(md.contains("| 6.0 (ext.) | 20.0 |"), "{md}");
    // Backward c50 from extension: 5.5 + 30/60 · 0.5 = 5.75.
    assert!(md.contains("| X | > 5.0 | 5.75 |"), "{md}");
}

#[test]
fn nominal_table_lists_controller_means() {
    let recs = vec![
        NominalRecord {
            controller: "Ours".into(),
            episode: 0,
            forward_speed: 0.8,
            torque_rms: 6.0,
            mean_abs_power: 120.0,
            cost_of_transport: 1.0,
            fell: false,
        },
        NominalRecord {
            controller: "Ours".into(),
            episode: 1,
            forward_speed: 0.9,
            torque_rms: 7.0,
            mean_abs_power: 100.0,
            cost_of_transport: 0.8,
            fell: false,
        },
    ];
    let md = nominal_markdown(&recs);
    assert!(
        md.contains("| Ours | 2 | 0.850 | 6.50 | 110.0 | 0.900 |"),
        "{md}"
    );
    // The caller writes the section's heading: the table carries none of its own.
    assert!(md.starts_with("| Controller | Trials |"), "{md}");
    assert!(!md.contains("fell"), "{md}");
    // a trial that fell is counted beside the trials and left out of the means
    let mut with_fall = recs.clone();
    with_fall[1].fell = true;
    let md = nominal_markdown(&with_fall);
    assert!(
        md.contains("| Ours | 2 (1 fell) | 0.800 | 6.00 | 120.0 | 1.000 |"),
        "{md}"
    );
    assert!(md.contains("trials that did not fall"), "{md}");
    // No trials: a sentence that says so, not a table without rows.
    let none = nominal_markdown(&[]);
    assert!(!none.contains('|'), "{none}");
    assert!(none.contains("No undisturbed trials"), "{none}");
}

/// Splits a Markdown table row into its cells at the `|` that are not escaped.
fn cells(row: &str) -> Vec<String> {
    let mut out = vec![String::new()];
    let mut escaped = false;
    for c in row.trim().trim_matches('|').chars() {
        if c == '|' && !escaped {
            out.push(String::new());
        } else {
            out.last_mut().unwrap().push(c);
        }
        escaped = c == '\\' && !escaped;
    }
    out.into_iter().map(|c| c.trim().to_string()).collect()
}

#[test]
fn names_render_as_literal_text_in_report_tables() {
    let name = "a|b <i>x</i> [x](y) `c`";
    let g = grid10();
    let inst = synthetic_instance("s|<0>", &g, |_, j| 10 - j as u32, 10, &[]);
    let set = ResultSet::new(name, vec![inst]);
    let escaped = "a\\|b &lt;i&gt;x&lt;/i&gt; \\[x\\](y) \\`c\\`";
    for md in [
        markdown_report(&set).unwrap(),
        compare(&[set.clone(), mpc()]).unwrap(),
    ] {
        assert!(!md.contains("<i>") && !md.contains("[x](y)"), "{md}");
        let header = md
            .lines()
            .find(|l| l.starts_with("| Controller |"))
            .unwrap();
        let width = cells(header).len();
        let row = md
            .lines()
            .find(|l| l.starts_with("| a\\|b"))
            .unwrap_or_else(|| panic!("no row for the name: {md}"));
        let c = cells(row);
        assert_eq!(c.len(), width, "the name split the row: {row}");
        assert_eq!(c[0], escaped, "{row}");
    }
    let md = markdown_report(&set).unwrap();
    assert!(md.contains("| s\\|&lt;0&gt; |"), "{md}");
    assert_eq!(
        locoref_eval::report::md_text("plain_name 1.0"),
        "plain_name 1.0"
    );
}

/// seed0 loses its first episodes at 2.5 m/s upward (so 100 % through 2.0 m/s); seed1 loses
/// one at the smallest magnitude in every direction (through none).
fn through_set() -> ResultSet {
    let g = grid10();
    let a = synthetic_instance(
        "seed0",
        &g,
        |d, j| {
            if j <= 3 || (d != Direction::Up && j <= 5) {
                10
            } else {
                3
            }
        },
        10,
        &[],
    );
    let b = synthetic_instance("seed1", &g, |_, j| if j == 0 { 9 } else { 10 }, 8, &[]);
    ResultSet::new("Proposed", vec![a, b])
}

#[test]
fn per_instance_rows_give_full_survival_through_and_undisturbed_episodes() {
    let set = through_set();
    assert_eq!(
        locoref_eval::stats::full_survival_through(&set.instances[0]),
        Some(2.0)
    );
    assert_eq!(
        locoref_eval::stats::full_survival_through(&set.instances[1]),
        None
    );
    let md = compare(std::slice::from_ref(&set)).unwrap();
    assert!(md.contains("100 % through (m/s) | Undisturbed |"), "{md}");
    let row = md
        .lines()
        .find(|l| l.starts_with("| Proposed | seed0 |"))
        .unwrap();
    assert!(row.ends_with("| 2.0 | 10/10 |"), "{row}");
    let row = md
        .lines()
        .find(|l| l.starts_with("| Proposed | seed1 |"))
        .unwrap();
    assert!(row.ends_with("| none | 8/10 |"), "{row}");
}

#[test]
fn comparison_json_has_the_set_mean_sd_and_each_instance() {
    let set = through_set();
    let v = locoref_eval::report::compare_json(&[set.clone(), mpc()]).unwrap();
    let s = &v["sets"][0];
    assert_eq!(s["controller"], "Proposed");
    let g = set.grid_score().unwrap();
    // seed0: 24 cells at 100, 10 at 100 and 2 at 30 (2.5–3.0), 24 at 30 → 69.67; seed1: 99.0
    assert!((g.mean - (4180.0 / 60.0 + 99.0) / 2.0).abs() < 1e-9);
    assert_eq!(s["grid_survival_percent"].as_f64(), Some(g.mean));
    assert_eq!(s["grid_survival_sd_percent"].as_f64(), g.sd);
    let inst = s["instances"].as_array().unwrap();
    assert_eq!(inst.len(), 2);
    assert!((inst[0]["grid_survival_percent"].as_f64().unwrap() - 4180.0 / 60.0).abs() < 1e-9);
    assert_eq!(inst[0]["full_survival_through"].as_f64(), Some(2.0));
    assert!(inst[1]["full_survival_through"].is_null());
    assert_eq!(inst[1]["undisturbed_survived"], 8);
    assert_eq!(inst[1]["undisturbed_episodes"], 10);
    // seed0's upward curve: 100 through 2.0, 30 from 2.5 → c50 between 2.0 and 2.5
    let up = inst[0]["c50"]["up"]["c50"].as_f64().unwrap();
    assert!(up > 2.0 && up < 2.5, "{up}");
    assert_eq!(inst[0]["c50"]["up"]["censored"], false);
    // one fixed controller: no SD, backward censored at 5.0
    let m = &v["sets"][1];
    assert!(m["grid_survival_sd_percent"].is_null());
    assert_eq!(m["c50"]["backward"]["censored"], true);
    assert_eq!(m["c50"]["backward"]["c50"].as_f64(), Some(5.0));
}

#[test]
fn the_cell_that_varies_most_across_instances_is_named_with_its_direction_c50_span() {
    // Forward 5.0 m/s: seed0 10 %, seed1 100 %, seed2 40 % → mean 50, SD √2100 = 45.83, the
    // largest of every scored cell (forward 4.5: 20, 100, 40 → 41.63; any cell elsewhere: ≤ 34.64).
    let set = proposed();
    let c = set.most_variable_cell().unwrap().unwrap();
    assert_eq!((c.direction, c.magnitude), (Direction::Forward, 5.0));
    assert!((c.survival.sd.unwrap() - 2100f64.sqrt()).abs() < 1e-9);
    assert!((c.survival.mean - 50.0).abs() < 1e-9);
    // one instance: no variation to report
    assert_eq!(mpc().most_variable_cell().unwrap(), None);

    let md = compare(&[set.clone(), mpc()]).unwrap();
    assert!(md.contains("## Variation across instances"), "{md}");
    let row = md
        .lines()
        .find(|l| l.starts_with("| Proposed | 3 | 45.8 |"))
        .unwrap_or_else(|| panic!("{md}"));
    assert!(row.contains("| forward 5.0 m/s (50.0 ± 45.8) |"), "{row}");
    // seed1 never drops below 50 % forward: the span ends censored at the grid's top
    assert!(row.ends_with(" to > 5.0 |"), "{row}");
    // ... and no row for the fixed controller, which has one instance
    let section = md.split("## Variation across instances").nth(1).unwrap();
    let section = section.split("\n## ").next().unwrap();
    assert!(!section.contains("MPC+WBIC"), "{section}");
    // a single-instance set alone gets no section
    assert!(!compare(&[mpc()])
        .unwrap()
        .contains("Variation across instances"));

    let v = locoref_eval::report::compare_json(&[set, mpc()]).unwrap();
    let m = &v["sets"][0]["most_variable_cell"];
    assert_eq!(m["direction"], "forward");
    assert_eq!(m["magnitude"].as_f64(), Some(5.0));
    assert!((m["survival_sd_percent"].as_f64().unwrap() - 2100f64.sqrt()).abs() < 1e-9);
    assert_eq!(m["instance_c50"].as_array().unwrap().len(), 3);
    assert_eq!(m["instance_c50"][1]["censored"], true);
    assert!(v["sets"][1]["most_variable_cell"].is_null());
}
