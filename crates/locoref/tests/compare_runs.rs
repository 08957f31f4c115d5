//! `locoref compare-runs`: two run folders side by side at equal transitions; `locoref plot`
//! of several runs (Fig. 3 and the robustness curves of the seeds in one figure).

use locoref_test_support::tempdir::fresh_pid_dir;
use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_locoref");

/// A run folder with `n` logged iterations of 1000 transitions whose falls are `falls(k)`.
fn fake_run(dir: &Path, n: u64, falls: impl Fn(u64) -> u64, clip: f64) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(
        dir.join("config.toml"),
        "[train]\nenvs = 10\nrollout_steps = 100\nminibatch = 100\n\
         [env.disturbance]\nswitch_transitions = [3000, 6000]\n",
    )
    .unwrap();
    let mut log = String::new();
    for k in 1..=n {
        let ceiling = if k <= 3 {
            1.0
        } else if k <= 6 {
            2.0
        } else {
            3.0
        };
        log.push_str(
            &serde_json::json!({
                "iteration": k, "transitions": 1000 * k, "disturbance_ceiling": ceiling,
                "episodes": 10, "falls": falls(k), "mean_episode_length": 100.0,
                "timeout_fraction": 1.0 - falls(k) as f64 / 10.0, "mean_episode_return": 1.0,
                "mean_reward": 0.5 + 0.01 * k as f64, "reward_terms": [], "kl": 0.0,
                "learning_rate": 1e-5, "policy_std": 0.3, "surrogate_loss": 0.0,
                "value_loss": 0.0, "entropy": 0.0, "clip_fraction": clip, "grad_norm": 0.0,
                "rollout_s": 1.0, "update_s": 1.0, "env_fps": 1000.0,
                "explained_variance": 0.5
            })
            .to_string(),
        );
        log.push('\n');
    }
    std::fs::write(dir.join("metrics.jsonl"), log).unwrap();
}

/// `compare-runs ROOT/a ROOT/b --out OUT --window 2`, which must succeed; its comparison.json.
fn compare_a_and_b(root: &Path, out: &Path) -> serde_json::Value {
    let st = Command::new(BIN)
        .args(["compare-runs"])
        .arg(root.join("a"))
        .arg(root.join("b"))
        .arg("--out")
        .arg(out)
        .args(["--window", "2"])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("comparison.json")).unwrap()).unwrap()
}

