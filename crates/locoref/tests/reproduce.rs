//! `locoref reproduce` end to end: plan errors, a tiny plan, kill-and-resume, `--status`.

use locoref_test_support::tempdir::unique_dir;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_locoref");

/// Settings that make a train job a few 256-transition iterations.
const TINY: &str = r#"sets = ["train.envs=8", "train.rollout_steps=32", "train.minibatch=128", "train.checkpoint_every=1", "train.epochs=1""#;

/// Two tiny train jobs (the first with one progress evaluation), an eval of both, a report.
fn tiny_plan(b_transitions: u64) -> String {
    format!(
        r#"
[[job]]
name = "a"
kind = "train"
seed = 0
progress_every = 1024
progress_episodes = 1
{TINY}, "train.total_transitions=1024"]

[[job]]
name = "b"
kind = "train"
seed = 1
progress_every = 0
{TINY}, "train.total_transitions={b_transitions}"]

[[job]]
name = "grid"
kind = "eval"
controllers = ["train:a", "train:b"]
set_name = "tiny"
grid = "quick"
episodes = 1
no_extension = true
nominal = 0

[[job]]
name = "cmp"
kind = "report"
results = ["grid"]
"#
    )
}

fn write_plan(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn reproduce(plan: &Path, out: &Path, extra: &[&str]) -> Output {
    Command::new(BIN)
        .arg("reproduce")
        .arg("--plan")
        .arg(plan)
        .arg("--out")
        .arg(out)
        .args(["--threads", "1"])
        .args(extra)
        .output()
        .unwrap()
}

fn ok(o: &Output) -> String {
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "locoref reproduce failed:\n{text}");
    text
}

