//! The controller-in-the-loop environment and the pool: layout, fall handling, non-finite
//! actions, curriculum, determinism across thread counts, and the backbone through the env.

use locoref_control::Command;
use locoref_env::action::ACTION_DIM;
use locoref_env::config::{ActionGroup, DisturbanceConfig};
use locoref_env::env::{
    LocoEnv, ResetOptions, ScheduledDisturbance, StepOutput, OBS_DIM, OBS_LAYOUT,
};
use locoref_env::pool::{EnvPool, PoolError};
use locoref_env::SimConfig;
use locoref_test_support::model;
use nalgebra::Vector3;

fn quiet_cfg() -> SimConfig {
    let mut cfg = SimConfig::default();
    cfg.env.noise.enabled = false;
    cfg.env.disturbance.enabled = false;
    cfg.env.friction_range = None;
    // first episodes of full length (the staggering has its own test)
    cfg.env.random_initial_time = false;
    cfg
}

#[test]
fn observation_layout_is_table_ii() {
    let mut end = 0;
    for (name, start, len) in OBS_LAYOUT {
        assert_eq!(start, end, "{name}");
        end += len;
    }
    assert_eq!(end, OBS_DIM);
    assert_eq!(OBS_DIM, 54);

    let model = model();
    let cfg = quiet_cfg();
    let mut env = LocoEnv::new(&model, &cfg, 0, 3);
    let mut out = StepOutput::default();
    for _ in 0..7 {
        env.step(&[0.0; ACTION_DIM], 0, &mut out);
    }
    let o = out.obs;
    let s = env.plant().sim.state();
    let g = env.plant().controller.gait();
    assert_eq!(o[0], env.command().vx as f32);
    let v_b = s.quat_wb.inverse() * s.vel_w;
    let rpy = s.rpy();
    for k in 0..3 {
        assert_eq!(o[1 + k], v_b[k] as f32);
        assert_eq!(o[4 + k], s.omega_b[k] as f32);
        assert_eq!(o[7 + k], rpy[k] as f32);
    }
    for j in 0..12 {
        assert_eq!(o[10 + j], s.q[j] as f32);
        assert_eq!(o[22 + j], s.qd[j] as f32);
    }
    for leg in 0..4 {
        assert_eq!(o[34 + leg], if g.contact(leg) { 1.0 } else { 0.0 });
        let p_b = s.quat_wb.inverse() * (env.plant().snapshot.foot_pos_w[leg] - s.pos_w);
        for k in 0..3 {
            assert_eq!(o[38 + 3 * leg + k], p_b[k] as f32);
        }
        // Feet are below the base and on their own side.
        assert!(p_b.z < -0.2);
    }
    let a = 2.0 * std::f64::consts::PI * g.mean_swing_phase();
    assert_eq!((o[50], o[51]), (a.sin() as f32, a.cos() as f32));
    assert_eq!((o[52], o[53]), (s.pos_w.z as f32, 0.32));
}

#[test]
fn noise_perturbs_observation_within_half_widths_but_not_height() {
    let model = model();
    let mut cfg = quiet_cfg();
    cfg.env.noise.enabled = true;
    let mut env = LocoEnv::new(&model, &cfg, 0, 11);
    let mut out = StepOutput::default();
    let mut max_dq: f64 = 0.0;
    let mut max_dqd: f64 = 0.0;
    for _ in 0..50 {
        env.step(&[0.0; ACTION_DIM], 0, &mut out);
        let s = env.plant().sim.state();
        for j in 0..12 {
            max_dq = max_dq.max((out.obs[10 + j] as f64 - s.q[j]).abs());
            max_dqd = max_dqd.max((out.obs[22 + j] as f64 - s.qd[j]).abs());
        }
        assert_eq!(
            out.obs[52], s.pos_w.z as f32,
            "body position is unperturbed"
        );
    }
    assert!(max_dq <= 0.01 + 1e-6 && max_dq > 0.005, "{max_dq}");
    assert!(max_dqd <= 1.5 + 1e-4 && max_dqd > 1.0, "{max_dqd}");
}