#[test]
fn iterations_a_log_lacks_are_left_out_of_every_run_so_that_rows_stay_equal_transitions() {
    let root = fresh_pid_dir("locoref-compare-gap");
    fake_run(&root.join("a"), 8, |k| k % 2, 0.05);
    fake_run(&root.join("b"), 8, |k| k, 0.05);
    // b's log lost iterations 3 and 4 (a file rewritten under its running job)
    let log = root.join("b/metrics.jsonl");
    let kept: String = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .filter(|l| {
            let it = serde_json::from_str::<serde_json::Value>(l).unwrap()["iteration"].clone();
            it != 3 && it != 4
        })
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&log, kept).unwrap();
    let out = root.join("cmp");
    let v = compare_a_and_b(&root, &out);
    assert_eq!(v["common_iterations"], 6);
    assert_eq!(v["missing_iterations"], serde_json::json!([[], [3, 4]]));
    // windows of 2 common iterations: [1,2], [5,6], [7,8]; both runs' rows are the same
    // iterations (b's falls are its iteration numbers: 5 + 6 over 2000 transitions)
    let w = v["windows"].as_array().unwrap();
    assert_eq!(w.len(), 3);
    assert_eq!(w[1]["transitions_end"], 6000);
    for (r, want) in [(0, 0.5), (1, 5.5)] {
        assert_eq!(w[1]["runs"][r]["iterations"], serde_json::json!([5, 6]));
        let f = w[1]["runs"][r]["falls_per_1000_transitions"]
            .as_f64()
            .unwrap();
        assert!((f - want).abs() < 1e-12, "run {r}: {f}");
    }
    // phase 2 (2 m/s, iterations 4–6) keeps its common iterations 5–6
    assert_eq!(
        v["phases"][1]["iterations"],
        serde_json::json!([5, 6]),
        "{v}"
    );
    let md = std::fs::read_to_string(out.join("comparison.md")).unwrap();
    assert!(
        md.contains("b lacks iteration(s) 3–4 of its log: left out of every run's rows"),
        "{md}"
    );
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn runs_are_compared_per_window_and_curriculum_phase_at_equal_transitions() {
    let root = fresh_pid_dir("locoref-compare-ok");
    fake_run(&root.join("a"), 8, |k| k % 2, 0.05);
    fake_run(&root.join("b"), 7, |_| 2, 0.4);
    let out = root.join("cmp");
    let v = compare_a_and_b(&root, &out);
    assert_eq!(
        v["common_iterations"], 7,
        "only the iterations both runs have"
    );
    // windows of 2 iterations: [1,2], [3,4], [5,6], [7]
    let w = v["windows"].as_array().unwrap();
    assert_eq!(w.len(), 4);
    // run a, iterations 1–2: falls 1 + 0 over 2000 transitions = 0.5 per 1000
    let fa = w[0]["runs"][0]["falls_per_1000_transitions"]
        .as_f64()
        .unwrap();
    assert!((fa - 0.5).abs() < 1e-12, "{fa}");
    let fb = w[0]["runs"][1]["falls_per_1000_transitions"]
        .as_f64()
        .unwrap();
    assert!((fb - 2.0).abs() < 1e-12, "{fb}");
    // phases by ceiling: 1 m/s = iterations 1–3, 2 m/s = 4–6, 3 m/s = 7
    let ph = v["phases"].as_array().unwrap();
    assert_eq!(ph.len(), 3);
    assert_eq!(ph[1]["iterations"], serde_json::json!([4, 6]));
    // run a in phase 2: falls 0 + 1 + 0 over 3000 transitions
    let f = ph[1]["runs"][0]["all"]["falls_per_1000_transitions"]
        .as_f64()
        .unwrap();
    assert!((f - 1.0 / 3.0).abs() < 1e-12, "{f}");
    let c = ph[0]["runs"][1]["all"]["clip_fraction"].as_f64().unwrap();
    assert!((c - 0.4).abs() < 1e-12);
    for f in [
        "comparison.md",
        "training-comparison.png",
        "training-comparison.svg",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    // runs with other iteration sizes are not comparable
    std::fs::write(
        root.join("b").join("config.toml"),
        "[train]\nenvs = 20\nrollout_steps = 100\nminibatch = 100\n",
    )
    .unwrap();
    let st = Command::new(BIN)
        .args(["compare-runs"])
        .arg(root.join("a"))
        .arg(root.join("b"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!st.status.success());
    assert!(String::from_utf8_lossy(&st.stderr).contains("transitions per iteration"));
    std::fs::remove_dir_all(&root).ok();
}

/// A `progress.json` of quick-grid evaluations at the given transitions and survivals.
fn fake_progress(dir: &Path, rows: &[(u64, f64)]) {
    let rows: Vec<serde_json::Value> = rows
        .iter()
        .map(|&(t, s)| {
            serde_json::json!({
                "iteration": t / 1000, "transitions": t, "grid_survival_percent": s,
                "undisturbed_survival_percent": 100.0,
                "c50": {"forward": 3.0, "backward": 4.0, "left": 3.5, "right": 3.4,
                        "up": null, "down": 2.5}
            })
        })
        .collect();
    std::fs::write(
        dir.join("progress.json"),
        serde_json::to_string(&rows).unwrap(),
    )
    .unwrap();
}

#[test]
fn several_runs_are_plotted_in_one_figure_each() {
    let root = fresh_pid_dir("locoref-plot-runs");
    let (a, b) = (root.join("seed-a"), root.join("seed-b"));
    fake_run(&a, 8, |k| k % 2, 0.05);
    fake_run(&b, 5, |_| 2, 0.4);
    fake_progress(&a, &[(2000, 70.0), (4000, 80.0)]);
    let out = root.join("fig");
    let run = |extra: &[&str]| {
        Command::new(BIN)
            .arg("plot")
            .arg(&a)
            .arg(&b)
            .args(extra)
            .output()
            .unwrap()
    };
    // several runs need an output folder of their own
    let st = run(&[]);
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("--out") && err.contains("2 given"), "{err}");
    let st = run(&["--out", out.to_str().unwrap()]);
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(
        stdout.contains("seed-b: no progress evaluation yet"),
        "{stdout}"
    );
    // 100-step episodes that are 70–100 % timeouts of a 20 s limit at 100 Hz: staggered ones,
    // ending within the first ⌈2000 / 100⌉ iterations of the pool's start
    assert!(
        stdout.contains(
            "seed-a: episode length and timeout fraction of 8 iteration(s) left out, where the \
             staggered first episodes of 1 pool start(s) end (iterations 1–8)"
        ),
        "{stdout}"
    );
    let svg = std::fs::read_to_string(out.join("training.svg")).unwrap();
    assert!(
        svg.contains("seed-a") && svg.contains("seed-b"),
        "both runs labelled"
    );
    assert!(out.join("training.png").is_file());
    let svg = std::fs::read_to_string(out.join("robustness.svg")).unwrap();
    assert!(svg.contains("seed-a") && !svg.contains("seed-b"));
    assert!(
        !svg.contains("mean of"),
        "one run with progress: no mean line"
    );
    // both with progress evaluations: their mean is drawn
    fake_progress(&b, &[(2000, 74.0), (4000, 76.0)]);
    let st = run(&["--out", out.to_str().unwrap()]);
    assert!(st.status.success());
    let svg = std::fs::read_to_string(out.join("robustness.svg")).unwrap();
    assert!(svg.contains("seed-b") && svg.contains("mean of 2 runs"));
    assert!(out.join("robustness.png").is_file());
}
