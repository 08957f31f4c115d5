//! `locoref run --controller policy:PATH | proposed`: a trained checkpoint supervising the
//! backbone from the command line.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_locoref");

mod common;

/// Runs `cmd`, asserts it succeeded (printing both streams otherwise) and returns its stdout.
fn stdout_of_success(cmd: &mut Command) -> String {
    common::ok(&cmd.output().unwrap())
}

#[test]
fn run_drives_a_checkpoint_and_proposed_runs_the_shipped_policy_anywhere() {
    use locoref_env::action::ACTION_DIM;
    use locoref_env::env::OBS_DIM;
    let dir = std::env::temp_dir().join(format!("locoref-run-policy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // a linear policy whose mean action is zero: the backbone, driven through the environment
    let mut actor_params = vec![0.0f32; OBS_DIM * ACTION_DIM];
    actor_params.extend_from_slice(&[0.0; ACTION_DIM]);
    let ck = locoref_rl::Checkpoint {
        actor_sizes: vec![OBS_DIM, ACTION_DIM],
        critic_sizes: vec![OBS_DIM, 1],
        actor_params,
        critic_params: vec![0.0; OBS_DIM + 1],
        log_std: vec![0.3f32.ln(); ACTION_DIM],
        normalizer: locoref_rl::RunningMeanStd::new(OBS_DIM, 10.0),
        metadata: serde_json::json!({"transitions": 1234567}),
        extra: Default::default(),
        activation: Default::default(),
        action_bound: 1.0,
    };
    let path = dir.join("zero.safetensors");
    ck.save(&path).unwrap();
    let json = dir.join("run.json");
    let text = stdout_of_success(
        Command::new(BIN)
            .args([
                "run",
                "--duration",
                "3",
                "--push",
                "0,0.5,0",
                "--push-time",
                "1.2",
            ])
            .arg("--controller")
            .arg(format!("policy:{}", path.display()))
            .arg("--json")
            .arg(&json),
    );
    assert!(text.contains("(1.2 M transitions)"), "{text}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["survived"], true, "{v}");
    assert!(
        (v["mean_forward_speed"].as_f64().unwrap() - 0.8).abs() < 0.15,
        "{v}"
    );
    // from a folder outside the repository, `proposed` runs the policy the binary carries ...
    let cache = dir.join("cache");
    let json = dir.join("proposed.json");
    let out = Command::new(BIN)
        .current_dir(&dir)
        .env("LOCOREF_CACHE_DIR", &cache)
        .args([
            "run",
            "--controller",
            "proposed",
            "--duration",
            "2",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["survived"], true, "{v}");
    let unpacked: Vec<_> = std::fs::read_dir(cache.join("policies")).unwrap().collect();
    assert_eq!(
        unpacked.len(),
        1,
        "one unpacked policy, no temporary left: {unpacked:?}"
    );
    // ... and `proposed:local`, with no ./reproduction there, names the folder it looked in
    let out = Command::new(BIN)
        .current_dir(&dir)
        .args(["run", "--controller", "proposed:local"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    let looked = dir.canonicalize().unwrap().join("reproduction");
    assert!(
        e.contains("no finished proposed run") && e.contains(&looked.display().to_string()),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn run_drives_a_joint_space_checkpoint_through_its_own_interface() {
    let dir = std::env::temp_dir().join(format!("locoref-run-joint-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // zero offsets: joint PD holding the recipe's default stance
    let cfg = locoref_rl::LocorefConfig::jointspace_recipe();
    let ck = locoref_rl::Checkpoint {
        actor_sizes: vec![48, 12],
        critic_sizes: vec![48, 1],
        actor_params: vec![0.0; 48 * 12 + 12],
        critic_params: vec![0.0; 48 + 1],
        log_std: vec![0.0; 12],
        normalizer: locoref_rl::RunningMeanStd::new(48, 100.0),
        metadata: serde_json::json!({"transitions": 98304, "config": cfg}),
        extra: Default::default(),
        activation: locoref_rl::Activation::Elu,
        action_bound: 100.0,
    };
    let path = dir.join("joint.safetensors");
    ck.save(&path).unwrap();
    let json = dir.join("run.json");
    stdout_of_success(
        Command::new(BIN)
            .args(["run", "--duration", "2", "--vx", "0"])
            .arg("--controller")
            .arg(format!("policy:{}", path.display()))
            .arg("--json")
            .arg(&json),
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["survived"], true, "{v}");
    // standing: no QP in the loop, PD torques measured
    assert_eq!(v["qp_failure_fraction"], 0.0, "{v}");
    assert!(v["torque_rms"].as_f64().unwrap() > 0.5, "{v}");
    assert!(v["mean_forward_speed"].as_f64().unwrap().abs() < 0.1, "{v}");
    // a structured checkpoint whose stored config says joint is refused with the dimensions
    let mut wrong = ck.clone();
    wrong.actor_sizes = vec![54, 25];
    wrong.critic_sizes = vec![54, 1];
    wrong.actor_params = vec![0.0; 54 * 25 + 25];
    wrong.critic_params = vec![0.0; 55];
    wrong.log_std = vec![0.0; 25];
    wrong.normalizer = locoref_rl::RunningMeanStd::new(54, 10.0);
    let wpath = dir.join("wrong.safetensors");
    wrong.save(&wpath).unwrap();
    let out = Command::new(BIN)
        .args(["run", "--duration", "1"])
        .arg("--controller")
        .arg(format!("policy:{}", wpath.display()))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("Joint") && e.contains("48 → 12"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn demo_applies_the_push_it_is_given_and_refuses_a_bad_one() {
    let dir = std::env::temp_dir().join(format!("locoref-demo-push-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut peak_roll_left = Vec::new();
    for push in ["0.5", "2.5"] {
        let json = dir.join(format!("demo-{push}.json"));
        let text = stdout_of_success(
            Command::new(BIN)
                .args(["demo", "--push", push, "--json"])
                .arg(&json),
        );
        assert!(text.contains(&format!("push {push} m/s left")), "{text}");
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        assert_eq!(
            v["push_dv_m_s"].as_f64(),
            Some(push.parse().unwrap()),
            "{v}"
        );
        peak_roll_left.push(v["push_left"]["max_abs_roll"].as_f64().unwrap());
    }
    // a five times larger lateral push tilts the trunk further
    assert!(
        peak_roll_left[1] > peak_roll_left[0] + 0.05,
        "{peak_roll_left:?}"
    );
    for bad in ["0", "nan"] {
        let out = Command::new(BIN)
            .args(["demo", &format!("--push={bad}")])
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--push"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn act_and_export_take_the_shipped_policy_by_name_from_anywhere() {
    let dir = std::env::temp_dir().join(format!("locoref-act-named-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cache = dir.join("cache");
    let obs: Vec<Vec<f64>> = (0..3)
        .map(|k| {
            (0..54)
                .map(|i| 0.01 * (i as f64) - 0.1 * k as f64)
                .collect()
        })
        .collect();
    std::fs::write(dir.join("obs.json"), serde_json::to_string(&obs).unwrap()).unwrap();
    let asset = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/policies/proposed-s0.safetensors");
    let act = |policy: &str| {
        let text = stdout_of_success(
            Command::new(BIN)
                .current_dir(&dir)
                .env("LOCOREF_CACHE_DIR", &cache)
                .args(["act", "--obs", "obs.json", "--policy", policy]),
        );
        serde_json::from_str::<serde_json::Value>(&text).unwrap()
    };
    // by name, from a folder outside the repository: the same actions as the file itself
    let named = act("proposed");
    assert_eq!(named, act(asset.to_str().unwrap()));
    assert_eq!(named, act(&format!("policy:{}", asset.display())));
    assert_eq!(named.as_array().unwrap().len(), 3);
    // the other two seeds the software carries, by name: each its own reproduction's policy
    assert_eq!(named, act("proposed:s0"));
    let repro = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../reproduction");
    for seed in [1, 2] {
        let by_name = act(&format!("proposed:s{seed}"));
        let file = repro.join(format!("proposed-s{seed}/final.safetensors"));
        assert_eq!(by_name, act(file.to_str().unwrap()), "seed {seed}");
        assert_ne!(by_name, named, "seed {seed} is not seed 0");
    }
    // the robot policy, by name: the plan's robot-train-mix
    let robot = act("proposed:robot");
    let file = repro.join("robot-train-mix/final.safetensors");
    assert_eq!(robot, act(file.to_str().unwrap()));
    assert_ne!(robot, named, "the robot policy is not seed 0");
    stdout_of_success(
        Command::new(BIN)
            .current_dir(&dir)
            .env("LOCOREF_CACHE_DIR", &cache)
            .args(["export", "--onnx", "p.onnx", "--policy", "proposed"]),
    );
    assert!(std::fs::metadata(dir.join("p.onnx")).unwrap().len() > 1000);
    // a misspelt name is refused naming the accepted ones; proposed:local names where it looked
    for (policy, needle) in [
        (
            "proposed:nope",
            "proposed, proposed:s<seed>, proposed:robot, proposed:local or policy:PATH",
        ),
        ("proposed:s3", "seeds 0 to 2 (proposed:s0 ... proposed:s2)"),
        ("policy:", "got 'policy:'"),
        ("proposed:local", "reproduction"),
    ] {
        let out = Command::new(BIN)
            .current_dir(&dir)
            .env("LOCOREF_CACHE_DIR", &cache)
            .args(["act", "--obs", "obs.json", "--policy", policy])
            .output()
            .unwrap();
        assert!(!out.status.success(), "{policy}");
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(e.contains(needle), "{policy}: {e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn eval_takes_the_shipped_seeds_by_name_as_one_set() {
    let dir = std::env::temp_dir().join(format!("locoref-eval-named-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = stdout_of_success(
        Command::new(BIN)
            .current_dir(&dir)
            .env("LOCOREF_CACHE_DIR", dir.join("cache"))
            .args(
                "eval --controller proposed:s1 --controller proposed:s2 --grid quick --episodes 1 \
                 --no-extension --nominal 0 --threads 2 --out e --json summary.json"
                    .split_whitespace(),
            ),
    );
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["controller"], "proposed", "{text}");
    assert_eq!(s["instances"], serde_json::json!(["seed1", "seed2"]), "{s}");
    assert!(s["grid_survival_sd_percent"].is_number(), "{s}");
    std::fs::remove_dir_all(&dir).ok();
}
