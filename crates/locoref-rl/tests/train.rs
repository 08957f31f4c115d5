//! The PPO trainer on the real controller-in-the-loop pool: determinism, the threaded update
//! against the single-threaded one, checkpoint/resume and the deployed policy.

use locoref_env::env::OBS_DIM;
use locoref_model::Go2Model;
use locoref_rl::LocorefConfig;
use locoref_rl::{Checkpoint, Network, Policy, Trainer};

fn tiny(threads: usize) -> LocorefConfig {
    LocorefConfig::default()
        .with_overrides(&[
            "train.envs=6".into(),
            "train.rollout_steps=24".into(),
            "train.minibatch=48".into(),
            "train.epochs=2".into(),
            "train.total_transitions=288".into(),
            "train.actor_hidden=[32, 16]".into(),
            "train.critic_hidden=[32, 16]".into(),
            format!("train.threads={threads}"),
        ])
        .unwrap()
}

fn max_rel_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / (1e-3 + x.abs().max(y.abs())))
        .fold(0.0, f32::max)
}

#[test]
fn same_seed_same_run_and_threaded_update_matches_serial() {
    let model = Go2Model::load_default().unwrap();
    let run = |threads: usize, seed: u64| {
        let mut t = Trainer::new(&model, &tiny(threads), seed).unwrap();
        let s1 = t.iterate().unwrap();
        let s2 = t.iterate().unwrap();
        assert_eq!(s2.iteration, 2);
        assert_eq!(s2.transitions, 2 * 6 * 24);
        (t.checkpoint(serde_json::Value::Null), s1, s2)
    };
    let (a, a1, a2) = run(2, 7);
    let (b, b1, b2) = run(2, 7);
    assert_eq!(
        a.actor_params, b.actor_params,
        "same seed must reproduce bit for bit"
    );
    assert_eq!(a.critic_params, b.critic_params);
    assert_eq!(a.log_std, b.log_std);
    assert_eq!(a.normalizer, b.normalizer);
    assert_eq!((a1.mean_reward, a2.kl), (b1.mean_reward, b2.kl));
    // one thread: the pool rollout is bit-identical, the update sums the same gradients in
    // another order, so the parameters agree to rounding
    let (c, c1, _) = run(1, 7);
    assert_eq!(
        a1.mean_reward, c1.mean_reward,
        "rollout independent of threads"
    );
    assert!(max_rel_diff(&a.actor_params, &c.actor_params) < 1e-3);
    assert!(max_rel_diff(&a.critic_params, &c.critic_params) < 1e-3);
    // another seed: another run
    let (d, _, _) = run(2, 8);
    assert_ne!(a.actor_params, d.actor_params);
    // training moved the networks and kept the std inside the paper's band
    let fresh = Trainer::new(&model, &tiny(2), 7)
        .unwrap()
        .checkpoint(serde_json::Value::Null);
    assert_ne!(fresh.actor_params, a.actor_params);
    for &ls in &a.log_std {
        assert!(
            (0.05f32.ln() - 1e-6..=0.30f32.ln() + 1e-6).contains(&ls),
            "{ls}"
        );
    }
}