fn err(o: &Output) -> String {
    assert!(!o.status.success(), "expected a failure");
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// Starts the plan in the background and SIGKILLs it once `ready(out)` holds.
fn run_and_kill(plan: &Path, out: &Path, ready: impl Fn(&Path) -> bool) {
    let log = std::fs::File::create(out.with_extension("log")).unwrap();
    let mut child = Command::new(BIN)
        .arg("reproduce")
        .arg("--plan")
        .arg(plan)
        .arg("--out")
        .arg(out)
        .args(["--threads", "1"])
        .stdout(Stdio::from(log.try_clone().unwrap()))
        .stderr(Stdio::from(log))
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !ready(out) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the plan ended before the kill point"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "kill point never reached"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
}

fn has_file(dir: &Path, suffix: &str, exclude: &str) -> bool {
    std::fs::read_dir(dir).is_ok_and(|rd| {
        rd.filter_map(|e| e.ok()).any(|e| {
            let n = e.file_name().to_string_lossy().to_string();
            n.ends_with(suffix) && !n.ends_with(exclude) && !n.starts_with('.')
        })
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn plan_errors_name_what_is_wrong() {
    let d = unique_dir("locoref-reproduce-errors");
    let out = d.join("out");
    let cases: [(&str, &[&str]); 6] = [
        (
            "[[job]]\nname = \"a\"\nkind = \"train\"\nbogus_key = 1\n",
            &["bogus_key"],
        ),
        (
            "[[job]]\nname = \"a\"\nkind = \"train\"\nafter = [\"nope\"]\n",
            &["`a`", "nope"],
        ),
        (
            "[[job]]\nname = \"a\"\nkind = \"eval\"\ncontrollers = [\"backbone\"]\nafter = [\"b\"]\n\
             [[job]]\nname = \"b\"\nkind = \"eval\"\ncontrollers = [\"backbone\"]\nafter = [\"a\"]\n",
            &["cycle", "a -> b -> a"],
        ),
        (
            "[[job]]\nname = \"e\"\nkind = \"eval\"\ncontrollers = [\"backbone\"]\n\
             [[job]]\nname = \"g\"\nkind = \"eval\"\ncontrollers = [\"train:e\"]\n",
            &["`g`", "train:e", "not a train job"],
        ),
        (
            "[[job]]\nname = \"a\"\nkind = \"train\"\n[[job]]\nname = \"a\"\nkind = \"train\"\n",
            &["`a`", "twice"],
        ),
        ("[[job]]\nname = \"a\"\nkind = \"fly\"\n", &["fly"]),
    ];
    for (text, needles) in cases {
        let plan = write_plan(&d, "plan.toml", text);
        let e = err(&reproduce(&plan, &out, &["--status"]));
        for n in needles {
            assert!(e.contains(n), "error for\n{text}\nlacks `{n}`: {e}");
        }
    }
    let plan = write_plan(
        &d,
        "plan.toml",
        "[[job]]\nname = \"a\"\nkind = \"train\"\ncontrollers = [\"mpc\"]\n",
    );
    let e = err(&reproduce(&plan, &out, &["--status"]));
    assert!(e.contains("controllers") && e.contains("`a`"), "{e}");
    assert!(!out.exists(), "a refused plan must not create --out");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn tiny_plan_end_to_end_then_kill_during_eval_gives_identical_results() {
    let d = unique_dir("locoref-reproduce-e2e");
    let plan = write_plan(&d, "plan.toml", &tiny_plan(1024));
    let a = d.join("uninterrupted");
    let log = ok(&reproduce(
        &plan,
        &a,
        &["--json", d.join("final.json").to_str().unwrap()],
    ));
    assert!(log.contains("== train job `a` done"), "{log}");
    for f in [
        "a/final.safetensors",
        "a/job.json",
        "a/progress.json",
        "a/progress.csv",
        "a/progress/0.001024M/results.json",
        "a/progress/0.001024M/policy.safetensors",
        "b/final.safetensors",
        "grid/results.json",
        "grid/report.md",
        "cmp/comparison.md",
        "cmp/comparison.json",
        ".gitignore",
    ] {
        assert!(a.join(f).exists(), "missing {f}");
    }
    // only the newest checkpoint is kept
    let cks = std::fs::read_dir(a.join("a/checkpoints")).unwrap().count();
    assert_eq!(cks, 2, "one iter_*.safetensors + its .json");
    let status: serde_json::Value = serde_json::from_slice(&read(&d.join("final.json"))).unwrap();
    let jobs = status["jobs"].as_array().unwrap();
    assert_eq!(jobs.len(), 4);
    assert!(jobs.iter().all(|j| j["state"] == "done"), "{status}");
    assert!(jobs[2]["result"]["grid_survival_percent"].is_number());
    assert_eq!(jobs[0]["result"]["progress_evaluations"], 1);
    let progress: serde_json::Value =
        serde_json::from_slice(&read(&a.join("a/progress.json"))).unwrap();
    assert_eq!(progress[0]["transitions"], 1024);

    // a rerun redoes nothing
    let again = ok(&reproduce(&plan, &a, &[]));
    assert!(again.contains("ran 0 job(s)"), "{again}");
    // a finished eval counts all its cells without its (git-ignored) cell cache
    std::fs::remove_dir_all(a.join("grid/cache")).unwrap();
    let json = d.join("status.json");
    ok(&reproduce(
        &plan,
        &a,
        &["--status", "--json", json.to_str().unwrap()],
    ));
    let st: serde_json::Value = serde_json::from_slice(&read(&json)).unwrap();
    let cells = &st["jobs"][2]["progress"];
    assert!(cells["total_cells"].as_u64().unwrap() > 0, "{st}");
    assert_eq!(cells["cells"], cells["total_cells"], "{st}");

    // changed inputs are refused, naming the job and what changed
    let changed = write_plan(
        &d,
        "changed.toml",
        &tiny_plan(1024).replacen("seed = 0", "seed = 5", 1),
    );
    let e = err(&reproduce(&changed, &a, &[]));
    assert!(
        e.contains("job `a`") && e.contains("spec.seed: 0 -> 5"),
        "{e}"
    );

    // the same trained policies, the eval killed after its first cell, then resumed
    let b = d.join("killed");
    for job in ["a", "b"] {
        copy_dir(&a.join(job), &b.join(job));
    }
    run_and_kill(&plan, &b, |out| {
        has_file(&out.join("grid/cache"), ".json", ".txt")
    });
    assert!(!b.join("grid/results.json").exists(), "killed too late");
    let log = ok(&reproduce(&plan, &b, &[]));
    assert!(!log.contains("train job `a` starts"), "{log}");
    assert_eq!(
        read(&a.join("grid/results.json")),
        read(&b.join("grid/results.json")),
        "an eval killed and resumed must give the uninterrupted results"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn kill_during_training_resumes_from_the_checkpoint() {
    let d = unique_dir("locoref-reproduce-killtrain");
    let iterations = 12u64;
    let plan = write_plan(&d, "plan.toml", &tiny_plan(256 * iterations));
    let c = d.join("c");
    run_and_kill(&plan, &c, |out| {
        has_file(&out.join("b/checkpoints"), ".safetensors", ".tmp")
    });
    assert!(c.join("a/final.safetensors").exists());
    assert!(!c.join("b/final.safetensors").exists(), "killed too late");
    // the same kill-point state twice
    let c2 = d.join("c2");
    copy_dir(&c, &c2);

    let json = d.join("status.json");
    let text = ok(&reproduce(
        &plan,
        &c2,
        &["--status", "--json", json.to_str().unwrap()],
    ));
    assert!(text.contains("partial"), "{text}");
    let s: serde_json::Value = serde_json::from_slice(&read(&json)).unwrap();
    let state = |k: usize| s["jobs"][k]["state"].as_str().unwrap().to_string();
    assert_eq!(
        [state(0), state(1), state(2), state(3)],
        ["done", "partial", "waiting", "waiting"]
    );
    let b = &s["jobs"][1];
    assert_eq!(b["name"], "b");
    assert_eq!(b["kind"], "train");
    assert_eq!(b["progress"]["total_transitions"], 256 * iterations);
    assert!(b["progress"]["transitions"].as_u64().unwrap() >= 256);
    assert!(b["transitions_per_second"].is_number());
    assert!(b["eta_seconds"].is_number());
    // the first unfinished job: its plan ETA is its own; the grid of two policies is not timed
    assert_eq!(b["plan_eta_seconds"], b["eta_seconds"]);
    assert!(s["jobs"][2]["plan_eta_seconds"].is_null(), "{s}");
    assert!(
        s["plan_eta_note"]
            .as_str()
            .unwrap()
            .contains("? from `grid` on"),
        "{s}"
    );
    assert!(!c2.join("grid").exists(), "--status runs nothing");

    let log1 = ok(&reproduce(&plan, &c, &[]));
    let log2 = ok(&reproduce(&plan, &c2, &[]));
    for log in [&log1, &log2] {
        assert!(log.contains("resuming"), "{log}");
        assert!(!log.contains("train job `a` starts"), "{log}");
    }
    // each iteration logged exactly once, in order
    for out in [&c, &c2] {
        let text = String::from_utf8(read(&out.join("b/metrics.jsonl"))).unwrap();
        let its: Vec<u64> = text
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["iteration"]
                    .as_u64()
                    .unwrap()
            })
            .collect();
        assert_eq!(its, (1..=iterations).collect::<Vec<_>>());
    }
    assert_eq!(
        read(&c.join("b/final.safetensors")),
        read(&c2.join("b/final.safetensors")),
        "two resumes of the same state must train the same policy"
    );
    assert_eq!(
        read(&c.join("grid/results.json")),
        read(&c2.join("grid/results.json"))
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_configuration_key_added_after_a_job_started_does_not_block_it() {
    let d = unique_dir("locoref-reproduce-schema");
    let plan = write_plan(&d, "plan.toml", &tiny_plan(1024));
    let a = d.join("a");
    ok(&reproduce(&plan, &a, &[]));
    // job.json as an older build would have written it: without a key this build knows
    let jp = a.join("a").join("job.json");
    let mut rec: serde_json::Value = serde_json::from_slice(&read(&jp)).unwrap();
    rec["config"]["train"]
        .as_object_mut()
        .unwrap()
        .remove("reward_clip")
        .unwrap();
    rec["fingerprint"] = "0000000000000000".into();
    std::fs::write(&jp, serde_json::to_vec_pretty(&rec).unwrap()).unwrap();
    let again = ok(&reproduce(&plan, &a, &[]));
    assert!(again.contains("ran 0 job(s)"), "{again}");
    let fixed: serde_json::Value = serde_json::from_slice(&read(&jp)).unwrap();
    assert!(
        fixed["config"]["train"]["reward_clip"].is_number(),
        "rewritten in this build's form"
    );
    // a recorded value that differs from the plan's is still a change
    let mut rec = fixed.clone();
    rec["config"]["train"]["reward_clip"] = 5.0.into();
    rec["fingerprint"] = "0000000000000000".into();
    std::fs::write(&jp, serde_json::to_vec_pretty(&rec).unwrap()).unwrap();
    let e = err(&reproduce(&plan, &a, &[]));
    assert!(e.contains("config.train.reward_clip"), "{e}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn the_paper_plan_runs_the_seeds_then_the_foothold_ablation_and_the_joint_space_baseline_last() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let plan = root.join("configs/reproduce-paper.toml");
    let out = unique_dir("locoref-reproduce-paper-plan-status");
    // the plan's config paths are relative to the repository root
    let status = Command::new(BIN)
        .current_dir(&root)
        .arg("reproduce")
        .arg("--plan")
        .arg(&plan)
        .arg("--out")
        .arg(&out)
        .arg("--status")
        .output()
        .unwrap();
    let text = ok(&status);
    let order: Vec<&str> = text
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    // a waiting train job's status line: its progress from 0 of `total` transitions
    let starts_at_zero_of = |name: &str, total: u64| {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{name} ")))
            .unwrap();
        assert!(line.contains(&format!("0/{total}")), "{line}");
    };
    let at = |name: &str| {
        order
            .iter()
            .position(|&n| n == name)
            .unwrap_or_else(|| panic!("{name} missing from:\n{text}"))
    };
    // seeds 1-2 and their three-seed grid, then the foothold ablation and the unablated
    // reference with their grids, the other four ablations, the joint-space seeds last
    assert!(at("proposed-s1") < at("proposed-s2"));
    assert!(at("proposed-s2") < at("proposed-grid"));
    assert!(at("proposed-grid") < at("report-proposed"));
    assert!(at("report-proposed") < at("ablate-foothold"));
    assert!(at("ablate-foothold") < at("ablate-reference-grid"));
    assert!(at("ablate-reference-grid") < at("ablate-foothold-grid"));
    assert!(at("ablate-foothold-grid") < at("report-foothold"));
    assert!(at("report-foothold") < at("proposed-s0-estimated-grid"));
    assert!(at("ablate-foothold-grid") < at("ablate-body-velocity"));
    // the estimated-state fine-tuning arm (issue 27) after the milestone's jobs, before the
    // other four ablations
    assert!(at("ablate-foothold-grid") < at("proposed-s0-estimated-grid"));
    assert!(at("proposed-s0-estimated-grid") < at("proposed-s0-estimated-ft"));
    assert!(at("proposed-s0-estimated-ft") < at("proposed-s0-estimated-ft-grid"));
    assert!(at("proposed-s0-estimated-ft-grid") < at("report-estimated"));
    assert!(at("report-estimated") < at("ablate-body-velocity"));
    starts_at_zero_of("proposed-s0-estimated-ft", 10485760);
    // the robot policy's second recipe (issue 40): after seed 0's grid from the robot's
    // estimator, its grids before the robot report, and the suite's robot rows after it
    assert_eq!(at("robot-s0-grid") + 1, at("robot-train-axes"));
    assert!(at("robot-train-axes") < at("robot-axes-grid-truth"));
    assert!(at("robot-axes-grid-truth") < at("report-robot"));
    // seed 0 and the backbone from the same estimator (the airborne rule on) before the report
    assert!(at("robot-train-axes") < at("robot-s0-air-grid"));
    assert!(at("robot-backbone-air-grid") < at("report-robot"));
    assert!(at("robot-s0-air-grid") < at("report-robot"));
    assert!(at("report-robot") < at("robot-headings-robot"));
    starts_at_zero_of("robot-train-axes", 39321600);
    // the third recipe right after the second's grids, its own grids before the comparisons
    // and the report; it continues the 10.5 M arm to the same 39.3 M from seed 0
    assert_eq!(at("robot-axes-grid-truth") + 1, at("robot-train-paper"));
    assert!(at("proposed-s0-estimated-ft") < at("robot-train-paper"));
    assert!(at("robot-train-paper") < at("robot-paper-grid"));
    assert!(at("robot-paper-grid-truth") < at("robot-backbone-air-grid"));
    assert!(at("robot-paper-grid-truth") < at("report-robot"));
    starts_at_zero_of("robot-train-paper", 28835840);
    // the fourth recipe right after robot-headings-robot (running when it was ready), from the
    // same 10.5 M arm for the same 28.8 M; its grids before its report and its headings, and
    // before the suite's robot rows, which measure it
    assert_eq!(at("robot-headings-robot") + 1, at("robot-train-mix"));
    assert!(at("proposed-s0-estimated-ft") < at("robot-train-mix"));
    assert!(at("robot-train-mix") < at("robot-mix-grid"));
    assert!(at("robot-mix-grid-truth") < at("report-robot-mix"));
    assert!(at("report-robot-mix") < at("robot-headings-mix"));
    assert!(at("robot-headings-mix") < at("robot-kicks-robot"));
    starts_at_zero_of("robot-train-mix", 28835840);
    // the fifth recipe after the fourth's suite (which measures the fourth), before the
    // remaining ablations; from the same 10.5 M arm for the same 28.8 M; its grids, report,
    // headings and suite rows after it
    assert_eq!(
        at("report-robot-suite-double-opposite") + 1,
        at("robot-train-down")
    );
    assert!(at("proposed-s0-estimated-ft") < at("robot-train-down"));
    assert!(at("robot-train-down") < at("robot-down-grid"));
    assert!(at("robot-down-grid-truth") < at("report-robot-down"));
    assert!(at("report-robot-down") < at("robot-headings-down"));
    assert!(at("robot-headings-down") < at("robot-suite-payload3-down"));
    assert!(at("robot-suite-double-opposite-down") < at("ablate-force"));
    starts_at_zero_of("robot-train-down", 28835840);
    for arm in ["body-velocity", "force", "height", "cadence"] {
        assert!(
            at(&format!("ablate-{arm}-grid")) < at("joint-rl-s0"),
            "{arm}"
        );
    }
    assert!(at("joint-rl-s2") < at("joint-rl-grid"));
    // the terrain suite and curriculum (issue 44) after the baselines' grids, before the
    // joint-space seeds
    let terrain: Vec<usize> = order
        .iter()
        .enumerate()
        .filter(|(_, n)| n.starts_with("terrain-") || n.starts_with("report-terrain-"))
        .map(|(i, _)| i)
        .collect();
    assert!(terrain.len() > 100, "{text}");
    assert!(terrain
        .iter()
        .all(|&i| i > at("mpc-grid") && i < at("joint-rl-s0")));
    assert!(at("terrain-steps10down-robot-est") < at("terrain-train"));
    assert!(at("terrain-train") < at("terrain-plane-curriculum"));
    assert!(at("terrain-curriculum-grid") < at("report-terrain-curriculum"));
    // the unablated reference is proposed seed 0's policy under its own evaluation seed
    assert!(!order.contains(&"ablate-reference"), "{text}");
    // the walking joint-space checkpoint for the rollout profile (issue 45): after the terrain
    // jobs, right before the seeds; 640 iterations × 1024 × 24
    assert!(at("report-terrain-curriculum") < at("joint-walk"));
    assert_eq!(at("joint-walk") + 1, at("joint-rl-s0"));
    let line = text.lines().find(|l| l.starts_with("joint-walk ")).unwrap();
    assert!(line.contains("0/15728640"), "{line}");
    // the recipe's horizon: 2000 iterations × 4096 × 24
    let line = text.lines().find(|l| l.starts_with("joint-rl-s0")).unwrap();
    assert!(line.contains("0/196608000"), "{line}");
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn the_plans_terrain_block_is_what_its_generator_writes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = Command::new("python3")
        .current_dir(&root)
        .args(["experiments/terrain_plan.py", "--check"])
        .output()
        .expect("python3 runs experiments/terrain_plan.py");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn status_counts_a_duration_sweeps_cells_over_every_duration() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let plan = root.join("configs/reproduce-beyond.toml");
    let out = unique_dir("locoref-reproduce-beyond-status");
    let status = |out: &Path| {
        ok(&Command::new(BIN)
            .current_dir(&root)
            .arg("reproduce")
            .arg("--plan")
            .arg(&plan)
            .arg("--out")
            .arg(out)
            .arg("--status")
            .output()
            .unwrap())
    };
    let line = |text: &str, job: &str| {
        text.lines()
            .find(|l| l.split_whitespace().next() == Some(job))
            .unwrap_or_else(|| panic!("{job} missing from:\n{text}"))
            .to_string()
    };
    // five durations × (60 cells + undisturbed)
    let text = status(&out);
    assert!(
        line(&text, "beyond-durations-backbone").contains("0/305 cells"),
        "{text}"
    );
    assert!(
        line(&text, "beyond-kick-backbone").contains("0/61 cells"),
        "{text}"
    );
    // a cell cached in one duration's folder counts
    let cache = out.join("beyond-durations-backbone/duration-0.200/cache");
    std::fs::create_dir_all(&cache).unwrap();
    std::fs::write(cache.join("backbone__forward_1.000.json"), "{}").unwrap();
    let text = status(&out);
    assert!(
        line(&text, "beyond-durations-backbone").contains("1/305 cells"),
        "{text}"
    );
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn plan_eta_adds_up_the_jobs_ahead_at_the_rates_measured_in_the_folder() {
    let d = unique_dir("locoref-reproduce-plan-eta");
    // two backbone grids (the first finished in 120 s of grid time), a report, an MPC grid
    let grid_job = |name: &str, controller: &str| {
        format!(
            "[[job]]\nname = '{name}'\nkind = 'eval'\ncontrollers = ['{controller}']\n\
             grid = 'quick'\nepisodes = 2\nnominal = 0\n"
        )
    };
    let text = [
        grid_job("first", "backbone"),
        grid_job("second", "backbone"),
        "[[job]]\nname = 'cmp'\nkind = 'report'\nresults = ['first', 'second']\n".into(),
        grid_job("mpc", "mpc"),
    ]
    .join("\n");
    let plan = write_plan(&d, "plan.toml", &text);
    let out = d.join("out");
    let first = out.join("first");
    std::fs::create_dir_all(&first).unwrap();
    for f in ["results.json", "report.md"] {
        std::fs::write(first.join(f), "{}").unwrap();
    }
    std::fs::write(
        first.join("summary.json"),
        r#"{"wall_seconds_grid": 120.0}"#,
    )
    .unwrap();
    let json = d.join("status.json");
    let text = ok(&reproduce(
        &plan,
        &out,
        &["--status", "--json", json.to_str().unwrap()],
    ));
    let s: serde_json::Value = serde_json::from_slice(&read(&json)).unwrap();
    let eta = |k: usize| s["jobs"][k]["plan_eta_seconds"].as_f64();
    assert_eq!(s["jobs"][0]["state"], "done");
    assert_eq!(eta(0), None, "a finished job has no ETA");
    // the same grid at the measured seconds per episode: the first one's grid time
    assert!((eta(1).unwrap() - 120.0).abs() < 1e-9, "{s}");
    assert!(
        (eta(2).unwrap() - 120.0).abs() < 1e-9,
        "a report costs nothing"
    );
    assert_eq!(eta(3), None, "no MPC grid has been timed");
    let note = s["plan_eta_note"].as_str().unwrap();
    assert!(
        note.contains("? from `mpc` on") && note.contains("mpc controller"),
        "{note}"
    );
    let row = text.lines().find(|l| l.starts_with("second")).unwrap();
    assert!(row.contains("0:02:00"), "{text}");
    assert!(
        text.lines()
            .find(|l| l.starts_with("mpc"))
            .unwrap()
            .contains(" ? "),
        "{text}"
    );

    // half of the second grid cached: half of its time left
    let cache = out.join("second/cache");
    std::fs::create_dir_all(&cache).unwrap();
    let grid = locoref_eval::grid::GridSpec::quick();
    let cells: Vec<String> = grid
        .grid_cells()
        .iter()
        .map(|c| c.file_stem())
        .chain(grid.undisturbed_cell().map(|c| c.file_stem()))
        .collect();
    assert_eq!(
        cells.len() % 2,
        1,
        "the quick grid plus undisturbed has an odd count"
    );
    for c in &cells[..cells.len() / 2] {
        std::fs::write(cache.join(format!("backbone__{c}.json")), "{}").unwrap();
    }
    ok(&reproduce(
        &plan,
        &out,
        &["--status", "--json", json.to_str().unwrap()],
    ));
    let s: serde_json::Value = serde_json::from_slice(&read(&json)).unwrap();
    let left = (cells.len() - cells.len() / 2) as f64 / cells.len() as f64;
    let got = s["jobs"][1]["plan_eta_seconds"].as_f64().unwrap();
    assert!(
        (got - 120.0 * left).abs() < 1e-9,
        "{got} vs {}",
        120.0 * left
    );

    // a blocked job (its recorded inputs differ): the runner would refuse the plan, no ETA
    std::fs::write(
        out.join("second/job.json"),
        r#"{"fingerprint": "other", "spec": {"seed": 99}}"#,
    )
    .unwrap();
    ok(&reproduce(
        &plan,
        &out,
        &["--status", "--json", json.to_str().unwrap()],
    ));
    let s: serde_json::Value = serde_json::from_slice(&read(&json)).unwrap();
    assert_eq!(s["jobs"][1]["state"], "blocked");
    assert!(s["jobs"][1]["plan_eta_seconds"].is_null(), "{s}");
    let note = s["plan_eta_note"].as_str().unwrap();
    assert!(
        note.contains("? from `second` on: `second` is blocked"),
        "{note}"
    );
    std::fs::remove_dir_all(&d).ok();
}
