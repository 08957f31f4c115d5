//! The model-based backbone in the loop: WBIC constraint satisfaction, consistency of its
//! feed-forward torques with MuJoCo's inverse dynamics, and the acceptance runs.
#![allow(clippy::needless_range_loop)]

use locoref_control::types::{DynamicsSnapshot, RobotState, NJ};
use locoref_control::wbic::{Wbic, WbicConfig, WbicTargets};
use locoref_control::{Command, References};
use locoref_env::episode::{run_episode, Disturbance, EpisodeSpec, Plant};
use locoref_env::SimConfig;
use locoref_model::constants::{nominal_leg_angles, paper_joint_to_mj, TORQUE_LIMITS};
use locoref_model::{DynamicsEvaluator, Go2Model, Go2Sim};
use locoref_test_support::model;
use mujoco_rs::mujoco_c as ffi;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use std::sync::Arc;

#[test]
fn wbic_forces_satisfy_friction_pyramid_and_floating_base_rows_while_trotting() {
    let model = model();
    let cfg = SimConfig::default();
    let w = &cfg.controller.wbic;
    let mut plant = Plant::new(&model, &cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    plant.reset_random(&cfg, &mut rng, 0.0);
    let cmd = Command {
        vx: 0.8,
        vy: 0.1,
        yaw_rate: 0.1,
    };
    let refs = References::neutral(125.0, 0.005);
    let mut checked_stance = 0;
    for k in 0..1500 {
        let tau = plant.tick(&cmd, &refs);
        let out = plant.controller.wbic_output().clone();
        let contact = plant.controller.info().contact;
        assert!(out.qp_ok, "QP failed at tick {k}");
        for (j, t) in tau.iter().enumerate() {
            assert!(t.abs() <= TORQUE_LIMITS[j % 3] + 1e-12, "torque {j} = {t}");
        }
        let scale = 1e-6 * (1.0 + out.f_w.iter().map(|f| f.norm()).fold(0.0, f64::max));
        for leg in 0..4 {
            let f = out.f_w[leg];
            if contact[leg] {
                checked_stance += 1;
                assert!(f.z >= -scale, "tick {k} leg {leg}: fz {}", f.z);
                assert!(f.z <= w.f_max + scale);
                for fxy in [f.x, f.y] {
                    assert!(fxy.abs() <= w.mu * f.z + scale, "tick {k} leg {leg}: {f:?}");
                }
            } else {
                assert_eq!(f, Vector3::zeros());
            }
        }
        // Floating-base rows of M q̈* + h − J_cᵀ f* vanish.
        let snap: &DynamicsSnapshot = &plant.snapshot;
        let mut gen = snap.mass_matrix * out.qdd + snap.bias;
        for leg in 0..4 {
            gen -= snap.foot_jac[leg].transpose() * out.f_w[leg];
        }
        let row_scale = 1e-6 * (1.0 + snap.bias.norm());
        for r in 0..6 {
            assert!(
                gen[r].abs() < row_scale,
                "tick {k}: floating-base row {r} = {}",
                gen[r]
            );
        }
        // The joint rows are the feed-forward torques.
        for j in 0..NJ {
            assert!((gen[6 + j] - out.tau_ff[j]).abs() < 1e-9);
        }
    }
    assert!(checked_stance > 2000);
}

/// Independent oracle: MuJoCo's mj_inverse on a model copy with constraints disabled gives
/// M q̈ + h − passive; subtracting Jᵀ f* (Jacobians from mj_jac, MuJoCo order) must give the
/// controller's floating-base rows (zero) and feed-forward torques.
fn check_against_mj_inverse(state: &RobotState, targets: &WbicTargets) {
    let mut free = Go2Model::load_default().unwrap();
    {
        let mj = Arc::get_mut(&mut free.mj).expect("unique model");
        unsafe { mj.ffi_mut().opt.disableflags |= ffi::mjtDisableBit::mjDSBL_CONSTRAINT as i32 };
    }
    let mut ev = DynamicsEvaluator::new(&free);
    let mut snap = DynamicsSnapshot::default();
    ev.evaluate(state, &mut snap);
    let mut wbic = Wbic::new(WbicConfig::default());
    let out = wbic.update(state, &snap, targets).clone();
    assert!(out.qp_ok);

    let mut sim = Go2Sim::new(&free);
    sim.reset(&state.pos_w, &state.quat_wb, &state.q);
    let m = free.mj.ffi();
    let perm = free.ids.dof_perm;
    unsafe {
        let d: *mut ffi::mjData = sim.mj_data_mut();
        let qvel = std::slice::from_raw_parts_mut((*d).qvel, 18);
        let qacc = std::slice::from_raw_parts_mut((*d).qacc, 18);
        let v = state.generalized_velocity();
        for i in 0..18 {
            qvel[perm[i]] = v[i];
            qacc[perm[i]] = out.qdd[i];
        }
        ffi::mj_inverse(m, d);
        let qfrc_inv = std::slice::from_raw_parts((*d).qfrc_inverse, 18).to_vec();
        // Jᵀ f* in MuJoCo order from MuJoCo's own Jacobians.
        let mut jtf = [0.0f64; 18];
        let mut jacp = vec![0.0f64; 3 * 18];
        for leg in 0..4 {
            let site = free.ids.foot_site[leg];
            let p = std::slice::from_raw_parts((*d).site_xpos.add(3 * site), 3);
            let p = [p[0], p[1], p[2]];
            ffi::mj_jac(
                m,
                d,
                jacp.as_mut_ptr(),
                std::ptr::null_mut(),
                &p,
                free.ids.calf_body[leg] as i32,
            );
            for c in 0..18 {
                for r in 0..3 {
                    jtf[c] += jacp[r * 18 + c] * out.f_w[leg][r];
                }
            }
        }
        for r in 0..6 {
            let res = qfrc_inv[r] - jtf[r];
            assert!(res.abs() < 1e-6, "floating-base row {r}: {res}");
        }
        for j in 0..NJ {
            let mj = 6 + paper_joint_to_mj(j);
            let tau = qfrc_inv[mj] - jtf[mj];
            assert!(
                (tau - out.tau_ff[j]).abs() < 1e-6,
                "joint {j}: mj_inverse {tau} vs τ_ff {}",
                out.tau_ff[j]
            );
        }
    }
}

fn standing_state(model: &Go2Model) -> (RobotState, DynamicsSnapshot) {
    let (hip, knee) = nominal_leg_angles(0.32);
    let q = [
        0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee,
    ];
    let mut sim = Go2Sim::new(model);
    sim.reset(
        &Vector3::new(0.0, 0.0, 0.32),
        &UnitQuaternion::identity(),
        &q,
    );
    let state = sim.state();
    let mut ev = DynamicsEvaluator::new(model);
    let mut snap = DynamicsSnapshot::default();
    ev.evaluate(&state, &mut snap);
    (state, snap)
}

#[test]
fn feed_forward_torques_match_mj_inverse_on_a_static_stance() {
    let model = model();
    let (state, snap) = standing_state(&model);
    let mg = model.total_mass() * 9.81;
    let targets = WbicTargets {
        contact: [true; 4],
        f_des_w: [Vector3::new(0.0, 0.0, mg / 4.0); 4],
        body_pos_w: state.pos_w,
        body_rot_w: Rotation3::identity(),
        ..WbicTargets::default()
    };
    check_against_mj_inverse(&state, &targets);
    // Standing with f_des = mg/4: the forces carry the weight, the corrections stay small
    // (only the CoM offset redistributes them) and the body barely accelerates.
    let mut wbic = Wbic::new(WbicConfig::default());
    let out = wbic.update(&state, &snap, &targets).clone();
    let fz: f64 = out.f_w.iter().map(|f| f.z).sum();
    assert!((fz - mg).abs() < 0.01 * mg, "Σfz {fz} vs mg {mg}");
    for f in &out.f_w {
        assert!(
            (f - Vector3::new(0.0, 0.0, mg / 4.0)).norm() < 0.15 * mg / 4.0,
            "{f:?}"
        );
    }
    assert!(out.qdd.fixed_rows::<6>(0).norm() < 0.05, "{}", out.qdd);
}

#[test]
fn feed_forward_torques_match_mj_inverse_in_a_moving_trot_state() {
    let model = model();
    let (mut state, _) = standing_state(&model);
    state.vel_w = Vector3::new(0.7, -0.1, 0.05);
    state.omega_b = Vector3::new(0.2, -0.3, 0.1);
    for j in 0..NJ {
        state.qd[j] = 0.5 * ((j as f64) * 1.3).sin();
    }
    let targets = WbicTargets {
        contact: [true, false, false, true],
        f_des_w: [Vector3::new(5.0, -3.0, 125.0); 4],
        body_pos_w: state.pos_w + Vector3::new(0.05, 0.0, 0.0),
        body_vel_w: Vector3::new(0.8, 0.0, 0.0),
        body_rot_w: Rotation3::from_euler_angles(0.0, 0.05, 0.1),
        swing_pos_w: [Vector3::new(0.25, 0.15, 0.08); 4],
        swing_vel_w: [Vector3::new(1.0, 0.0, 0.3); 4],
        ..WbicTargets::default()
    };
    check_against_mj_inverse(&state, &targets);
}

#[test]
fn backbone_trots_20s_at_0p8_from_random_initial_states() {
    let model = model();
    let cfg = SimConfig::default();
    for seed in 0..4 {
        let r = run_episode(
            &model,
            &cfg,
            &EpisodeSpec {
                seed,
                ..EpisodeSpec::default()
            },
        );
        assert!(r.survived, "seed {seed}: {r:?}");
        assert!(
            (0.7..=0.9).contains(&r.mean_forward_speed),
            "seed {seed}: {}",
            r.mean_forward_speed
        );
        assert_eq!(r.qp_failure_fraction, 0.0);
    }
}

#[test]
fn backbone_tracks_forward_lateral_and_yaw_commands() {
    let model = model();
    let cfg = SimConfig::default();
    let cases = [
        (0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0),
        (1.0, 0.0, 0.0),
        (0.5, 0.2, 0.0),
        (0.5, -0.2, 0.0),
        (0.5, 0.0, 0.2),
        (0.5, 0.0, -0.2),
    ];
    for (i, (vx, vy, yaw_rate)) in cases.into_iter().enumerate() {
        let spec = EpisodeSpec {
            command: Command { vx, vy, yaw_rate },
            duration: 8.0,
            seed: 100 + i as u64,
            ..EpisodeSpec::default()
        };
        let r = run_episode(&model, &cfg, &spec);
        assert!(r.survived, "{vx} {vy} {yaw_rate}: {r:?}");
        assert!(
            (r.mean_forward_speed - vx).abs() < 0.1,
            "vx {vx}: {}",
            r.mean_forward_speed
        );
        assert!(
            (r.mean_lateral_speed - vy).abs() < 0.05,
            "vy {vy}: {}",
            r.mean_lateral_speed
        );
        assert!(
            (r.mean_yaw_rate - yaw_rate).abs() < 0.05,
            "yaw {yaw_rate}: {}",
            r.mean_yaw_rate
        );
    }
}

#[test]
fn backbone_survives_a_half_metre_per_second_push_in_six_directions() {
    let model = model();
    let cfg = SimConfig::default();
    let dirs = [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    for (i, d) in dirs.iter().enumerate() {
        // Onset after three 0.4 s gait cycles; 5.5 s survival window.
        let spec = EpisodeSpec {
            duration: 1.2 + 5.5,
            seed: 200 + i as u64,
            disturbance: Some(Disturbance {
                time: 1.2,
                dv_b: Vector3::from(*d) * 0.5,
            }),
            ..EpisodeSpec::default()
        };
        let r = run_episode(&model, &cfg, &spec);
        assert!(r.survived, "push {d:?}: {r:?}");
    }
}

#[test]
fn episodes_are_deterministic_for_a_seed_and_differ_across_seeds() {
    let model = model();
    let cfg = SimConfig::default();
    let spec = EpisodeSpec {
        duration: 2.0,
        seed: 5,
        ..EpisodeSpec::default()
    };
    let a = run_episode(&model, &cfg, &spec);
    let b = run_episode(&model, &cfg, &spec);
    assert_eq!(a, b);
    let c = run_episode(&model, &cfg, &EpisodeSpec { seed: 6, ..spec });
    assert_ne!(a.torque_rms, c.torque_rms);
}

#[test]
fn velocity_change_is_r_wb_times_dv_b() {
    let model = model();
    let mut sim = Go2Sim::new(&model);
    let quat = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7);
    let (hip, knee) = nominal_leg_angles(0.32);
    let q = [
        0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee,
    ];
    sim.reset(&Vector3::new(0.0, 0.0, 0.4), &quat, &q);
    let before = sim.state();
    let dv_b = Vector3::new(0.3, -1.2, 0.5);
    sim.apply_velocity_change_b(&dv_b);
    let after = sim.state();
    let expected = quat.to_rotation_matrix() * dv_b;
    assert!((after.vel_w - before.vel_w - expected).norm() < 1e-12);
    assert_eq!(after.omega_b, before.omega_b);
}