#[test]
fn checkpoint_resume_is_deterministic_and_policy_reproduces_actions() {
    let model = Go2Model::load_default().unwrap();
    let cfg = tiny(2);
    let mut t = Trainer::new(&model, &cfg, 3).unwrap();
    t.iterate().unwrap();
    let dir = std::env::temp_dir().join(format!("locoref-train-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("iter_000001.safetensors");
    let ck = t.checkpoint(serde_json::json!({"note": "test"}));
    ck.save(&path).unwrap();
    let loaded = Checkpoint::load(&path).unwrap();
    assert_eq!(loaded, ck, "save → load round trip");
    assert_eq!(loaded.metadata["note"], "test");
    assert_eq!(loaded.metadata["iteration"], 1);

    // resuming twice from the same checkpoint gives the same continuation
    let cont = || {
        let mut r = Trainer::resume(&model, &cfg, &loaded).unwrap();
        assert_eq!((r.iteration(), r.transitions()), (1, 144));
        assert_eq!(r.learning_rate(), t.learning_rate());
        let s = r.iterate().unwrap();
        assert_eq!(s.iteration, 2);
        r.checkpoint(serde_json::Value::Null)
    };
    let (r1, r2) = (cont(), cont());
    assert_eq!(r1.actor_params, r2.actor_params);
    assert_eq!(r1.extra, r2.extra, "optimizer moments continue identically");

    // the deployed policy reproduces the trainer's (clipped) mean actions
    let mut policy = Policy::load(&path, OBS_DIM, 25, 4).unwrap();
    let obs: Vec<f32> = (0..2 * OBS_DIM)
        .map(|k| ((k * 13 % 17) as f32 - 8.0) * 0.1)
        .collect();
    let mut act = vec![0.0; 2 * 25];
    policy.act(&obs, &mut act);
    let mut x = obs.clone();
    ck.normalizer.normalize(&mut x);
    let mut actor = locoref_rl::Mlp::new(&ck.actor_sizes, 2, 0);
    actor.params_mut().copy_from_slice(&ck.actor_params);
    let want: Vec<f32> = actor
        .forward(&x, 2)
        .iter()
        .map(|m| m.clamp(-1.0, 1.0))
        .collect();
    assert!(max_rel_diff(&act, &want) < 1e-5, "{act:?} vs {want:?}");

    // mismatched networks and non-training checkpoints are refused with a reason
    let other = cfg
        .with_overrides(&["train.actor_hidden=[64, 16]".into()])
        .unwrap();
    let e = Trainer::resume(&model, &other, &loaded).err().unwrap();
    assert!(e.contains("do not match"), "{e}");
    let mut bare = loaded.clone();
    bare.metadata = serde_json::json!({});
    let e = Trainer::resume(&model, &cfg, &bare).err().unwrap();
    assert!(e.contains("seed"), "{e}");
    let e = Policy::load(&path, OBS_DIM, 12, 1).unwrap_err();
    assert!(e.to_string().contains("expected 54 → 12"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn approx_kl_early_stop_ends_a_large_update_and_spares_a_tiny_one() {
    let model = Go2Model::load_default().unwrap();
    let with = |lr: &str| {
        tiny(1)
            .with_overrides(&[
                "train.recipe=sb3".into(),
                "train.epochs=8".into(),
                format!("train.learning_rate={lr}"),
            ])
            .unwrap()
    };
    // 6 × 24 = 144 samples, 48-sample minibatches: 3 steps per epoch, 24 in all
    let mut t = Trainer::new(&model, &with("0.05"), 3).unwrap();
    let big = t.iterate().unwrap();
    assert!(
        big.minibatch_steps < 24 && big.early_stop_epoch.is_some(),
        "a 5e-2 rate must trip the 1.5 × 0.01 approx-KL stop: {} steps, {:?}",
        big.minibatch_steps,
        big.early_stop_epoch
    );
    assert!(
        big.minibatch_steps >= 1,
        "the first minibatch has KL 0 and always steps"
    );
    let mut t = Trainer::new(&model, &with("0.0000001"), 3).unwrap();
    let small = t.iterate().unwrap();
    assert_eq!(small.minibatch_steps, 24, "a tiny step runs every epoch");
    assert_eq!(small.early_stop_epoch, None);
    assert!(small.approx_kl < 0.015);
    // the diagnostics are filled in
    assert_eq!(small.action_mean.len(), 25);
    assert_eq!(small.action_std.len(), 25);
    assert!(small.explained_variance.is_some());
    assert!(small.reward_scale.unwrap() > 0.0);
}

#[test]
fn reward_normalization_statistics_survive_a_checkpoint() {
    let model = Go2Model::load_default().unwrap();
    let cfg = tiny(1)
        .with_overrides(&["train.recipe=sb3".into()])
        .unwrap();
    assert!(cfg.train.reward_normalization);
    let mut t = Trainer::new(&model, &cfg, 5).unwrap();
    let s = t.iterate().unwrap();
    let scale = s.reward_scale.unwrap();
    // ~0.75 reward per step accumulates a discounted return, whose std sets the scale
    assert!(scale.is_finite() && scale > 0.0 && scale != 1.0, "{scale}");
    let ck = t.checkpoint(serde_json::Value::Null);
    let rn = &ck.metadata["reward_normalizer"];
    assert!(rn["stats"]["count"].as_f64().unwrap() >= 144.0, "{rn}");
    let dir = std::env::temp_dir().join(format!("locoref-rn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ck.safetensors");
    ck.save(&path).unwrap();
    let back = Checkpoint::load(&path).unwrap();
    assert_eq!(back.metadata["reward_normalizer"], *rn);
    let mut a = Trainer::resume(&model, &cfg, &back).unwrap();
    let mut b = Trainer::resume(&model, &cfg, &back).unwrap();
    let (sa, sb) = (a.iterate().unwrap(), b.iterate().unwrap());
    assert_eq!(sa.reward_scale, sb.reward_scale);
    // the restored statistics continue (not restart): the count keeps growing from the saved one
    let ca = a.checkpoint(serde_json::Value::Null);
    assert!(
        ca.metadata["reward_normalizer"]["stats"]["count"]
            .as_f64()
            .unwrap()
            > rn["stats"]["count"].as_f64().unwrap()
    );
    // a checkpoint without the statistics is refused when the config normalizes rewards
    let mut stripped = back.clone();
    stripped
        .metadata
        .as_object_mut()
        .unwrap()
        .remove("reward_normalizer");
    let e = Trainer::resume(&model, &cfg, &stripped).err().unwrap();
    assert!(e.contains("reward_normalizer"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The joint-space recipe (configs/jointspace.toml) at test size.
fn tiny_joint(stage_from: u64) -> LocorefConfig {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/jointspace.toml");
    let base = LocorefConfig::load(&path).unwrap();
    let mut cfg = base
        .with_overrides(&[
            "train.envs=4".into(),
            "train.rollout_steps=30".into(),
            "train.epochs=2".into(),
            "train.total_transitions=360".into(),
            "train.actor_hidden=[16, 8]".into(),
            "train.critic_hidden=[16, 8]".into(),
            "train.threads=2".into(),
            "env.random_initial_time=false".into(),
        ])
        .unwrap();
    cfg.train.stages[0].from_iteration = stage_from;
    cfg
}

#[test]
fn the_height_stage_switches_on_at_its_iteration() {
    let model = Go2Model::load_default().unwrap();
    let cfg = tiny_joint(1);
    let mut t = Trainer::new(&model, &cfg, 3).unwrap();
    let h = locoref_env::joint::JOINT_TERM_NAMES
        .iter()
        .position(|&n| n == "base_height")
        .unwrap();
    assert_eq!(
        t.current_env_config().unwrap().joint.reward.base_height,
        0.0
    );
    // iteration 0 has run nothing yet: the stage starts with the second update
    let s1 = t.iterate().unwrap();
    assert_eq!(s1.reward_terms.len(), locoref_env::joint::JOINT_N_TERMS);
    assert_eq!(s1.reward_terms[h], 0.0, "stage one has no height objective");
    let env = t.current_env_config().unwrap();
    assert_eq!(env.joint.reward.base_height, -30.0);
    assert_eq!(env.joint.base_height_target, 0.30);
    let s2 = t.iterate().unwrap();
    // −30 (z − 0.30)² · 0.02 per step: negative, and bounded by the standing height error
    assert!(s2.reward_terms[h] < 0.0, "{}", s2.reward_terms[h]);
    assert!(s2.reward_terms[h] > -30.0 * 0.2f64.powi(2) * 0.02);
    // a resumed run applies the stage from its first iteration
    let ck = t.checkpoint(serde_json::Value::Null);
    let mut r = Trainer::resume(&model, &cfg, &ck).unwrap();
    let s3 = r.iterate().unwrap();
    assert!(s3.reward_terms[h] < 0.0);
}

#[test]
fn a_joint_space_checkpoint_round_trips_into_an_unbounded_elu_policy() {
    let model = Go2Model::load_default().unwrap();
    let cfg = tiny_joint(1500);
    let mut t = Trainer::new(&model, &cfg, 4).unwrap();
    let st = t.iterate().unwrap();
    // init std 1.0, unbounded (the paper's band would clamp it to 0.30)
    assert!((st.policy_std - 1.0).abs() < 0.05, "{}", st.policy_std);
    let ck = t.checkpoint(serde_json::Value::Null);
    assert_eq!(ck.activation, locoref_rl::Activation::Elu);
    assert_eq!(ck.action_bound, 100.0);
    assert_eq!(ck.actor_sizes, vec![48, 16, 8, 12]);
    let back = Checkpoint::from_bytes(&ck.to_bytes().unwrap()).unwrap();
    assert_eq!(back, ck);
    // the deployed policy: the actor's mean through the (identity) normalizer, ELU hidden
    // layers, clipped to ±100 instead of ±1
    let mut policy = Policy::from_checkpoint(&back, 2).unwrap();
    assert_eq!((policy.obs_dim(), policy.act_dim()), (48, 12));
    assert_eq!(policy.action_bound(), 100.0);
    let obs: Vec<f32> = (0..2 * 48).map(|k| ((k % 9) as f32 - 4.0) * 0.7).collect();
    let mut a = vec![0.0f32; 24];
    policy.act(&obs, &mut a);
    let mut actor =
        locoref_rl::Mlp::new(&ck.actor_sizes, 2, 0).with_activation(locoref_rl::Activation::Elu);
    actor.params_mut().copy_from_slice(&ck.actor_params);
    let want = actor.forward(&obs, 2).to_vec();
    assert_eq!(a, want);
    // a tanh config refuses to resume ELU networks, naming the mismatch
    let mut tanh = cfg.clone();
    tanh.train.activation = locoref_rl::config::HiddenActivation::Tanh;
    let e = Trainer::resume(&model, &tanh, &ck).err().unwrap();
    assert!(e.contains("activation"), "{e}");
}

#[test]
fn a_run_initialized_from_a_checkpoint_starts_from_its_networks_and_normalizers() {
    let model = Go2Model::load_default().unwrap();
    // a short run's checkpoint is the starting point of another, with a new config key
    let dir = std::env::temp_dir().join(format!("locoref-init-from-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut src = Trainer::new(&model, &tiny(1), 11).unwrap();
    src.iterate().unwrap();
    let ck = src.checkpoint(serde_json::Value::Null);
    let path = dir.join("src.safetensors");
    ck.save(&path).unwrap();
    let cfg = tiny(1)
        .with_overrides(&[
            format!("train.init_from={}", path.display()),
            "env.state=estimated".into(),
        ])
        .unwrap();
    assert!(toml::to_string(&cfg).unwrap().contains("init_from"));
    let mut t = Trainer::new(&model, &cfg, 12).unwrap();
    let start = t.checkpoint(serde_json::Value::Null);
    assert_eq!(start.actor_params, ck.actor_params);
    assert_eq!(start.critic_params, ck.critic_params);
    assert_eq!(start.log_std, ck.log_std);
    assert_eq!(start.normalizer, ck.normalizer);
    // the reward scale the critic was trained under goes with it
    let stats = |c: &locoref_rl::Checkpoint| c.metadata["reward_normalizer"]["stats"].clone();
    assert!(stats(&ck)["count"].as_f64().unwrap() > 0.0);
    assert_eq!(stats(&start), stats(&ck));
    // ... unless the run discounts another return: then its statistics start afresh
    let other_gamma = cfg.with_overrides(&["train.gamma=0.9".into()]).unwrap();
    let fresh = Trainer::new(&model, &other_gamma, 12).unwrap();
    let fresh = fresh.checkpoint(serde_json::Value::Null);
    assert_eq!(stats(&fresh)["count"].as_f64(), Some(0.0));
    let s = t.iterate().unwrap();
    assert_eq!(
        (s.iteration, s.transitions),
        (1, 6 * 24),
        "a new run's count"
    );
    // networks of another shape are refused naming the file
    let other = LocorefConfig::default()
        .with_overrides(&[format!("train.init_from={}", path.display())])
        .unwrap();
    let e = Trainer::new(&model, &other, 1).err().unwrap();
    assert!(
        e.contains("train.init_from") && e.contains("src.safetensors"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
