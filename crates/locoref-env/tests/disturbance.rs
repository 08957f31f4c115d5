//! The physics of the evaluation's disturbances, measured from the simulation's state change:
//! force pulses deliver the impulse m·Δv for every duration (a whole number of ticks), and the
//! rotational kick changes the base's body-frame angular velocity by the requested Δω_b.

use locoref_control::Command;
use locoref_env::config::DisturbanceMode;
use locoref_env::env::{LocoEnv, ResetOptions, ScheduledDisturbance, StepOutput};
use locoref_env::SimConfig;
use locoref_test_support::model;
use nalgebra::Vector3;

const ACTION: [f32; 25] = [0.0; 25];

/// The backbone's environment with the robot lifted 3 m above the ground at rest: in flight,
/// no contact acts, so only the disturbance changes the horizontal momentum.
fn flight_env(mode: DisturbanceMode, pulse_duration: f64) -> LocoEnv {
    let mut cfg = SimConfig::default();
    cfg.env.noise.enabled = false;
    cfg.env.disturbance.enabled = false;
    cfg.env.friction_range = None;
    cfg.env.random_initial_time = false;
    cfg.env.disturbance.mode = mode;
    cfg.env.disturbance.pulse_duration = pulse_duration;
    let mut env = LocoEnv::new(&model(), &cfg, 0, 5);
    env.reset(&ResetOptions {
        command: Some(Command {
            vx: 0.0,
            vy: 0.0,
            yaw_rate: 0.0,
        }),
        disturbance: None,
        theta0: Some(0.0),
    });
    let s = env.plant().sim.state();
    let lifted = Vector3::new(s.pos_w.x, s.pos_w.y, 3.0);
    env.plant_mut().sim.reset(&lifted, &s.quat_wb, &s.q);
    env
}

fn step(env: &mut LocoEnv, out: &mut StepOutput) {
    env.step(&ACTION, 0, out);
    assert!(
        !out.terminated && !out.truncated,
        "the flight ended early: {:?}",
        out.fall_reason
    );
}

#[test]
fn force_pulses_of_every_duration_deliver_the_matched_impulse() {
    let dv_b = Vector3::new(0.6, 1.5, 0.0);
    for (duration, settle_steps) in [0.01, 0.05, 0.1, 0.2, 0.5]
        .into_iter()
        .flat_map(|d| (1..=4).map(move |k| (d, k)))
    {
        let mut env = flight_env(DisturbanceMode::ForcePulse, duration);
        let mut out = StepOutput::default();
        let mass = env.plant().sim.model().total_mass();
        // onsets at several clock values (the accumulated clock rounds differently at each;
        // a pulse timed by the clock alone lasts one tick too long at some of them)
        for _ in 0..settle_steps {
            step(&mut env, &mut out);
        }
        let onset = env.time() + 0.002 * settle_steps as f64;
        env.set_disturbance(Some(ScheduledDisturbance {
            time: onset,
            dv_b,
            at_gait_cycles: None,
        }));
        let v0 = env.plant_mut().sim.com_velocity_w();
        let quat = env.plant().sim.state().quat_wb;
        while env.time() < onset + duration + 0.03 {
            step(&mut env, &mut out);
        }
        let v1 = env.plant_mut().sim.com_velocity_w();
        let dp_xy = ((v1 - v0) * mass).xy();
        let want_xy = ((quat * dv_b) * mass).xy();
        let err = (dp_xy - want_xy).norm() / want_xy.norm();
        assert!(
            err < 0.02,
            "{duration} s pulse: horizontal impulse {dp_xy:?} N·s, requested {want_xy:?} N·s ({:.2} % off)",
            100.0 * err
        );
    }
}

#[test]
fn pulse_ticks_round_the_duration_to_whole_ticks() {
    let mut d = locoref_env::config::DisturbanceConfig::default();
    for (duration, ticks) in [(0.01, 5), (0.05, 25), (0.2, 100), (0.5, 250), (0.0001, 1)] {
        d.pulse_duration = duration;
        assert_eq!(d.pulse_ticks(0.002), ticks, "{duration} s");
    }
}

#[test]
fn an_angular_jump_changes_the_body_frame_angular_velocity_by_the_request() {
    for dw_b in [
        Vector3::new(4.0, 0.0, 0.0),
        Vector3::new(0.0, -6.0, 0.0),
        Vector3::new(0.0, 0.0, 8.0),
    ] {
        // twins: the same flight, one kicked; they differ by the kick (and the controller's
        // response within one 2 ms tick)
        let mut kicked = flight_env(DisturbanceMode::AngularJump, 0.2);
        let mut out = StepOutput::default();
        step(&mut kicked, &mut out);
        let mut twin = kicked.clone();
        let onset = kicked.time() + 0.004;
        kicked.set_disturbance(Some(ScheduledDisturbance {
            time: onset,
            dv_b: dw_b,
            at_gait_cycles: None,
        }));
        let after_onset = |env: &mut LocoEnv| {
            let mut w = None;
            env.step_observed(&ACTION, 0, &mut StepOutput::default(), |p, t| {
                if w.is_none() && t > onset + 1e-9 {
                    w = Some((p.sim.state().omega_b, p.sim.state().vel_w));
                }
            });
            w.expect("the onset tick ran")
        };
        let (w_k, v_k) = after_onset(&mut kicked);
        let (w_t, v_t) = after_onset(&mut twin);
        assert_eq!(
            kicked.disturbed_at().map(|t| (t - onset).abs() < 1e-9),
            Some(true)
        );
        let err = (w_k - w_t - dw_b).norm() / dw_b.norm();
        assert!(
            err < 0.02,
            "Δω_b {dw_b:?}: measured {:?} ({:.2} % off)",
            w_k - w_t,
            100.0 * err
        );
        // a kick adds no base linear velocity of its own
        assert!((v_k - v_t).norm() < 0.05, "{:?}", v_k - v_t);
    }
}
