//! `[env.domain]` and the extended training pushes, measured in the simulation: a payload is
//! real mass (a force pulse's impulse still gives the requested Δv, on the heavier robot), the
//! domain's draws leave initial states unchanged, the motors deliver their strength's share of
//! the command, and repeated 3-D pushes arrive at the configured intervals.

use locoref_control::Command;
use locoref_env::config::{DisturbanceMode, PushDirections};
use locoref_env::env::{LocoEnv, ResetOptions, ScheduledDisturbance, StepOutput};
use locoref_env::SimConfig;
use locoref_test_support::model;
use nalgebra::Vector3;

const ACTION: [f32; 25] = [0.0; 25];

fn quiet() -> SimConfig {
    let mut cfg = SimConfig::default();
    cfg.env.noise.enabled = false;
    cfg.env.disturbance.enabled = false;
    cfg.env.friction_range = None;
    cfg.env.random_initial_time = false;
    cfg
}

fn standing() -> ResetOptions {
    ResetOptions {
        command: Some(Command::default()),
        disturbance: None,
        theta0: Some(0.0),
    }
}

#[test]
fn a_payload_is_real_mass_and_leaves_the_initial_state_alone() {
    let nominal = LocoEnv::new(&model(), &quiet(), 0, 8);
    let mut cfg = quiet();
    cfg.env.domain.added_mass = [5.0, 5.0];
    cfg.env.domain.payload_offset_b = [[0.05, 0.05], [0.0, 0.0], [0.02, 0.02]];
    cfg.env.disturbance.mode = DisturbanceMode::ForcePulse;
    cfg.env.disturbance.pulse_duration = 0.05;
    let mut env = LocoEnv::new(&model(), &cfg, 0, 8);
    // the same initial pose: the domain draws from its own stream
    assert_eq!(
        nominal.plant().sim.state().q,
        env.plant().sim.state().q,
        "initial joints"
    );
    assert!((env.plant().sim.trunk_mass() - nominal.plant().sim.trunk_mass() - 5.0).abs() < 1e-9);
    // in flight, a force pulse sized for Δv on the heavier robot gives exactly Δv: MuJoCo
    // integrates the payload's mass and the environment sizes the force with it
    env.reset(&standing());
    let s = env.plant().sim.state();
    let lifted = Vector3::new(s.pos_w.x, s.pos_w.y, 3.0);
    env.plant_mut().sim.reset(&lifted, &s.quat_wb, &s.q);
    let dv_b = Vector3::new(1.0, 0.5, 0.0);
    env.set_disturbance(Some(ScheduledDisturbance {
        time: env.time() + 0.02,
        dv_b,
        at_gait_cycles: None,
    }));
    let mut out = StepOutput::default();
    let v0 = env.plant_mut().sim.com_velocity_w();
    let q0 = env.plant().sim.state().quat_wb;
    for _ in 0..10 {
        env.step(&ACTION, 0, &mut out);
    }
    // 0.1 s of flight: gravity adds g·t downward; horizontally the momentum change is the
    // pulse's alone (internal forces cancel)
    let com_v = env.plant_mut().sim.com_velocity_w();
    let want = v0 + q0 * dv_b;
    assert!(
        (com_v.xy() - want.xy()).norm() < 0.02,
        "com velocity {com_v} want {want}"
    );
}

#[test]
fn weak_motors_deliver_their_share_of_the_command() {
    let mut cfg = quiet();
    cfg.env.domain.motor_strength = [0.5, 0.5];
    let mut env = LocoEnv::new(&model(), &cfg, 0, 2);
    env.reset(&standing());
    let mut out = StepOutput::default();
    env.step(&ACTION, 0, &mut out);
    let cmd = env.plant().backbone().wbic_output().tau;
    let applied = env.applied_torques();
    for j in 0..12 {
        assert!(
            (applied[j] - 0.5 * cmd[j]).abs() < 1e-9,
            "joint {j}: {} vs {}",
            applied[j],
            cmd[j]
        );
    }
    assert!(cmd.iter().any(|t| t.abs() > 1.0), "{cmd:?}");
}

