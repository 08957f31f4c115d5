//! The ablation study end to end on two small backbone grids: a reference, a measured arm
//! (its eval-setup.json holds foothold neutral), pending arms, the nominal episodes rerun from
//! the folders' controllers and checked against their nominal.json, and the figures.

use locoref_env::config::ActionGroup;
use locoref_eval::ablation::{ablation_study, PaperAblations};
use locoref_eval::job::{run_eval, EvalJob};
use locoref_eval::{ControllerRef, GridSpec};
use locoref_test_support::scratch;
use std::path::{Path, PathBuf};

fn small_eval(out: &Path, name: &str, seed: u64, sets: &[&str]) {
    let mut grid = GridSpec::quick();
    grid.episodes_per_cell = 1;
    grid.magnitudes = vec![1.0, 4.0];
    grid.extension = None;
    let mut job = EvalJob::new(
        vec!["backbone".parse::<ControllerRef>().unwrap()],
        grid,
        out.to_path_buf(),
    );
    job.name = Some(name.into());
    job.seed = seed;
    job.nominal = 2;
    job.threads = Some(2);
    job.sets = sets.iter().map(|s| s.to_string()).collect();
    run_eval(&job, &|_| {}).unwrap();
}

#[test]
fn an_arm_and_pending_arms_against_the_reference_beside_the_paper() {
    let dir = scratch!("ablation-study");
    let reference = dir.join("ablate-reference-grid");
    let foothold = dir.join("arm-a");
    small_eval(&reference, "unablated", 15, &[]);
    small_eval(&foothold, "arm-a", 10, &["env.ablations=[\"foothold\"]"]);
    let pending: Vec<PathBuf> = ["ablate-force-grid", "ablate-cadence-grid"]
        .iter()
        .map(|n| dir.join(n))
        .collect();
    let paper = PaperAblations::builtin().unwrap();
    let out = dir.join("study");
    let mut arms = vec![foothold.clone()];
    arms.extend(pending.iter().cloned());
    let (md, study) = ablation_study(&reference, &arms, &paper, Some(&out)).unwrap();
    // every paper arm has its row, in the paper's order; the named ones measured or pending
    let groups: Vec<ActionGroup> = study.arms.iter().map(|a| a.group).collect();
    assert_eq!(
        groups,
        paper.arm.iter().map(|a| a.group).collect::<Vec<_>>()
    );
    let foot = &study.arms[0];
    assert_eq!(
        foot.group,
        ActionGroup::Foothold,
        "found by its eval-setup.json"
    );
    assert_eq!(foot.status, "measured");
    let d = foot.grid_survival_delta.unwrap();
    assert!((d - (foot.grid_survival.unwrap() - study.reference_grid_survival)).abs() < 1e-12);
    assert_eq!(foot.paper_grid_survival_delta, -10.83);
    assert_eq!(foot.c50_delta.len(), 6);
    assert!(study.arms[1..].iter().all(|a| a.status == "pending"));
    assert_eq!(study.arms[2].folder.as_deref(), Some(pending[0].as_path()));
    // nominal: the recorded episodes reproduced, each with its command from the protocol's range
    assert_eq!(study.nominal.len(), 2);
    for n in &study.nominal {
        assert_eq!(n.source, "reproduced", "{}", n.set);
        assert_eq!(n.episodes.len(), 2);
        assert!(n.commanded_speed.iter().all(|v| (0.75..=0.85).contains(v)));
    }
    assert!(md.contains("| no foothold | measured |") && md.contains("| fixed GRF | pending |"));
    for f in [
        "ablation.md",
        "ablation.json",
        "fig5_ablation.png",
        "fig5_ablation.svg",
        "fig6_nominal.png",
        "fig6_nominal.svg",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let svg = std::fs::read_to_string(out.join("fig5_ablation.svg")).unwrap();
    assert!(svg.contains("pending") && svg.contains("paper −10.83"));
    let svg = std::fs::read_to_string(out.join("fig6_nominal.svg")).unwrap();
    assert!(svg.contains("commanded speed"));

    // a folder whose policy file is not on this machine: its recorded episodes, with the
    // commands their seeds draw
    let moved = dir.join("moved-reference");
    std::fs::create_dir_all(&moved).unwrap();
    for f in ["results.json", "nominal.json", "eval-setup.json"] {
        std::fs::copy(reference.join(f), moved.join(f)).unwrap();
    }
    let setup = std::fs::read_to_string(moved.join("eval-setup.json")).unwrap();
    let setup = setup.replace(
        "\"controller\": \"backbone\"",
        "\"controller\": \"policy:/nonexistent/final.safetensors\"",
    );
    assert!(setup.contains("/nonexistent/"));
    std::fs::write(moved.join("eval-setup.json"), setup).unwrap();
    let (_, again) = ablation_study(&moved, std::slice::from_ref(&foothold), &paper, None).unwrap();
    assert_eq!(again.nominal[0].source, "recorded");
    assert_eq!(again.nominal[0].episodes, study.nominal[0].episodes);
    assert_eq!(
        again.nominal[0].commanded_speed,
        study.nominal[0].commanded_speed
    );

    // an arm that names no action group, and a second folder of one arm, are refused
    let e = ablation_study(&reference, &[dir.join("whatever")], &paper, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("whatever") && e.contains("cannot tell"), "{e}");
    let e = ablation_study(
        &reference,
        &[foothold.clone(), dir.join("no-foothold")],
        &paper,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("second folder"), "{e}");
    // a nominal.json that the rerun does not reproduce is an error, not a silent replacement
    let nominal = foothold.join("nominal.json");
    let text = std::fs::read_to_string(&nominal).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut v = v;
    v[0]["torque_rms"] = serde_json::json!(1.0);
    std::fs::write(&nominal, serde_json::to_string(&v).unwrap()).unwrap();
    let e = ablation_study(&reference, &[foothold], &paper, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not reproduce"), "{e}");
}
