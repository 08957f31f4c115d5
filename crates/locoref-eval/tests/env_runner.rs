//! The protocol's simulation side on the real environment: a tiny grid is deterministic and
//! the backbone survives a small push.

use locoref_eval::env_runner::{ControllerKind, EnvRunner};
use locoref_eval::grid::{Direction, GridSpec};
use locoref_eval::runner::run_grid;
use locoref_model::Go2Model;
use locoref_rl::LocorefConfig;

#[test]
fn a_tiny_grid_on_the_backbone_is_deterministic_and_survives_small_pushes() {
    let model = Go2Model::load_default().unwrap();
    let runner = EnvRunner::new(&model, &LocorefConfig::default(), ControllerKind::Backbone);
    let grid = GridSpec {
        directions: vec![Direction::Forward, Direction::Left],
        magnitudes: vec![0.5],
        episodes_per_cell: 2,
        include_undisturbed: false,
        extension: None,
    };
    let dir = std::env::temp_dir().join(format!("locoref-envrunner-{}", std::process::id()));
    let a = run_grid(&runner, &grid, "backbone", 3, &dir.join("a"), 2, |_, _| {}).unwrap();
    let b = run_grid(&runner, &grid, "backbone", 3, &dir.join("b"), 1, |_, _| {}).unwrap();
    assert_eq!(a, b);
    for c in &a.cells {
        assert_eq!(c.survived, 2, "{c:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sharing_the_pre_disturbance_prefix_gives_the_same_episodes() {
    use locoref_eval::grid::{episode_seed, CellSpec};
    use locoref_eval::runner::EpisodeRunner;
    let model = Go2Model::load_default().unwrap();
    let cfg = LocorefConfig::default();
    let shared = EnvRunner::new(&model, &cfg, ControllerKind::Backbone);
    let whole = EnvRunner::new(&model, &cfg, ControllerKind::Backbone).with_prefix_sharing(false);
    let cells = [
        CellSpec::new(Direction::Forward, 1.0),
        CellSpec::new(Direction::Up, 5.0),
        CellSpec::new(Direction::Left, 4.5),
        CellSpec::undisturbed(),
    ];
    let mut falls = 0;
    for episode in 0..2 {
        let seed = episode_seed(5, "backbone", episode);
        for cell in &cells {
            let a = shared.run(cell, seed);
            let b = whole.run(cell, seed);
            assert_eq!(a, b, "{cell:?} episode {episode}");
            falls += usize::from(!a.survived);
        }
    }
    // One snapshot per seed, reused by every cell; the large pushes exercise the fall path.
    assert_eq!(shared.cached_prefixes(), 2);
    assert_eq!(whole.cached_prefixes(), 0);
    assert!(falls >= 2, "{falls} falls");
}

/// A linear "policy" whose mean action is the constant `bias` (zero weights).
fn constant_policy(bias: [f32; 25]) -> locoref_rl::Policy {
    use locoref_env::env::OBS_DIM;
    let mut actor_params = vec![0.0f32; OBS_DIM * 25];
    actor_params.extend_from_slice(&bias);
    let ck = locoref_rl::Checkpoint {
        actor_sizes: vec![OBS_DIM, 25],
        critic_sizes: vec![OBS_DIM, 1],
        actor_params,
        critic_params: vec![0.0; OBS_DIM + 1],
        log_std: vec![0.3f32.ln(); 25],
        normalizer: locoref_rl::RunningMeanStd::new(OBS_DIM, 10.0),
        metadata: serde_json::json!({}),
        extra: Default::default(),
        activation: Default::default(),
        action_bound: 1.0,
    };
    locoref_rl::Policy::from_checkpoint(&ck, 1).unwrap()
}

#[test]
fn a_non_finite_policy_action_fails_the_episode() {
    use locoref_eval::grid::{episode_seed, CellSpec};
    use locoref_eval::runner::EpisodeRunner;
    let model = Go2Model::load_default().unwrap();
    let mut bias = [0.0f32; 25];
    bias[7] = f32::NAN;
    let runner = EnvRunner::with_policy(&model, &LocorefConfig::default(), constant_policy(bias));
    for cell in [CellSpec::undisturbed(), CellSpec::new(Direction::Left, 0.5)] {
        let out = runner.run(&cell, episode_seed(1, "policy", 0));
        assert!(
            !out.survived,
            "{cell:?}: a NaN action must not count as survival"
        );
        assert_eq!(out.fall_reason.as_deref(), Some("non_finite_action"));
        assert_eq!(out.fall_time, Some(0.0), "refused at the first step");
    }
}

#[test]
fn onset_comes_after_three_cycles_of_the_controllers_own_scheduler() {
    use locoref_eval::env_runner::OnsetRule;
    use locoref_eval::grid::{episode_seed, CellSpec};
    let model = Go2Model::load_default().unwrap();
    let cfg = LocorefConfig::default();
    let cell = CellSpec::new(Direction::Forward, 0.5);
    // a_θ = +1: δθ = 0.01 per tick, a 0.2 s cycle → onset in [0.6, 0.8) s instead of [1.2, 1.6)
    let mut bias = [0.0f32; 25];
    bias[24] = 1.0;
    let fast = EnvRunner::with_policy(&model, &cfg, constant_policy(bias));
    assert_eq!(fast.onset_rule(), OnsetRule::GaitCycles);
    let clock = EnvRunner::with_policy(&model, &cfg, constant_policy(bias))
        .with_onset_rule(OnsetRule::Clock);
    let (mut fast_onsets, mut clock_onsets) = (Vec::new(), Vec::new());
    for e in 0..8 {
        let seed = episode_seed(2, "policy", e);
        let (out, t) = fast.run_with_onset(&cell, seed);
        assert!(out.survived, "{out:?}");
        let t = t.expect("disturbed");
        assert!((0.6 - 1e-9..0.8 + 0.002 + 1e-9).contains(&t), "onset {t}");
        fast_onsets.push(t);
        // the shared-prefix path and the whole episode agree
        let whole =
            EnvRunner::with_policy(&model, &cfg, constant_policy(bias)).with_prefix_sharing(false);
        assert_eq!(whole.run_with_onset(&cell, seed), (out, Some(t)));
        let (co, tc) = clock.run_with_onset(&cell, seed);
        assert!(tc.is_some(), "clock rule: {co:?}");
        clock_onsets.push(tc.unwrap());
    }
    for (f, c) in fast_onsets.iter().zip(&clock_onsets) {
        // the same uniform draw u: 0.6 + 0.2u vs 1.2 + 0.4u
        assert!((c - 1.2 - 2.0 * (f - 0.6)).abs() < 0.006, "{f} vs {c}");
    }
    // spread over the cycle, not one phase
    let spread = fast_onsets
        .iter()
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max)
        - fast_onsets.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(spread > 0.08, "{fast_onsets:?}");
    // at neutral cadence both rules give the backbone the same episodes
    let bb_clock = EnvRunner::new(&model, &cfg, ControllerKind::Backbone);
    let bb_phase = EnvRunner::new(&model, &cfg, ControllerKind::Backbone)
        .with_onset_rule(OnsetRule::GaitCycles);
    for e in 0..3 {
        let seed = episode_seed(2, "backbone", e);
        let (a, ta) = bb_clock.run_with_onset(&CellSpec::new(Direction::Left, 3.5), seed);
        let (b, tb) = bb_phase.run_with_onset(&CellSpec::new(Direction::Left, 3.5), seed);
        assert!((ta.unwrap() - tb.unwrap()).abs() < 0.0021, "{ta:?} {tb:?}");
        assert_eq!(a.survived, b.survived);
    }
}

/// A joint-space "policy" whose offsets are the constant `bias` (zero weights), with the
/// recipe's ELU networks and ±100 action box.
fn constant_joint_policy(bias: [f32; 12]) -> locoref_rl::Policy {
    let mut actor_params = vec![0.0f32; 48 * 12];
    actor_params.extend_from_slice(&bias);
    let ck = locoref_rl::Checkpoint {
        actor_sizes: vec![48, 12],
        critic_sizes: vec![48, 1],
        actor_params,
        critic_params: vec![0.0; 48 + 1],
        log_std: vec![0.0; 12],
        normalizer: locoref_rl::RunningMeanStd::new(48, 100.0),
        metadata: serde_json::json!({}),
        extra: Default::default(),
        activation: locoref_rl::Activation::Elu,
        action_bound: 100.0,
    };
    locoref_rl::Policy::from_checkpoint(&ck, 1).unwrap()
}

fn joint_cfg() -> LocorefConfig {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/jointspace.toml");
    LocorefConfig::load(&path).unwrap()
}

#[test]
fn a_joint_space_policy_runs_the_grid_with_an_external_phase_clock() {
    use locoref_eval::env_runner::OnsetRule;
    use locoref_eval::grid::{episode_seed, CellSpec};
    use locoref_eval::runner::EpisodeRunner;
    let model = Go2Model::load_default().unwrap();
    let runner = EnvRunner::with_policy(&model, &joint_cfg(), constant_joint_policy([0.0; 12]));
    assert_eq!(runner.onset_rule(), OnsetRule::Clock);
    let c = runner.config();
    assert_eq!(c.env.driver, locoref_env::config::Driver::Joint);
    assert_eq!(
        c.env.joint.push_interval, 0.0,
        "no training pushes in evaluation"
    );
    assert!(c.env.friction_range.is_none());
    // onset by the 0.4 s clock after three cycles: t0 ∈ [1.2, 1.6)
    let cell = CellSpec::new(Direction::Up, 0.5);
    for e in 0..4 {
        let seed = episode_seed(3, "policy", e);
        let (out, t) = runner.run_with_onset(&cell, seed);
        let t = t.expect("disturbed");
        assert!((1.2 - 1e-9..1.6 + 0.02).contains(&t), "onset {t}");
        // standing on PD at the default stance survives a small upward push
        assert!(out.survived, "{out:?}");
        let whole = EnvRunner::with_policy(&model, &joint_cfg(), constant_joint_policy([0.0; 12]))
            .with_prefix_sharing(false);
        assert_eq!(whole.run_with_onset(&cell, seed), (out, Some(t)));
    }
    // a non-finite offset fails the episode, as for the structured policy
    let mut bias = [0.0f32; 12];
    bias[4] = f32::INFINITY;
    let bad = EnvRunner::with_policy(&model, &joint_cfg(), constant_joint_policy(bias));
    // +inf is clipped by the ±100 box (finite); NaN is refused
    assert!(
        bad.run(&CellSpec::undisturbed(), episode_seed(3, "policy", 0))
            .fall_reason
            != Some("non_finite_action".into())
    );
    bias[4] = f32::NAN;
    let nan = EnvRunner::with_policy(&model, &joint_cfg(), constant_joint_policy(bias));
    let out = nan.run(&CellSpec::undisturbed(), episode_seed(3, "policy", 0));
    assert_eq!(out.fall_reason.as_deref(), Some("non_finite_action"));
    // nominal figures use the PD's applied torques
    let nominal = runner.nominal(1, 2.0, 5);
    assert!(nominal[0].torque_rms > 0.5, "{:?}", nominal[0]);
    // standing through the trial is no fall; a non-finite action ends it as one
    assert!(!nominal[0].fell, "{:?}", nominal[0]);
    assert!(nan.nominal(1, 2.0, 5)[0].fell);
}