#[test]
fn a_fall_terminates_with_the_penalty_and_auto_resets() {
    let model = model();
    let cfg = quiet_cfg();
    let mut env = LocoEnv::new(&model, &cfg, 0, 5);
    // A 6 m/s downward jump at the first tick slams the base into the floor.
    env.reset(&ResetOptions {
        command: Some(Command {
            vx: 0.5,
            vy: 0.0,
            yaw_rate: 0.0,
        }),
        disturbance: Some(ScheduledDisturbance {
            time: 0.0,
            dv_b: Vector3::new(0.0, 0.0, -6.0),
            at_gait_cycles: None,
        }),
        theta0: Some(0.0),
    });
    let mut out = StepOutput::default();
    let mut steps = 0;
    loop {
        env.step(&[0.0; ACTION_DIM], 0, &mut out);
        steps += 1;
        if out.terminated || steps > 300 {
            break;
        }
    }
    assert!(out.terminated, "no fall in {steps} steps");
    assert_eq!(out.reward, -10.0);
    assert!(out.fall_reason.is_some());
    assert_eq!(out.episode_length, steps);
    assert!(!out.truncated);
    // Auto-reset: a fresh episode at t = 0, standing.
    assert_eq!(env.time(), 0.0);
    assert_ne!(out.final_obs, out.obs);
    assert!(out.obs[52] > 0.25);
}

#[test]
fn the_time_limit_truncates() {
    let model = model();
    let mut cfg = quiet_cfg();
    cfg.env.time_limit = 0.5;
    let mut env = LocoEnv::new(&model, &cfg, 0, 5);
    let mut out = StepOutput::default();
    for k in 1..=50 {
        env.step(&[0.0; ACTION_DIM], 0, &mut out);
        assert_eq!(out.truncated, k == 50, "step {k}");
        assert!(!out.terminated);
    }
    assert_eq!(out.episode_length, 50);
}

#[test]
fn curriculum_ceilings_switch_at_the_paper_counts() {
    let d = DisturbanceConfig::default();
    assert_eq!(d.ceiling(0), 1.0);
    assert_eq!(d.ceiling(8_099_999), 1.0);
    assert_eq!(d.ceiling(8_100_000), 2.0);
    assert_eq!(d.ceiling(24_299_999), 2.0);
    assert_eq!(d.ceiling(24_300_000), 3.0);
    assert_eq!(d.ceiling(u64::MAX), 3.0);
}

#[test]
fn training_disturbances_respect_the_ceiling() {
    let model = model();
    let mut cfg = quiet_cfg();
    cfg.env.disturbance = every_50ms();
    // Largest per-step base-velocity change over disturbed steps, at a given global count.
    let max_jump = |count: u64, seed: u64| {
        let mut env = LocoEnv::new(&model, &cfg, 0, seed);
        let mut out = StepOutput::default();
        let mut max_jump: f64 = 0.0;
        for _ in 0..60 {
            let before = env.plant().sim.state().vel_w;
            env.step(&[0.0; ACTION_DIM], count, &mut out);
            if out.terminated || out.truncated {
                break;
            }
            max_jump = max_jump.max((env.plant().sim.state().vel_w - before).norm());
        }
        max_jump
    };
    // Ceiling 1 m/s at count 0: a jump (plus ≤ 0.3 m/s of controlled motion in 10 ms) stays
    // below 1.3 m/s; at 30 M transitions the ceiling is 3 m/s and larger jumps appear.
    let low = (0..3).map(|s| max_jump(0, s)).fold(0.0, f64::max);
    let high = (0..3).map(|s| max_jump(30_000_000, s)).fold(0.0, f64::max);
    assert!(low > 0.4 && low < 1.3, "ceiling 1: max jump {low}");
    assert!(high > 1.5, "ceiling 3: max jump {high}");
}

/// Training disturbances at every 0.05 s opportunity (none skipped).
fn every_50ms() -> DisturbanceConfig {
    DisturbanceConfig {
        interval: 0.05,
        skip_probability: 0.0,
        ..DisturbanceConfig::default()
    }
}

