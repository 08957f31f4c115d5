//! The MPC+WBIC baseline in the loop: survival and speed tracking over 20 s trots, schedule
//! consistency with the backbone, allocation-free ticks and the MPC solve time.
#![allow(clippy::needless_range_loop)]

use locoref_control::mpc::{MpcConfig, MpcController};
use locoref_control::types::NLEGS;
use locoref_control::Command;
use locoref_env::episode::{FallReason, Plant};
use locoref_env::SimConfig;
use locoref_model::Go2Model;
use locoref_test_support::alloc::thread_allocations;
use locoref_test_support::model;
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

// Counts allocations per thread (tests run in parallel threads): `thread_allocations`.
locoref_test_support::counting_allocator!();

/// Figures of one MPC+WBIC run.
#[derive(Debug, Clone)]
#[allow(dead_code)] // printed with {:?}
struct Run {
    survived: bool,
    fall: Option<FallReason>,
    time: f64,
    mean_vx: f64,
    mean_vy: f64,
    mean_yaw_rate: f64,
    mean_height_error: f64,
    max_roll: f64,
    max_pitch: f64,
    mpc_failures: u64,
    wbic_failures: usize,
    /// Wall time of every MPC solve (µs).
    solve_us: Vec<f64>,
    /// Mean |f_WBIC − f_MPC| over stance legs (N): how much WBIC changes the MPC forces.
    mean_force_correction: f64,
}

impl Run {
    fn solve_stats(&self) -> (f64, f64) {
        let mut t = self.solve_us.clone();
        t.sort_by(f64::total_cmp);
        (t[t.len() / 2], *t.last().unwrap())
    }
}

