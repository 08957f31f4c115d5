//! `env.state = "estimated"`: the backbone trots on the estimator's state from noisy,
//! biased IMU and encoder readings; the paper's configuration is unchanged by the option.

use locoref_control::Command;
use locoref_env::config::StateSource;
use locoref_env::env::{LocoEnv, ResetOptions, ScheduledDisturbance, StepOutput};
use locoref_env::SimConfig;
use locoref_test_support::model;
use nalgebra::Vector3;

fn estimated_cfg() -> SimConfig {
    let mut cfg = SimConfig::default();
    cfg.env.state = StateSource::Estimated;
    cfg.env.disturbance.enabled = false;
    cfg.env.friction_range = None;
    cfg.env.random_initial_time = false;
    cfg.env.random_initial_phase = false;
    cfg
}

/// Trots `seconds` at `vx` with neutral references; returns (survived, mean true forward
/// speed after 2 s, RMS body-velocity error of the estimate, max |height error|).
fn trot(
    cfg: &SimConfig,
    seed: u64,
    vx: f64,
    seconds: f64,
    push: Option<(f64, Vector3<f64>)>,
) -> (bool, f64, f64, f64) {
    let model = model();
    let mut env = LocoEnv::new(&model, cfg, 0, seed);
    env.reset(&ResetOptions {
        command: Some(Command {
            vx,
            vy: 0.0,
            yaw_rate: 0.0,
        }),
        disturbance: push.map(|(t, dv)| ScheduledDisturbance {
            time: t,
            dv_b: dv,
            at_gait_cycles: None,
        }),
        theta0: Some(0.0),
    });
    let mut out = StepOutput::default();
    let (mut speed, mut n_speed, mut err2, mut n, mut dz) = (0.0, 0, 0.0, 0, 0.0f64);
    let steps = (seconds / 0.01).round() as usize;
    for k in 0..steps {
        env.step(&[0.0; 25], 0, &mut out);
        if out.terminated {
            return (false, 0.0, f64::NAN, f64::NAN);
        }
        let truth = &env.plant().state;
        let est = env.measured_state();
        let q_bw = truth.quat_wb.inverse();
        let e = q_bw * est.vel_w - q_bw * truth.vel_w;
        err2 += e.norm_squared();
        n += 1;
        dz = dz.max((est.pos_w.z - truth.pos_w.z).abs());
        if k as f64 * 0.01 >= 2.0 {
            speed += (q_bw * truth.vel_w).x;
            n_speed += 1;
        }
    }
    (true, speed / n_speed as f64, (err2 / n as f64).sqrt(), dz)
}

#[test]
fn the_backbone_trots_on_the_estimated_state_with_a_bounded_velocity_error() {
    let cfg = estimated_cfg();
    let (ok, speed, rms, dz) = trot(&cfg, 1, 0.8, 10.0, None);
    assert!(ok, "fell");
    assert!((speed - 0.8).abs() < 0.1, "mean forward speed {speed}");
    assert!(rms < 0.08, "RMS body-velocity error {rms} m/s");
    assert!(dz < 0.015, "height error up to {dz} m");
}

#[test]
fn the_estimate_recovers_after_a_push_it_never_felt() {
    // A velocity jump is instantaneous: the accelerometer never sees it; the legs' kinematics
    // must bring the estimate back.
    let cfg = estimated_cfg();
    let (ok, _, rms, _) = trot(&cfg, 2, 0.8, 6.0, Some((2.0, Vector3::new(0.0, 0.5, 0.0))));
    assert!(ok, "fell after a 0.5 m/s lateral push");
    assert!(rms < 0.15, "RMS body-velocity error {rms} m/s");
}

#[test]
fn the_option_leaves_the_paper_configuration_and_its_episodes_alone() {
    // serialization: the paper's configuration writes none of the new keys
    let text = toml::to_string(&SimConfig::default()).unwrap();
    for key in ["state", "sensors", "estimator"] {
        assert!(
            !text
                .lines()
                .any(|l| l.starts_with(&format!("{key} ="))
                    || l.starts_with(&format!("[env.{key}]"))),
            "{key} in {text}"
        );
    }
    let cfg = estimated_cfg();
    let text = toml::to_string(&cfg).unwrap();
    assert!(text.contains("state = \"estimated\""), "{text}");
    let back: SimConfig = toml::from_str(&text).unwrap();
    assert_eq!(back.env.state, cfg.env.state);
    assert_eq!(back.env.sensors, cfg.env.sensors);
    assert_eq!(back.env.estimator, cfg.env.estimator);
    // the same seed gives the same initial state under both sources (own noise stream)
    let model = model();
    let mut truth_cfg = cfg.clone();
    truth_cfg.env.state = StateSource::NoisyTruth;
    let a = LocoEnv::new(&model, &truth_cfg, 0, 7);
    let b = LocoEnv::new(&model, &cfg, 0, 7);
    assert_eq!(a.plant().sim.state(), b.plant().sim.state());
    assert_eq!(a.command(), b.command());
}