#[test]
fn repeated_pushes_from_any_direction_arrive_at_the_drawn_intervals() {
    let mut cfg = quiet();
    cfg.env.disturbance.enabled = true;
    cfg.env.disturbance.skip_probability = 0.0;
    cfg.env.disturbance.interval_range = [0.5, 0.5];
    cfg.env.disturbance.directions = PushDirections::Sphere;
    cfg.env.disturbance.ceilings = vec![0.4];
    cfg.env.disturbance.switch_transitions = vec![];
    cfg.env.validate().unwrap();
    let mut env = LocoEnv::new(&model(), &cfg, 0, 6);
    env.reset(&ResetOptions {
        command: Some(Command::default()),
        disturbance: None,
        theta0: Some(0.0),
    });
    let mut out = StepOutput::default();
    let mut pushes = Vec::new();
    for _ in 0..300 {
        env.step(&ACTION, 0, &mut out);
        assert!(!out.terminated, "{:?}", out.fall_reason);
        if let Some(dv) = out.disturbance_dv_b {
            pushes.push((
                env.time(),
                Vector3::new(dv[0] as f64, dv[1] as f64, dv[2] as f64),
            ));
        }
    }
    // 3 s at one push per 0.5 s (the sixth lands after the last step)
    assert_eq!(pushes.len(), 5, "{pushes:?}");
    for w in pushes.windows(2) {
        assert!((w[1].0 - w[0].0 - 0.5).abs() < 0.011, "{pushes:?}");
    }
    // not along the axes: at least one push has three non-zero components
    assert!(
        pushes
            .iter()
            .any(|(_, v)| v.iter().all(|c| c.abs() > 1e-6) && v.norm() <= 0.4 + 1e-6),
        "{pushes:?}"
    );
}

#[test]
fn an_evaluation_push_repeats_after_its_delay_on_the_configured_side() {
    for sign in [1.0, -1.0] {
        let mut cfg = quiet();
        cfg.env.disturbance.repeat_after = 0.8;
        cfg.env.disturbance.repeat_sign = sign;
        cfg.env.validate().unwrap();
        cfg.env = cfg.env.for_evaluation();
        let mut env = LocoEnv::new(&model(), &cfg, 0, 4);
        let dv_b = Vector3::new(0.0, 0.5, 0.0);
        env.reset(&ResetOptions {
            command: Some(Command::default()),
            disturbance: Some(ScheduledDisturbance {
                time: 1.0,
                dv_b,
                at_gait_cycles: None,
            }),
            theta0: Some(0.0),
        });
        let mut out = StepOutput::default();
        let mut pushes = Vec::new();
        for _ in 0..300 {
            env.step(&ACTION, 0, &mut out);
            assert!(!out.terminated, "{:?}", out.fall_reason);
            if let Some(dv) = out.disturbance_dv_b {
                pushes.push((env.time(), dv[1] as f64));
            }
        }
        assert_eq!(pushes.len(), 2, "{pushes:?}");
        assert!(
            (pushes[1].0 - pushes[0].0 - 0.8).abs() < 0.011,
            "{pushes:?}"
        );
        assert_eq!(pushes[0].1, 0.5);
        assert_eq!(pushes[1].1, 0.5 * sign);
        // the survival window counts from the first push
        assert!((env.disturbed_at().unwrap() - pushes[0].0).abs() < 0.011);
    }
}

#[test]
fn the_keys_written_only_when_on_take_an_override_and_stay_unwritten_off() {
    let base = SimConfig::default();
    let text = toml::to_string(&base).unwrap();
    assert!(!text.contains("axes_probability") && !text.contains("airborne_"));
    let c = base
        .with_overrides(&[
            "env.disturbance.directions=\"sphere\"".into(),
            "env.disturbance.axes_probability=0.5".into(),
            "env.estimator.contact_force_threshold=30.0".into(),
            "env.estimator.airborne_schedule_trust=true".into(),
            "env.estimator.airborne_vertical_only=true".into(),
        ])
        .unwrap();
    assert_eq!(c.env.disturbance.directions, PushDirections::Sphere);
    assert_eq!(c.env.disturbance.axes_probability, 0.5);
    assert!(c.env.estimator.airborne_schedule_trust && c.env.estimator.airborne_vertical_only);
    // without a force threshold the airborne rule has nothing to read: refused, named
    let e = base
        .with_overrides(&["env.estimator.airborne_schedule_trust=true".into()])
        .unwrap_err();
    assert!(e.contains("airborne_schedule_trust"), "{e}");
}
