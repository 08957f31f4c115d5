//! The joint-space RL baseline's driver (`env.driver = "joint"`): action decode and PD torques,
//! the recipe's observation layout and scales, each reward term on scripted states, contacts,
//! pushes, command sampling, the pool's dimensions and determinism.

use locoref_control::types::{RobotState, NJ};
use locoref_control::Command;
use locoref_env::config::{Driver, JointConfig, JointRewardScales};
use locoref_env::env::{LocoEnv, ResetOptions, StepOutput};
use locoref_env::joint::{
    self, AirTime, JointRewardInputs, JOINT_ACTION_DIM, JOINT_N_TERMS, JOINT_OBS_DIM,
    JOINT_OBS_LAYOUT, JOINT_TERM_NAMES,
};
use locoref_env::pool::{EnvPool, PoolError};
use locoref_env::SimConfig;
use locoref_model::constants::TORQUE_LIMITS;
use locoref_model::LegContacts;
use locoref_test_support::model;
use nalgebra::{UnitQuaternion, Vector3};
use std::path::Path;

fn joint_cfg() -> SimConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/jointspace.toml");
    SimConfig::load(&path).unwrap()
}

/// The recipe without noise, randomization or pushes.
fn quiet_joint_cfg() -> SimConfig {
    let mut cfg = joint_cfg();
    cfg.env.noise.enabled = false;
    cfg.env.friction_range = None;
    cfg.env.random_initial_time = false;
    cfg.env.joint.push_interval = 0.0;
    cfg
}

#[test]
fn the_config_file_is_the_recipe() {
    let cfg = joint_cfg();
    assert_eq!(cfg.env.driver, Driver::Joint);
    assert_eq!(cfg.env.joint, JointConfig::default());
    assert_eq!(cfg.env.ticks_per_step, 10);
    // its [train] recipe is checked where it is read: locoref-rl's config tests
}

#[test]
fn actions_are_clipped_and_non_finite_ones_named() {
    let mut out = [0.0; NJ];
    let mut raw = [0.5f32; NJ];
    raw[3] = 250.0;
    raw[4] = -250.0;
    joint::clip_actions(&raw, 100.0, &mut out).unwrap();
    assert_eq!(out[0], 0.5);
    assert_eq!((out[3], out[4]), (100.0, -100.0));
    raw[7] = f32::NAN;
    assert_eq!(joint::clip_actions(&raw, 100.0, &mut out).unwrap_err().0, 7);
}

#[test]
fn pd_torques_track_default_plus_scaled_offsets_and_clamp_to_the_actuators() {
    let cfg = JointConfig::default();
    let d = cfg.default_q();
    assert_eq!(&d[0..3], &[-0.1, 0.8, -1.5]); // FR
    assert_eq!(&d[9..12], &[0.1, 1.0, -1.5]); // HL
    let mut a = [0.0; NJ];
    a[1] = 0.4; // FR thigh target 0.8 + 0.25·0.4 = 0.9
    let mut q = d;
    q[1] = 0.85;
    let mut qd = [0.0; NJ];
    qd[1] = 2.0;
    let tau = joint::pd_torques(&cfg, &d, &a, &q, &qd);
    // 20 · (0.9 − 0.85) − 0.5 · 2 = 0
    assert!(tau[1].abs() < 1e-12, "{}", tau[1]);
    assert!(tau
        .iter()
        .enumerate()
        .all(|(j, t)| j == 1 || t.abs() < 1e-12));
    qd[1] = 0.0;
    let tau = joint::pd_torques(&cfg, &d, &a, &q, &qd);
    assert!((tau[1] - 1.0).abs() < 1e-12);
    // a large offset saturates at the hip/thigh and knee limits
    let big = [100.0; NJ];
    let tau = joint::pd_torques(&cfg, &d, &big, &d, &[0.0; NJ]);
    for j in 0..NJ {
        assert_eq!(tau[j], TORQUE_LIMITS[j % 3], "joint {j}");
    }
}