#[test]
fn bad_sensor_settings_are_refused_naming_the_field() {
    let mut cfg = estimated_cfg();
    cfg.env.sensors.gyro_noise = -1.0;
    assert!(cfg
        .env
        .validate()
        .unwrap_err()
        .contains("env.sensors.gyro_noise"));
    let mut cfg = estimated_cfg();
    cfg.env.sensors.latency_ticks = 17;
    assert!(cfg.env.validate().unwrap_err().contains("latency_ticks"));
    let mut cfg = SimConfig::jointspace_recipe();
    cfg.env.state = StateSource::Estimated;
    assert!(cfg
        .env
        .validate()
        .unwrap_err()
        .contains("model-based driver"));
}

#[test]
fn a_truth_share_mixes_the_papers_noisy_truth_episodes_into_estimated_training() {
    let model = model();
    let mut cfg = estimated_cfg();
    // share 1: every episode is the noisy-truth episode of the same seed, tick for tick (the
    // draw takes the domain's stream, so the initial states, commands and noise are the same)
    cfg.env.truth_share = 1.0;
    let mut truth_cfg = estimated_cfg();
    truth_cfg.env.state = StateSource::NoisyTruth;
    let mut mixed = LocoEnv::new(&model, &cfg, 0, 11);
    let mut truth = LocoEnv::new(&model, &truth_cfg, 0, 11);
    let mut out = StepOutput::default();
    for episode in 0..2 {
        mixed.reset(&ResetOptions::default());
        truth.reset(&ResetOptions::default());
        assert!(mixed.estimation().is_none(), "episode {episode}");
        for _ in 0..30 {
            mixed.step(&[0.0; 25], 0, &mut out);
            truth.step(&[0.0; 25], 0, &mut out);
            assert_eq!(mixed.measured_state(), truth.measured_state());
            assert_eq!(mixed.observation(), truth.observation());
        }
    }
    // share 0.5: both kinds of episode, told apart by the height the state reports (the noisy
    // truth's is exact, the estimate's is not)
    cfg.env.truth_share = 0.5;
    let mut env = LocoEnv::new(&model, &cfg, 0, 3);
    let (mut from_truth, mut from_estimate) = (0, 0);
    for _ in 0..24 {
        env.reset(&ResetOptions::default());
        for _ in 0..10 {
            env.step(&[0.0; 25], 0, &mut out);
        }
        let exact = env.measured_state().pos_w.z == env.plant().state.pos_w.z;
        assert_eq!(exact, env.estimation().is_none());
        if exact {
            from_truth += 1;
        } else {
            from_estimate += 1;
        }
    }
    assert!(
        (6..=18).contains(&from_truth),
        "{from_truth} noisy-truth and {from_estimate} estimated episodes of 24 at a share of 0.5"
    );
    // evaluation reads the source `state` names; the default writes nothing
    assert_eq!(cfg.env.for_evaluation().truth_share, 0.0);
    let text = toml::to_string(&estimated_cfg()).unwrap();
    assert!(!text.contains("truth_share"), "{text}");
    let text = toml::to_string(&cfg).unwrap();
    let back: SimConfig = toml::from_str(&text).unwrap();
    assert_eq!(back.env.truth_share, 0.5);
    // `--set` reaches the key the configuration omits at its default, and evaluation's
    // `env.state=noisy_truth` over a policy trained with a share is a valid configuration
    let set = estimated_cfg()
        .with_overrides(&["env.truth_share=0.25".into()])
        .unwrap();
    assert_eq!(set.env.truth_share, 0.25);
    let truth = set
        .with_overrides(&["env.state=noisy_truth".into()])
        .unwrap();
    assert_eq!(truth.env.state, StateSource::NoisyTruth);
    assert!(estimated_cfg()
        .with_overrides(&["env.truth_share=2".into()])
        .unwrap_err()
        .contains("env.truth_share"));
}

#[test]
fn a_bad_truth_share_is_refused_naming_the_key() {
    let mut cfg = estimated_cfg();
    cfg.env.truth_share = 1.5;
    assert!(cfg.env.validate().unwrap_err().contains("env.truth_share"));
    cfg.env.truth_share = -0.1;
    assert!(cfg.env.validate().unwrap_err().contains("env.truth_share"));
    // a policy trained with a share evaluates on noisy truth (every episode reads it)
    let mut cfg = SimConfig::default();
    cfg.env.truth_share = 0.3;
    assert_eq!(cfg.env.validate(), Ok(()));
    let model = model();
    let mut env = LocoEnv::new(&model, &cfg, 0, 5);
    env.reset(&ResetOptions::default());
    assert!(env.estimation().is_none());
}