fn run(
    model: &Go2Model,
    cfg: &SimConfig,
    mpc_cfg: &MpcConfig,
    cmd: Command,
    duration: f64,
    seed: u64,
) -> Run {
    let mut plant = Plant::new(model, cfg);
    let mut ctrl = MpcController::new(cfg.controller.clone(), mpc_cfg.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    plant.reset_random(cfg, &mut rng, 0.0);
    ctrl.reset(0.0);
    let dt = model.timestep();
    let n_ticks = (duration / dt).round() as usize;
    let warmup = 1.0;
    let nominal = cfg.controller.body.nominal_height;
    let (mut vx, mut vy, mut wz, mut n_speed) = (0.0, 0.0, 0.0, 0usize);
    let (mut h_err, mut max_roll, mut max_pitch) = (0.0, 0.0f64, 0.0f64);
    let (mut f_corr, mut n_corr) = (0.0, 0usize);
    let mut wbic_failures = 0;
    let mut solve_us = Vec::with_capacity(n_ticks / 13 + 2);
    let mut fall = None;
    let mut ticks = 0;
    for k in 0..n_ticks {
        plant.sim.read_state(&mut plant.state);
        plant.dynamics.evaluate(&plant.state, &mut plant.snapshot);
        let solves = ctrl.mpc().stats().solves;
        let tau = ctrl.tick(&plant.state, &plant.snapshot, &cmd).tau;
        if ctrl.mpc().stats().solves != solves {
            solve_us.push(ctrl.mpc().stats().solve_time_us);
        }
        let out = ctrl.controller().wbic_output();
        wbic_failures += usize::from(!out.qp_ok);
        let contact = ctrl.controller().info().contact;
        for leg in 0..NLEGS {
            if contact[leg] {
                f_corr += (out.f_w[leg] - ctrl.forces_w()[leg]).norm();
                n_corr += 1;
            }
        }
        plant.sim.set_torques(&tau);
        plant.sim.step();
        ticks = k + 1;
        let t = ticks as f64 * dt;
        let s = plant.sim.state();
        let rpy = s.rpy();
        max_roll = max_roll.max(rpy.x.abs());
        max_pitch = max_pitch.max(rpy.y.abs());
        h_err += (s.pos_w.z - nominal).abs();
        if t >= warmup {
            let v_h = UnitQuaternion::from_euler_angles(0.0, 0.0, rpy.z).inverse() * s.vel_w;
            vx += v_h.x;
            vy += v_h.y;
            wz += (s.quat_wb * s.omega_b).z;
            n_speed += 1;
        }
        if let Some(r) = plant.fall_reason(cfg) {
            fall = Some(r);
            break;
        }
    }
    let ns = n_speed.max(1) as f64;
    Run {
        survived: fall.is_none(),
        fall,
        time: ticks as f64 * dt,
        mean_vx: vx / ns,
        mean_vy: vy / ns,
        mean_yaw_rate: wz / ns,
        mean_height_error: h_err / ticks.max(1) as f64,
        max_roll,
        max_pitch,
        mpc_failures: ctrl.mpc().stats().failures,
        wbic_failures,
        solve_us,
        mean_force_correction: f_corr / n_corr.max(1) as f64,
    }
}

fn report(label: &str, r: &Run) {
    let (med, worst) = r.solve_stats();
    eprintln!(
        "{label}: survived {} ({:?}, {:.2} s), v_x {:.3}, v_y {:.3}, ψ̇ {:.3}, |Δz| {:.4}, \
         max roll {:.3}, max pitch {:.3}, MPC failures {}, WBIC failures {}, \
         |f_WBIC − f_MPC| {:.1} N, solve median {med:.1} µs, worst {worst:.1} µs ({} solves)",
        r.survived,
        r.fall,
        r.time,
        r.mean_vx,
        r.mean_vy,
        r.mean_yaw_rate,
        r.mean_height_error,
        r.max_roll,
        r.max_pitch,
        r.mpc_failures,
        r.wbic_failures,
        r.mean_force_correction,
        r.solve_us.len()
    );
}

#[test]
fn mpc_wbic_trots_20s_at_0p8_from_random_initial_states() {
    let model = model();
    let cfg = SimConfig::default();
    let mpc = MpcConfig::default();
    let cmd = Command {
        vx: 0.8,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    for seed in 0..4 {
        let r = run(&model, &cfg, &mpc, cmd, 20.0, seed);
        report(&format!("v_x 0.8, seed {seed}"), &r);
        assert!(r.survived, "seed {seed}: {r:?}");
        assert!(
            (0.7..=0.9).contains(&r.mean_vx),
            "seed {seed}: mean forward speed {}",
            r.mean_vx
        );
        assert_eq!(r.mpc_failures, 0, "seed {seed}");
        assert_eq!(r.wbic_failures, 0, "seed {seed}");
    }
}

#[test]
fn mpc_wbic_survives_and_tracks_forward_lateral_and_yaw_commands() {
    let model = model();
    let cfg = SimConfig::default();
    let mpc = MpcConfig::default();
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
        let cmd = Command { vx, vy, yaw_rate };
        let r = run(&model, &cfg, &mpc, cmd, 20.0, 100 + i as u64);
        report(&format!("command ({vx}, {vy}, {yaw_rate})"), &r);
        assert!(r.survived, "{cmd:?}: {r:?}");
        assert!((r.mean_vx - vx).abs() < 0.1, "{cmd:?}: v_x {}", r.mean_vx);
        assert!((r.mean_vy - vy).abs() < 0.05, "{cmd:?}: v_y {}", r.mean_vy);
        assert!(
            (r.mean_yaw_rate - yaw_rate).abs() < 0.05,
            "{cmd:?}: yaw rate {}",
            r.mean_yaw_rate
        );
        assert_eq!(r.mpc_failures, 0, "{cmd:?}");
    }
}

#[test]
fn mpc_schedule_matches_the_backbone_and_forces_are_held_between_solves() {
    let model = model();
    let cfg = SimConfig::default();
    let mpc_cfg = MpcConfig::default();
    let mut plant = Plant::new(&model, &cfg);
    let mut ctrl = MpcController::new(cfg.controller.clone(), mpc_cfg.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    plant.reset_random(&cfg, &mut rng, 0.0);
    ctrl.reset(0.0);
    let cmd = Command {
        vx: 0.5,
        vy: 0.1,
        yaw_rate: 0.1,
    };
    let radius = cfg.controller.legs.foot_radius;
    let mut held = [Vector3::zeros(); NLEGS];
    let mut saw_landing_in_horizon = false;
    for k in 0..1000 {
        plant.sim.read_state(&mut plant.state);
        plant.dynamics.evaluate(&plant.state, &mut plant.snapshot);
        let solves = ctrl.mpc().stats().solves;
        let tau = ctrl.tick(&plant.state, &plant.snapshot, &cmd).tau;
        let solved = ctrl.mpc().stats().solves != solves;
        assert_eq!(
            solved,
            (k / mpc_cfg.iterations_between_mpc) * mpc_cfg.iterations_between_mpc == k,
            "tick {k}"
        );
        if solved {
            // Step 0 of the horizon has exactly the contacts the backbone used in this tick.
            assert_eq!(
                ctrl.horizon_contacts()[0],
                ctrl.controller().info().contact,
                "tick {k}"
            );
            for leg in 0..NLEGS {
                if ctrl.horizon_contacts()[0][leg] {
                    // Current stance feet: measured contact point.
                    let p = plant.snapshot.foot_pos_w[leg] - Vector3::new(0.0, 0.0, radius);
                    assert!((ctrl.horizon_feet_w()[0][leg] - p).norm() < 1e-12);
                } else {
                    assert_eq!(ctrl.forces_w()[leg], Vector3::zeros());
                    // A swinging leg that lands within the horizon is placed at the backbone's
                    // touchdown target (its contact point).
                    if let Some(step) = ctrl.horizon_contacts().iter().position(|c| c[leg]) {
                        saw_landing_in_horizon = true;
                        let target = ctrl.controller().info().foothold_w[leg]
                            - Vector3::new(0.0, 0.0, radius);
                        let d = (ctrl.horizon_feet_w()[step][leg] - target).norm();
                        assert!(d < 1e-9, "tick {k} leg {leg}: {d}");
                    }
                }
            }
            held = *ctrl.forces_w();
        } else {
            assert_eq!(*ctrl.forces_w(), held, "tick {k}");
        }
        plant.sim.set_torques(&tau);
        plant.sim.step();
        assert!(plant.fall_reason(&cfg).is_none(), "fell at tick {k}");
    }
    assert!(saw_landing_in_horizon);
}

/// configs/mpc-faithful.toml: the baseline as Cheetah-Software builds it (issue 46).
fn faithful() -> SimConfig {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/mpc-faithful.toml");
    SimConfig::load(&path).unwrap()
}

/// The MPC baseline's controller as the environment builds it (its WBIC floating-base weight).
fn baseline(cfg: &SimConfig) -> MpcController {
    let mut c = cfg.controller.clone();
    c.wbic.w_floating_base = cfg.mpc_baseline.w_floating_base;
    MpcController::new(c, cfg.mpc_baseline.mpc.clone())
}

/// Per-tick record of a 0.8 m/s trot: for every tick, whether the MPC solved, the scheduled
/// contacts, the held MPC forces and WBIC's optimised forces.
struct Trace {
    solved: Vec<bool>,
    contact: Vec<[bool; NLEGS]>,
    mpc_f: Vec<[Vector3<f64>; NLEGS]>,
    wbic_f: Vec<[Vector3<f64>; NLEGS]>,
    /// At each solve: the largest horizontal offset of step 0's position reference from the
    /// measured CoM (m).
    ref_offset: Vec<f64>,
}

fn trace(cfg: &SimConfig, ticks: usize, seed: u64) -> Trace {
    let model = model();
    let mut plant = Plant::new(&model, cfg);
    let mut ctrl = baseline(cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    plant.reset_random(cfg, &mut rng, 0.0);
    ctrl.reset(0.0);
    let cmd = Command {
        vx: 0.8,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let mut t = Trace {
        solved: Vec::new(),
        contact: Vec::new(),
        mpc_f: Vec::new(),
        wbic_f: Vec::new(),
        ref_offset: Vec::new(),
    };
    for k in 0..ticks {
        plant.sim.read_state(&mut plant.state);
        plant.dynamics.evaluate(&plant.state, &mut plant.snapshot);
        let solves = ctrl.mpc().stats().solves;
        let tau = ctrl.tick(&plant.state, &plant.snapshot, &cmd).tau;
        t.solved.push(ctrl.mpc().stats().solves != solves);
        if ctrl.mpc().stats().solves != solves {
            let (x0, xr) = (ctrl.mpc().x0(), ctrl.mpc().x_ref());
            t.ref_offset
                .push((xr[3] - x0[3]).abs().max((xr[4] - x0[4]).abs()));
        }
        t.contact.push(ctrl.controller().info().contact);
        t.mpc_f.push(*ctrl.forces_w());
        t.wbic_f.push(ctrl.controller().wbic_output().f_w);
        plant.sim.set_torques(&tau);
        plant.sim.step();
        assert!(plant.fall_reason(cfg).is_none(), "fell at tick {k}");
    }
    t
}

#[test]
fn faithful_timing_gives_every_stance_leg_an_mpc_force_on_every_tick() {
    // Cheetah's timing (0.26 s cycle = 10 segments × 13 ticks, solves at the contact switches):
    // a leg in stance always has an MPC force, a swinging leg never keeps one, and the solves
    // fall every 13 ticks, so a switch is always a solve tick.
    let cfg = faithful();
    let t = trace(&cfg, 1500, 2);
    let mut switches = 0;
    for k in 0..t.solved.len() {
        for leg in 0..NLEGS {
            if t.contact[k][leg] {
                assert!(
                    t.mpc_f[k][leg].z > 1.0,
                    "tick {k} leg {leg}: stance without MPC force {:?}",
                    t.mpc_f[k][leg]
                );
            } else {
                assert_eq!(t.mpc_f[k][leg], Vector3::zeros(), "tick {k} leg {leg}");
            }
        }
        if k > 0 && t.contact[k] != t.contact[k - 1] {
            switches += 1;
            assert!(t.solved[k], "contact switch at tick {k} without a solve");
        }
    }
    // 3 s of a 0.26 s cycle: two switches per cycle
    assert!(switches >= 22, "{switches} switches");
    // after the first switch the solves are 13 ticks apart: segment-locked
    let first = (1..t.contact.len())
        .find(|&k| t.contact[k] != t.contact[k - 1])
        .unwrap();
    let solves: Vec<usize> = (first..t.solved.len()).filter(|&k| t.solved[k]).collect();
    assert!(solves.windows(2).all(|w| w[1] - w[0] == 13), "{solves:?}");
    // the integrated position reference stays within ±0.1 m of the measured CoM, and leads it
    let lim = cfg.controller.body.max_position_error;
    assert!(
        t.ref_offset.iter().all(|d| *d <= lim + 1e-12),
        "{:?}",
        t.ref_offset
    );
    assert!(t.ref_offset.iter().any(|d| *d > 0.02), "{:?}", t.ref_offset);
}

#[test]
fn todays_timing_leaves_landing_legs_without_mpc_force_until_the_next_solve() {
    // The 0.4 s backbone cycle with solves every 13 ticks from the first tick: a switch lands
    // 0–12 ticks before the next solve, and until then the landing pair has no MPC force. Prints
    // what WBIC (floating-base weight 0.1) adds of its own in that window (docs/results/
    // mpc-fidelity/).
    let cfg = SimConfig::default();
    let t = trace(&cfg, 5000, 2);
    let (mut n, mut sum_fz, mut max_fz) = (0usize, 0.0, 0.0f64);
    let (mut n_ok, mut sum_ok) = (0usize, 0.0);
    let mut windows = 0;
    for k in 500..t.solved.len() {
        let mut any = false;
        for leg in 0..NLEGS {
            if t.contact[k][leg] && t.mpc_f[k][leg] == Vector3::zeros() {
                n += 1;
                any = true;
                sum_fz += t.wbic_f[k][leg].z;
                max_fz = max_fz.max(t.wbic_f[k][leg].z);
            } else if t.contact[k][leg] {
                n_ok += 1;
                sum_ok += t.wbic_f[k][leg].z;
            }
        }
        if any
            && (k == 0
                || !(0..NLEGS)
                    .any(|l| t.contact[k - 1][l] && t.mpc_f[k - 1][l] == Vector3::zeros()))
        {
            windows += 1;
        }
    }
    assert!(n > 0 && windows > 0, "no stance leg without MPC force");
    eprintln!(
        "today's timing, 9 s of a 0.8 m/s trot: {windows} windows, {n} leg-ticks in stance without MPC force \
         ({:.1} ticks per window and leg pair); WBIC f_z there: mean {:.2} N, max {:.2} N; \
         stance legs with an MPC force: mean WBIC f_z {:.1} N",
        n as f64 / (2.0 * windows as f64),
        sum_fz / n as f64,
        max_fz,
        sum_ok / n_ok as f64
    );
}

#[test]
fn mpc_controller_tick_does_not_allocate() {
    for (name, cfg) in [("today", SimConfig::default()), ("faithful", faithful())] {
        tick_does_not_allocate(name, &cfg);
    }
}

fn tick_does_not_allocate(name: &str, cfg: &SimConfig) {
    let model = model();
    let mut plant = Plant::new(&model, cfg);
    let mut ctrl = baseline(cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    plant.reset_random(cfg, &mut rng, 0.0);
    ctrl.reset(0.0);
    let cmd = Command {
        vx: 0.8,
        vy: 0.1,
        yaw_rate: 0.1,
    };
    let step = |plant: &mut Plant, ctrl: &mut MpcController| {
        plant.sim.read_state(&mut plant.state);
        plant.dynamics.evaluate(&plant.state, &mut plant.snapshot);
        let tau = ctrl.tick(&plant.state, &plant.snapshot, &cmd).tau;
        plant.sim.set_torques(&tau);
        plant.sim.step();
    };
    for _ in 0..400 {
        step(&mut plant, &mut ctrl);
    }
    let before = thread_allocations();
    for _ in 0..1000 {
        step(&mut plant, &mut ctrl);
    }
    let allocs = thread_allocations() - before;
    assert_eq!(allocs, 0, "{name}: {allocs} allocations in 1000 ticks");
    assert!(ctrl.mpc().stats().solves > 70, "{name}");
    assert!(plant.fall_reason(cfg).is_none(), "{name}");
}

#[test]
#[ignore = "timing; run with `cargo test --release -p locoref-env --test mpc -- --ignored --nocapture`"]
fn mpc_solve_time_over_a_20s_trot() {
    let model = model();
    let cfg = SimConfig::default();
    let cmd = Command {
        vx: 0.8,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let r = run(&model, &cfg, &MpcConfig::default(), cmd, 20.0, 0);
    report("timing v_x 0.8", &r);
    let (median, worst) = r.solve_stats();
    let mut t = r.solve_us.clone();
    t.sort_by(f64::total_cmp);
    let p99 = t[(t.len() * 99) / 100];
    eprintln!("MPC solve time over {} solves: median {median:.1} µs, p99 {p99:.1} µs, worst {worst:.1} µs", t.len());
    assert!(r.survived);
}

#[test]
fn mpc_forces_alone_carry_the_trot_with_the_mini_cheetah_wbic_weight() {
    // With WBIC's floating-base weight at the Mini Cheetah's 0.1 the QP keeps the desired forces
    // (a large weight lets it re-plan them from its own tasks): the MPC must do the work.
    let model = model();
    let mut cfg = SimConfig::default();
    cfg.controller.wbic.w_floating_base = [0.1; 6];
    let cmd = Command {
        vx: 0.8,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let r = run(&model, &cfg, &MpcConfig::default(), cmd, 20.0, 5);
    report("w_fb 0.1, v_x 0.8", &r);
    assert!(r.survived, "{r:?}");
    assert!((0.7..=0.9).contains(&r.mean_vx), "{}", r.mean_vx);
    assert!(
        r.mean_force_correction < 2.0,
        "WBIC changed the MPC forces by {} N",
        r.mean_force_correction
    );
    assert!(r.mean_height_error < 0.02, "{}", r.mean_height_error);
}

#[test]
#[ignore = "characterisation (Mini Cheetah WBIC weight); env LOCOREF_W_FB, LOCOREF_REG_W=0|1, LOCOREF_TURN=0|1"]
fn mpc_wbic_with_reference_floating_base_weight() {
    let model = model();
    let mut cfg = SimConfig::default();
    let w: f64 = std::env::var("LOCOREF_W_FB")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.1);
    cfg.controller.wbic.w_floating_base = [w; 6];
    let flag = |name: &str, default: bool| std::env::var(name).map(|v| v == "1").unwrap_or(default);
    let mpc = MpcConfig {
        regularize_about_weight: flag("LOCOREF_REG_W", true),
        turn_reference: flag("LOCOREF_TURN", false),
        ..MpcConfig::default()
    };
    eprintln!("{mpc:?}");
    for (vx, vy, yaw_rate) in [
        (0.8, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        (1.0, 0.0, 0.0),
        (0.5, 0.2, 0.0),
        (0.5, 0.0, 0.2),
    ] {
        for seed in 0..2 {
            let r = run(&model, &cfg, &mpc, Command { vx, vy, yaw_rate }, 20.0, seed);
            report(
                &format!("w_fb {w}: ({vx}, {vy}, {yaw_rate}) seed {seed}"),
                &r,
            );
        }
    }
}