#[test]
fn observation_layout_and_scales_are_the_recipes() {
    let mut end = 0;
    for (name, start, len) in JOINT_OBS_LAYOUT {
        assert_eq!(start, end, "{name}");
        end += len;
    }
    assert_eq!(end, JOINT_OBS_DIM);
    assert_eq!(JOINT_OBS_DIM, 48);
    let model = model();
    let cfg = quiet_joint_cfg();
    let mut env = LocoEnv::new(&model, &cfg, 0, 5);
    env.reset(&ResetOptions {
        command: Some(Command {
            vx: 0.8,
            vy: -0.2,
            yaw_rate: 0.0,
        }),
        ..Default::default()
    });
    assert_eq!((env.obs_dim(), env.action_dim()), (48, 12));
    let mut out = StepOutput::for_driver(Driver::Joint);
    let mut a = [0.0f32; JOINT_ACTION_DIM];
    a[2] = -0.3;
    a[5] = 150.0; // clipped to 100 in the observation's last actions
    for _ in 0..3 {
        env.step(&a, 0, &mut out);
    }
    assert!(!out.terminated && !out.truncated);
    let o = &out.obs;
    assert_eq!(o.len(), 48);
    let s = env.plant().sim.state();
    let q_bw = s.quat_wb.inverse();
    let v_b = q_bw * s.vel_w;
    let g_b = q_bw * Vector3::new(0.0, 0.0, -1.0);
    let c = env.joint_commands().unwrap();
    for k in 0..3 {
        assert!((o[k] - (2.0 * v_b[k]) as f32).abs() < 1e-6);
        assert!((o[3 + k] - (0.25 * s.omega_b[k]) as f32).abs() < 1e-6);
        assert!((o[6 + k] - g_b[k] as f32).abs() < 1e-6);
    }
    assert_eq!(o[9], 1.6);
    assert_eq!(o[10], -0.4);
    assert!((o[11] - (0.25 * c[2]) as f32).abs() < 1e-7);
    let d = cfg.env.joint.default_q();
    for j in 0..NJ {
        assert!((o[12 + j] - (s.q[j] - d[j]) as f32).abs() < 1e-6);
        assert!((o[24 + j] - (0.05 * s.qd[j]) as f32).abs() < 1e-6);
    }
    assert_eq!(o[36 + 2], -0.3);
    assert_eq!(o[36 + 5], 100.0);
    // 3 policy steps of 10 × 2 ms
    assert!((env.time() - 0.06).abs() < 1e-9);
}

fn level_state() -> RobotState {
    RobotState {
        pos_w: Vector3::new(0.0, 0.0, 0.30),
        quat_wb: UnitQuaternion::identity(),
        q: JointConfig::default().default_q(),
        ..Default::default()
    }
}