fn pattern_actions(n: usize, step: usize) -> Vec<f32> {
    (0..n * ACTION_DIM)
        .map(|i| (((i * 7 + step * 13) % 17) as f32 / 17.0 - 0.5) * 0.4)
        .collect()
}

fn rollout(threads: usize, seed: u64) -> Vec<f32> {
    let model = model();
    let cfg = SimConfig::default();
    let n = 6;
    let mut pool = EnvPool::new(&model, &cfg, n, threads, n, seed).unwrap();
    let mut trace = Vec::new();
    for step in 0..40 {
        let b = pool.step(&pattern_actions(n, step)).unwrap();
        trace.extend_from_slice(&b.obs);
        trace.extend_from_slice(&b.reward);
        trace.extend(b.terminated.iter().map(|&t| t as u8 as f32));
    }
    trace
}

#[test]
fn fixed_seed_rollouts_are_bit_identical_across_thread_counts() {
    let one = rollout(1, 42);
    let two = rollout(2, 42);
    let three = rollout(3, 42);
    assert_eq!(one.len(), 40 * 6 * (OBS_DIM + 2));
    assert!(one
        .iter()
        .zip(&two)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(one
        .iter()
        .zip(&three)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    let other = rollout(2, 43);
    assert_ne!(one, other);
}

#[test]
fn a_non_finite_action_is_an_error_for_that_env_only() {
    let model = model();
    let cfg = SimConfig::default();
    let n = 4;
    let mut pool = EnvPool::new(&model, &cfg, n, 2, n, 1).unwrap();
    let mut a = vec![0.0f32; n * ACTION_DIM];
    a[2 * ACTION_DIM + 7] = f32::NAN;
    let b = pool.step(&a).unwrap();
    let msg = b.errors[2].as_ref().expect("error for env 2").to_string();
    assert!(
        msg.contains("env 2") && msg.contains("channel 7") && msg.contains("FL force f_y"),
        "{msg}"
    );
    assert!(b.truncated[2]);
    for e in [0, 1, 3] {
        assert!(b.errors[e].is_none());
    }
    assert!(b.obs.iter().all(|v| v.is_finite()));
    // Bad arguments are named.
    match pool.step(&a[..10]) {
        Err(PoolError::Argument(m)) => assert!(m.contains("actions must have"), "{m}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn async_send_recv_returns_batches_of_finished_envs() {
    let model = model();
    let cfg = SimConfig::default();
    let n = 6;
    let mut pool = EnvPool::new(&model, &cfg, n, 2, 3, 7).unwrap();
    let ids: Vec<usize> = (0..n).collect();
    pool.send(&vec![0.0; n * ACTION_DIM], &ids).unwrap();
    let first = pool.recv().unwrap().env_ids.clone();
    let mut sorted = first.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), 3);
    // An env still in flight cannot be sent again.
    let flying = (0..n).find(|e| !first.contains(e)).unwrap();
    assert_eq!(
        pool.send(&[0.0; ACTION_DIM], &[flying]),
        Err(PoolError::InFlight(flying))
    );
    // Re-send the finished ones; two more batches drain the remaining 3 + 3.
    pool.send(&vec![0.0; 3 * ACTION_DIM], &first).unwrap();
    let mut rest = pool.recv().unwrap().env_ids.clone();
    rest.extend_from_slice(&pool.recv().unwrap().env_ids);
    rest.sort();
    // The three still running from the first send and the three re-sent: all six, once.
    assert_eq!(rest, (0..n).collect::<Vec<_>>());
    // The synchronous step works again once nothing is in flight.
    assert!(pool.step(&vec![0.0; n * ACTION_DIM]).is_ok());
}

#[test]
fn ablated_groups_are_held_neutral_in_the_env() {
    let model = model();
    let mut cfg = quiet_cfg();
    cfg.env.ablations = vec![ActionGroup::Cadence, ActionGroup::Height];
    let mut env = LocoEnv::new(&model, &cfg, 0, 2);
    let mut out = StepOutput::default();
    let theta0 = env.plant().controller.gait().phase();
    let mut a = [0.0f32; ACTION_DIM];
    a[24] = 1.0; // would double the phase rate
    a[23] = 1.0;
    env.step(&a, 0, &mut out);
    let dtheta = env.plant().controller.gait().phase() - theta0;
    assert!((dtheta - 5.0 * 0.005).abs() < 1e-12, "{dtheta}");
}

#[test]
fn the_zero_action_survives_20_undisturbed_10s_episodes_through_the_pool() {
    let model = model();
    let mut cfg = SimConfig::default();
    cfg.env = cfg.env.for_evaluation();
    cfg.env.time_limit = 10.0;
    let n = 20;
    let mut pool = EnvPool::new(&model, &cfg, n, 2, n, 2024).unwrap();
    let zeros = vec![0.0f32; n * ACTION_DIM];
    for step in 1..=1000 {
        let b = pool.step(&zeros).unwrap();
        for e in 0..n {
            assert!(!b.terminated[e], "env {e} fell at step {step}");
            assert_eq!(b.truncated[e], step == 1000, "env {e} step {step}");
        }
    }
}

#[test]
fn survival_criteria_on_scripted_states() {
    use locoref_env::episode::{FallReason, Plant};
    use nalgebra::UnitQuaternion;
    let model = model();
    let cfg = quiet_cfg();
    let (hip, knee) = locoref_model::constants::nominal_leg_angles(0.32);
    let q = [
        0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee,
    ];
    let mut plant = Plant::new(&model, &cfg);
    // Standing upright: healthy.
    plant.sim.reset(
        &Vector3::new(0.0, 0.0, 0.33),
        &UnitQuaternion::identity(),
        &q,
    );
    assert_eq!(plant.fall_reason(&cfg), None);
    // A roll of 0.81 rad (just over the 0.8 limit); 0.79 passes.
    plant.sim.reset(
        &Vector3::new(0.0, 0.0, 0.6),
        &UnitQuaternion::from_euler_angles(0.79, 0.0, 0.0),
        &q,
    );
    assert_eq!(plant.fall_reason(&cfg), None);
    plant.sim.reset(
        &Vector3::new(0.0, 0.0, 0.6),
        &UnitQuaternion::from_euler_angles(0.81, 0.0, 0.0),
        &q,
    );
    assert_eq!(plant.fall_reason(&cfg), Some(FallReason::Roll));
    // A pitch of 1.01 rad.
    plant.sim.reset(
        &Vector3::new(0.0, 0.0, 0.6),
        &UnitQuaternion::from_euler_angles(0.0, -1.01, 0.0),
        &q,
    );
    assert_eq!(plant.fall_reason(&cfg), Some(FallReason::Pitch));
    // A NaN velocity.
    plant.sim.reset(
        &Vector3::new(0.0, 0.0, 0.33),
        &UnitQuaternion::identity(),
        &q,
    );
    unsafe {
        let d = plant.sim.mj_data_mut();
        *d.qvel.add(1) = f64::NAN;
    }
    assert_eq!(plant.fall_reason(&cfg), Some(FallReason::NonFinite));
    // A base touch: belly on the floor, level.
    plant.sim.reset(
        &Vector3::new(0.0, 0.0, 0.07),
        &UnitQuaternion::identity(),
        &[
            0.0, 2.5, -2.7, 0.0, 2.5, -2.7, 0.0, 2.5, -2.7, 0.0, 2.5, -2.7,
        ],
    );
    let mut reason = None;
    for _ in 0..50 {
        plant.sim.step();
        reason = plant.fall_reason(&cfg);
        if reason.is_some() {
            break;
        }
    }
    assert_eq!(reason, Some(FallReason::BaseContact));
}

#[test]
fn a_cloned_env_continues_bit_identically() {
    // Default config: noise, training disturbances and friction randomization all on, so the
    // clone must carry the RNG, the schedule and the model copy as well as the MuJoCo state.
    let model = model();
    let cfg = SimConfig::default();
    let mut a = LocoEnv::new(&model, &cfg, 0, 9);
    let mut out = StepOutput::default();
    for step in 0..60 {
        a.step(&pattern_actions(1, step), 20_000_000, &mut out);
    }
    let mut b = a.clone();
    let (mut oa, mut ob) = (StepOutput::default(), StepOutput::default());
    for step in 60..300 {
        let act = pattern_actions(1, step);
        a.step(&act, 20_000_000, &mut oa);
        b.step(&act, 20_000_000, &mut ob);
        assert_eq!(oa.obs, ob.obs, "step {step}");
        assert_eq!(oa.reward.to_bits(), ob.reward.to_bits(), "step {step}");
        assert_eq!(oa.terminated, ob.terminated);
    }
    assert_eq!(a.plant().sim.state(), b.plant().sim.state());
}

#[test]
fn a_disturbance_set_after_reset_acts_like_one_given_at_reset() {
    let model = model();
    let cfg = SimConfig::default()
        .with_overrides(&["env.disturbance.enabled=false".into()])
        .unwrap();
    let d = ScheduledDisturbance {
        time: 0.5,
        dv_b: Vector3::new(0.0, 1.5, 0.0),
        at_gait_cycles: None,
    };
    let mut at_reset = LocoEnv::new(&model, &cfg, 0, 4);
    at_reset.reset(&ResetOptions {
        disturbance: Some(d),
        ..ResetOptions::default()
    });
    let mut later = LocoEnv::new(&model, &cfg, 0, 4);
    later.reset(&ResetOptions::default());
    let (mut o1, mut o2) = (StepOutput::default(), StepOutput::default());
    let mut never = LocoEnv::new(&model, &cfg, 0, 4);
    never.reset(&ResetOptions::default());
    let mut o3 = StepOutput::default();
    let zero = [0.0f32; ACTION_DIM];
    for step in 0..100 {
        if step == 20 {
            later.set_disturbance(Some(d));
        }
        at_reset.step(&zero, 0, &mut o1);
        later.step(&zero, 0, &mut o2);
        never.step(&zero, 0, &mut o3);
        assert_eq!(o1.obs, o2.obs, "step {step}");
        // Identical until the push at 0.5 s (the first tick of step 50), different after it.
        assert_eq!(o1.obs == o3.obs, step < 50, "step {step}");
    }
}

#[test]
fn training_episodes_start_at_a_uniform_gait_phase_and_evaluation_at_zero() {
    let model = model();
    let cfg = quiet_cfg();
    assert!(cfg.env.random_initial_phase);
    let mut env = LocoEnv::new(&model, &cfg, 0, 11);
    let mut phases = Vec::new();
    for _ in 0..400 {
        env.reset(&ResetOptions::default());
        phases.push(env.plant().controller.gait().phase());
    }
    // uniform on [0, 1): each decile holds 40 ± a few σ (σ = √(400·0.1·0.9) = 6)
    let mut bins = [0usize; 10];
    for &p in &phases {
        assert!((0.0..1.0).contains(&p));
        bins[(p * 10.0) as usize] += 1;
    }
    for (k, &b) in bins.iter().enumerate() {
        assert!((16..=64).contains(&b), "decile {k}: {b} of 400 ({bins:?})");
    }
    // Kolmogorov–Smirnov distance against U(0, 1) below the 1 % critical value 1.63/√n
    phases.sort_by(f64::total_cmp);
    let n = phases.len() as f64;
    let ks = phases
        .iter()
        .enumerate()
        .map(|(i, &p)| (p - i as f64 / n).abs().max(((i + 1) as f64 / n - p).abs()))
        .fold(0.0, f64::max);
    assert!(ks < 1.63 / n.sqrt(), "KS {ks}");
    // an explicit θ₀ wins; the evaluation variant starts at 0
    env.reset(&ResetOptions {
        theta0: Some(0.25),
        ..ResetOptions::default()
    });
    assert_eq!(env.plant().controller.gait().phase(), 0.25);
    let mut eval_cfg = cfg.clone();
    eval_cfg.env = eval_cfg.env.for_evaluation();
    assert!(!eval_cfg.env.random_initial_phase && !eval_cfg.env.random_initial_time);
    let mut e = LocoEnv::new(&model, &eval_cfg, 0, 11);
    for _ in 0..5 {
        assert_eq!(e.plant().controller.gait().phase(), 0.0);
        assert_eq!(e.time(), 0.0);
        e.reset(&ResetOptions::default());
    }
}

#[test]
fn a_pool_staggers_its_first_episodes_over_the_time_limit() {
    let model = model();
    let mut cfg = quiet_cfg();
    cfg.env.random_initial_time = true;
    cfg.env.time_limit = 2.0;
    let times: Vec<f64> = (0..64)
        .map(|i| LocoEnv::new(&model, &cfg, i, 100 + i as u64).time())
        .collect();
    assert!(times.iter().all(|&t| (0.0..2.0).contains(&t)));
    let mean = times.iter().sum::<f64>() / 64.0;
    assert!((mean - 1.0).abs() < 0.25, "mean start {mean}");
    // the first episode then ends at the limit: fewer steps than a full episode
    let mut env = LocoEnv::new(&model, &cfg, 0, 7);
    let t0 = env.time();
    let mut out = StepOutput::default();
    let mut steps = 0;
    loop {
        env.step(&[0.0; ACTION_DIM], 0, &mut out);
        steps += 1;
        if out.truncated || out.terminated {
            break;
        }
    }
    assert!(out.truncated, "{out:?}");
    assert_eq!(steps, ((2.0 - t0) / 0.01).ceil() as usize);
    // its next episode is a full one
    assert_eq!(env.time(), 0.0);
    cfg.env.random_initial_time = false;
    assert_eq!(LocoEnv::new(&model, &cfg, 0, 7).time(), 0.0);
}

#[test]
fn a_supervised_episode_measures_the_zero_action_and_fails_a_nan_one() {
    use locoref_env::env::run_supervised_episode;
    use locoref_env::episode::{EpisodeSpec, FallReason};
    let model = model();
    let mut cfg = SimConfig::default();
    cfg.env = cfg.env.for_evaluation();
    let spec = EpisodeSpec {
        duration: 4.0,
        seed: 3,
        ..EpisodeSpec::default()
    };
    let mut times = Vec::new();
    let r = run_supervised_episode(
        &model,
        &cfg,
        &spec,
        &mut |obs, a| {
            assert!(obs.iter().all(|x| x.is_finite()));
            a.fill(0.0);
        },
        |_, t| times.push(t),
    );
    assert!(r.survived, "{r:?}");
    assert_eq!(
        times.len(),
        2001,
        "observed at the start and after every 2 ms tick"
    );
    assert_eq!(times[0], 0.0);
    assert!(times.windows(2).all(|w| (w[1] - w[0] - 0.002).abs() < 1e-9));
    assert!((times[2000] - 4.0).abs() < 1e-9);
    assert!((r.time - 4.0).abs() < 1e-9);
    assert!((r.mean_forward_speed - 0.8).abs() < 0.1, "{r:?}");
    assert!(r.torque_rms > 1.0 && r.cost_of_transport.is_finite());
    let r = run_supervised_episode(&model, &cfg, &spec, &mut |_, a| a.fill(f32::NAN), |_, _| {});
    assert!(!r.survived);
    assert_eq!(r.fall_reason, Some(FallReason::NonFinite));
}

#[test]
fn a_seeded_pool_reset_equals_a_new_pool_and_an_unseeded_one_continues() {
    let model = model();
    let cfg = SimConfig::default();
    let n = 4;
    let trace = |pool: &mut EnvPool| {
        let mut t = Vec::new();
        let mut obs = vec![0.0; n * OBS_DIM];
        pool.observations(&mut obs).unwrap();
        t.extend_from_slice(&obs);
        for step in 0..15 {
            let b = pool.step(&pattern_actions(n, step)).unwrap();
            t.extend_from_slice(&b.obs);
            t.extend_from_slice(&b.reward);
        }
        t
    };
    let fresh = trace(&mut EnvPool::new(&model, &cfg, n, 2, n, 9).unwrap());
    let mut pool = EnvPool::new(&model, &cfg, n, 2, n, 3).unwrap();
    trace(&mut pool);
    pool.reset(Some(9)).unwrap();
    assert_eq!(pool.global_transitions(), 0);
    let again = trace(&mut pool);
    assert!(fresh
        .iter()
        .zip(&again)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    // without a seed: new episodes from the continuing streams (different initial states)
    pool.reset(None).unwrap();
    let cont = trace(&mut pool);
    assert_ne!(cont[..n * OBS_DIM], fresh[..n * OBS_DIM]);
    // not while a step is in flight
    pool.send(&[0.0; ACTION_DIM], &[1]).unwrap();
    assert_eq!(pool.reset(Some(1)), Err(PoolError::InFlight(1)));
}

#[test]
fn the_batch_reports_the_disturbance_of_the_step_and_the_fall_criterion() {
    let model = model();
    let mut cfg = quiet_cfg();
    cfg.env.disturbance = every_50ms();
    let n = 2;
    let mut pool = EnvPool::new(&model, &cfg, n, 1, n, 5).unwrap();
    let (mut disturbed, mut quiet) = (0, 0);
    for _ in 0..30 {
        let b = pool.step(&vec![0.0; n * ACTION_DIM]).unwrap();
        for k in 0..n {
            let dv = &b.disturbance_dv_b[3 * k..3 * k + 3];
            let norm = dv.iter().map(|v| v * v).sum::<f32>().sqrt();
            if b.disturbed[k] {
                disturbed += 1;
                // one axis-aligned Δv_b below the initial 1 m/s ceiling
                assert!(norm > 0.0 && norm <= 1.0 + 1e-6, "{dv:?}");
                assert_eq!(dv.iter().filter(|v| **v != 0.0).count(), 1, "{dv:?}");
            } else {
                quiet += 1;
                assert_eq!(norm, 0.0);
            }
            assert_eq!(b.fall_reason[k].is_some(), b.terminated[k]);
        }
    }
    // every 0.05 s = every 5th policy step
    assert!(
        disturbed >= 10 && quiet >= 40,
        "{disturbed} disturbed, {quiet} quiet"
    );
}

#[test]
fn stepping_a_subset_advances_only_those_envs_and_matches_a_full_step() {
    let model = model();
    let cfg = SimConfig::default();
    let n = 4;
    let mut full = EnvPool::new(&model, &cfg, n, 2, n, 11).unwrap();
    let mut part = EnvPool::new(&model, &cfg, n, 2, n, 11).unwrap();
    let a = pattern_actions(n, 0);
    let b_full = full.step(&a).unwrap().clone();
    // envs 3 and 1 only, in that order
    let mut sub = a[3 * ACTION_DIM..4 * ACTION_DIM].to_vec();
    sub.extend_from_slice(&a[ACTION_DIM..2 * ACTION_DIM]);
    let b = part.step_envs(&sub, &[3, 1]).unwrap();
    for e in [1, 3] {
        let r = e * OBS_DIM..(e + 1) * OBS_DIM;
        assert_eq!(b.obs[r.clone()], b_full.obs[r]);
        assert_eq!(b.reward[e].to_bits(), b_full.reward[e].to_bits());
    }
    // env 0 has not moved: its observation is still the initial one
    let mut obs = vec![0.0; n * OBS_DIM];
    part.observations(&mut obs).unwrap();
    let mut fresh = vec![0.0; n * OBS_DIM];
    EnvPool::new(&model, &cfg, n, 1, n, 11)
        .unwrap()
        .observations(&mut fresh)
        .unwrap();
    assert_eq!(obs[..OBS_DIM], fresh[..OBS_DIM]);
    assert!(matches!(
        part.step_envs(&[a.clone(), a].concat()[..2 * ACTION_DIM], &[2, 2]),
        Err(PoolError::Argument(_))
    ));
}