/// The weighted term `k` (weight 1, all others 0) of the reward for `state` and the inputs.
fn term(k: usize, state: &RobotState, f: impl Fn(&mut JointRewardInputs<'_>)) -> f64 {
    let mut cfg = JointConfig::default();
    let mut w = [0.0; JOINT_N_TERMS];
    w[k] = 1.0;
    cfg.reward = JointRewardScales {
        tracking_lin_vel: w[0],
        tracking_ang_vel: w[1],
        lin_vel_z: w[2],
        ang_vel_xy: w[3],
        orientation: w[4],
        torques: w[5],
        dof_vel: w[6],
        dof_acc: w[7],
        base_height: w[8],
        feet_air_time: w[9],
        collision: w[10],
        action_rate: w[11],
        stand_still: w[12],
        dof_pos_limits: w[13],
        termination: w[14],
    };
    cfg.only_positive_rewards = false;
    let model = model();
    let soft = cfg.soft_limits(&model.joint_range);
    let d = cfg.default_q();
    let contacts = LegContacts::default();
    let mut r = JointRewardInputs {
        state,
        commands: [0.5, 0.0, 0.0],
        tau: [0.0; NJ],
        last_qd: [0.0; NJ],
        actions: [0.0; NJ],
        last_actions: [0.0; NJ],
        dt: 0.02,
        contacts: &contacts,
        soft_limits: &soft,
        default_q: &d,
    };
    f(&mut r);
    let (total, terms) = joint::reward(&cfg, &r, &mut AirTime::default());
    assert!((total - terms.iter().sum::<f64>()).abs() < 1e-12);
    terms[k]
}

#[test]
fn each_reward_term_on_scripted_states() {
    let dt = 0.02;
    let names = JOINT_TERM_NAMES;
    let close = |a: f64, b: f64, what: &str| assert!((a - b).abs() < 1e-9, "{what}: {a} vs {b}");
    let mut s = level_state();
    s.vel_w = Vector3::new(0.3, 0.1, 0.2);
    s.omega_b = Vector3::new(0.5, -1.0, 0.4);
    // tracking: command (0.5, 0, 0) vs (0.3, 0.1) and ω_z 0.4, σ = 0.25
    close(
        term(0, &s, |_| {}),
        (-(0.04 + 0.01) / 0.25f64).exp() * dt,
        names[0],
    );
    close(
        term(1, &s, |_| {}),
        (-(0.16) / 0.25f64).exp() * dt,
        names[1],
    );
    close(term(2, &s, |_| {}), 0.04 * dt, names[2]);
    close(term(3, &s, |_| {}), 1.25 * dt, names[3]);
    // orientation: rolled by 0.1 rad → g_b = (0, −sin 0.1, −cos 0.1) in the body frame
    let mut tilted = level_state();
    tilted.quat_wb = UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0);
    close(
        term(4, &tilted, |_| {}),
        0.1f64.sin().powi(2) * dt,
        names[4],
    );
    close(term(5, &s, |r| r.tau[0] = 3.0), 9.0 * dt, names[5]);
    let mut moving = level_state();
    moving.qd[4] = 2.0;
    close(term(6, &moving, |_| {}), 4.0 * dt, names[6]);
    close(
        term(7, &moving, |r| r.last_qd[4] = 1.0),
        (1.0 / dt).powi(2) * dt,
        names[7],
    );
    close(term(8, &s, |_| {}), (0.30f64 - 0.25).powi(2) * dt, names[8]);
    // air time on a first contact is covered by the AirTime test; no contact → 0
    close(term(9, &s, |_| {}), 0.0, names[9]);
    let contact = LegContacts {
        thigh_force: [0.0, 0.5, 0.0, 0.0],
        calf_force: [0.05, 2.0, 3.0, 0.0],
        ..Default::default()
    };
    let c2 = contact;
    let v = {
        let cfg = JointConfig {
            only_positive_rewards: false,
            reward: JointRewardScales {
                tracking_lin_vel: 0.0,
                tracking_ang_vel: 0.0,
                lin_vel_z: 0.0,
                ang_vel_xy: 0.0,
                torques: 0.0,
                dof_acc: 0.0,
                feet_air_time: 0.0,
                action_rate: 0.0,
                dof_pos_limits: 0.0,
                collision: 1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let model = model();
        let soft = cfg.soft_limits(&model.joint_range);
        let d = cfg.default_q();
        let inputs = JointRewardInputs {
            state: &s,
            commands: [0.5, 0.0, 0.0],
            tau: [0.0; NJ],
            last_qd: [0.0; NJ],
            actions: [0.0; NJ],
            last_actions: [0.0; NJ],
            dt,
            contacts: &c2,
            soft_limits: &soft,
            default_q: &d,
        };
        joint::reward(&cfg, &inputs, &mut AirTime::default()).1[10]
    };
    // thigh 1 (0.5 N), calves 1 and 2 count; 0.05 N is below the 0.1 N threshold
    close(v, 3.0 * dt, names[10]);
    close(
        term(11, &s, |r| {
            r.actions[0] = 1.0;
            r.last_actions[0] = 0.5;
        }),
        0.25 * dt,
        names[11],
    );
    // stand still: only under a near-zero command
    let mut off = level_state();
    off.q[0] += 0.2;
    close(term(12, &off, |_| {}), 0.0, names[12]);
    close(
        term(12, &off, |r| r.commands = [0.05, 0.0, 0.0]),
        0.2 * dt,
        names[12],
    );
    // soft limits: the model's hip range [−hi, hi] scaled by 0.9 about its midpoint; q = 1.0
    // lies 1.0 − 0.9·hi outside
    let hip_hi = model().joint_range[0][1];
    let mut limit = level_state();
    limit.q[0] = 1.0;
    close(
        term(13, &limit, |_| {}),
        (1.0 - 0.9 * hip_hi) * dt,
        names[13],
    );
}

#[test]
fn only_positive_rewards_clips_the_total_at_zero() {
    let cfg = JointConfig::default();
    let model = model();
    let soft = cfg.soft_limits(&model.joint_range);
    let d = cfg.default_q();
    let mut s = level_state();
    s.vel_w = Vector3::new(-2.0, 2.0, 3.0); // large penalties, no tracking
    let contacts = LegContacts::default();
    let inputs = JointRewardInputs {
        state: &s,
        commands: [1.0, 0.0, 0.0],
        tau: [20.0; NJ],
        last_qd: [0.0; NJ],
        actions: [0.0; NJ],
        last_actions: [0.0; NJ],
        dt: 0.02,
        contacts: &contacts,
        soft_limits: &soft,
        default_q: &d,
    };
    let (total, terms) = joint::reward(&cfg, &inputs, &mut AirTime::default());
    assert!(terms.iter().sum::<f64>() < 0.0);
    assert_eq!(total, 0.0);
}

#[test]
fn standing_on_pd_the_feet_carry_the_weight_and_nothing_else_touches() {
    let model = model();
    let cfg = quiet_joint_cfg();
    let mut env = LocoEnv::new(&model, &cfg, 0, 1);
    env.reset(&ResetOptions {
        command: Some(Command::default()),
        ..Default::default()
    });
    let mut out = StepOutput::for_driver(Driver::Joint);
    for _ in 0..50 {
        env.step(&[0.0; JOINT_ACTION_DIM], 0, &mut out);
        assert!(!out.terminated, "fell standing: {:?}", out.fall_reason);
    }
    let mut c = LegContacts::default();
    env.plant().sim.leg_contacts(&mut c);
    let weight = model.total_mass() * 9.81;
    let sum: f64 = c.foot_force_z.iter().sum();
    assert!(
        (sum - weight).abs() < 0.05 * weight,
        "feet carry {sum} N of {weight}"
    );
    assert!(
        c.foot_force_z.iter().all(|&f| f > 10.0),
        "{:?}",
        c.foot_force_z
    );
    assert_eq!(c.thigh_force, [0.0; 4]);
    assert_eq!(c.calf_force, [0.0; 4]);
    // applied torques are the PD's and within the limits
    let tau = env.applied_torques();
    for j in 0..NJ {
        assert!(tau[j].abs() <= TORQUE_LIMITS[j % 3]);
    }
    assert!(tau.iter().any(|t| t.abs() > 1.0));
}

#[test]
fn training_commands_are_the_recipes_and_pushes_set_the_planar_velocity() {
    let model = model();
    let mut cfg = joint_cfg();
    cfg.env.noise.enabled = false;
    cfg.env.random_initial_time = false;
    cfg.env.joint.push_interval = 0.2; // every 10 policy steps
    let mut env = LocoEnv::new(&model, &cfg, 0, 9);
    let c = env.joint_commands().unwrap();
    assert!((-1.0..=1.0).contains(&c[0]) && (-1.0..=1.0).contains(&c[1]));
    assert!(c[0].hypot(c[1]) > 0.2 || (c[0] == 0.0 && c[1] == 0.0));
    assert!((-1.0..=1.0).contains(&c[2]));
    let mut out = StepOutput::for_driver(Driver::Joint);
    for k in 1..=10 {
        env.step(&[0.0; JOINT_ACTION_DIM], 0, &mut out);
        if k < 10 {
            assert!(env.plant().sim.state().vel_w.xy().norm() < 0.5);
        }
    }
    // the push at step 10 set (v_x, v_y) to a draw in ±1 m/s
    let v = env.plant().sim.state().vel_w;
    assert!(v.x.abs() <= 1.0 && v.y.abs() <= 1.0);
    assert!(v.xy().norm() > 1e-3, "{v:?}");
    // many draws: commands cover the ranges and the small ones are zeroed
    let mut seen = (f64::INFINITY, f64::NEG_INFINITY);
    let mut zeroed = 0;
    for seed in 0..200 {
        let env = LocoEnv::new(&model, &cfg, 0, seed);
        let c = env.joint_commands().unwrap();
        seen = (seen.0.min(c[0]), seen.1.max(c[0]));
        if c[0] == 0.0 && c[1] == 0.0 {
            zeroed += 1;
        } else {
            assert!(c[0].hypot(c[1]) > 0.2);
        }
    }
    assert!(seen.0 < -0.8 && seen.1 > 0.8, "{seen:?}");
    // P(‖(v_x, v_y)‖ ≤ 0.2) = π·0.04/4 ≈ 3 %
    assert!(zeroed < 20, "{zeroed}");
}

#[test]
fn pool_dimensions_errors_and_determinism() {
    let model = model();
    let cfg = joint_cfg();
    let mut a = EnvPool::new(&model, &cfg, 4, 2, 4, 7).unwrap();
    let mut b = EnvPool::new(&model, &cfg, 4, 1, 4, 7).unwrap();
    assert_eq!((a.obs_dim(), a.action_dim()), (48, 12));
    match a.step(&[0.0; 4 * 25]) {
        Err(PoolError::Argument(m)) => assert!(m.contains("4 × 12"), "{m}"),
        other => panic!("wrong-width actions accepted: {:?}", other.map(|_| ())),
    }
    let acts: Vec<f32> = (0..4 * 12).map(|k| ((k % 7) as f32 - 3.0) * 0.2).collect();
    for _ in 0..5 {
        let ra = a.step(&acts).unwrap().clone();
        let rb = b.step(&acts).unwrap();
        assert_eq!(ra.obs, rb.obs);
        assert_eq!(ra.reward, rb.reward);
        assert_eq!(ra.reward_terms.len(), 4 * JOINT_N_TERMS);
    }
    let mut nan = acts.clone();
    nan[12 + 5] = f32::NAN;
    let r = a.step(&nan).unwrap();
    assert!(r.truncated[1]);
    let msg = format!("{}", r.errors[1].as_ref().unwrap());
    assert!(msg.contains("channel 5 (FL calf offset)"), "{msg}");
}
