//! Sim-to-sim: the deployable stack drives a separate MuJoCo world in which only the sensor
//! readings (IMU, encoders) and the joint commands cross the boundary; it trots and survives
//! the demo's pushes, with and without the learned supervisor.

use locoref_control::types::SensorReadings;
use locoref_control::Command;
use locoref_deploy::{DeployStack, JointCommand, StepStatus};
use locoref_env::episode::Plant;
use locoref_env::SimConfig;
use locoref_model::{Go2Model, Go2Sim};
use locoref_rl::{Checkpoint, Policy};
use locoref_test_support::model;
use nalgebra::Vector3;
use rand::SeedableRng;

fn shipped_policy() -> Policy {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/policies/proposed-s0.safetensors"
    );
    let ck = Checkpoint::load(std::path::Path::new(path)).unwrap();
    Policy::from_checkpoint(&ck, 1).unwrap()
}

/// A world: the Go2 at a randomized standing start (the environment's initial states), its
/// sensors on.
fn world(model: &Go2Model, cfg: &SimConfig, seed: u64) -> Go2Sim {
    let mut plant = Plant::new(model, cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    plant.reset_random(cfg, &mut rng, 0.0);
    let mut sim = plant.sim;
    sim.enable_sensors().unwrap();
    sim
}

/// Runs `seconds`; a push Δv_b at `push.0` s. Returns (fell, mean body-frame forward speed
/// over [2 s, end)).
fn drive(
    stack: &mut DeployStack,
    sim: &mut Go2Sim,
    cmd: &Command,
    seconds: f64,
    push: Option<(f64, Vector3<f64>)>,
) -> (bool, f64) {
    let dt = 0.002;
    let mut readings = SensorReadings::default();
    let (mut speed, mut n) = (0.0, 0);
    for k in 0..(seconds / dt).round() as usize {
        let t = k as f64 * dt;
        if let Some((at, dv)) = push {
            if (t - at).abs() < 0.5 * dt {
                sim.apply_velocity_change_b(&dv);
            }
        }
        assert!(sim.read_sensors(&mut readings));
        let command: JointCommand = *stack.step(&readings, cmd);
        assert_eq!(stack.status(), StepStatus::Controlled);
        // the motors close their PD loop on their own encoders
        let s = sim.state();
        sim.set_torques(&command.torques(&s.q, &s.qd));
        sim.step();
        let s = sim.state();
        let rpy = s.rpy();
        if s.pos_w.z < 0.15 || rpy.x.abs() > 0.8 || rpy.y.abs() > 1.0 {
            return (true, f64::NAN);
        }
        if t >= 2.0 {
            speed += (s.quat_wb.inverse() * s.vel_w).x;
            n += 1;
        }
    }
    (false, speed / n as f64)
}

fn trot_and_pushes(policy: Option<Policy>) {
    let model = model();
    let cfg = SimConfig::default();
    let cmd = Command {
        vx: 0.8,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let mut stack = DeployStack::new(&model, &cfg, policy).unwrap();
    let mut sim = world(&model, &cfg, 1);
    let (fell, speed) = drive(&mut stack, &mut sim, &cmd, 20.0, None);
    assert!(!fell, "fell while trotting");
    assert!((speed - 0.8).abs() < 0.1, "mean forward speed {speed}");
    // the demo's six pushes, 0.5 m/s, after three gait cycles (1.2 s), one episode each
    for (i, dv) in [
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
    ]
    .into_iter()
    .enumerate()
    {
        let mut sim = world(&model, &cfg, 10 + i as u64);
        stack.reset();
        let (fell, _) = drive(&mut stack, &mut sim, &cmd, 5.0, Some((1.2, 0.5 * dv)));
        assert!(!fell, "fell after the 0.5 m/s push {dv:?}");
    }
}

#[test]
fn the_backbone_from_sensors_trots_and_survives_the_demo_pushes() {
    trot_and_pushes(None);
}

#[test]
fn the_shipped_policy_from_sensors_trots_and_survives_the_demo_pushes() {
    trot_and_pushes(Some(shipped_policy()));
}

#[test]
fn bad_readings_give_the_damping_command_and_the_stack_carries_on() {
    let model = model();
    let cfg = SimConfig::default();
    let mut stack = DeployStack::new(&model, &cfg, Some(shipped_policy())).unwrap();
    let sim = world(&model, &cfg, 3);
    let cmd = Command {
        vx: 0.5,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let mut r = SensorReadings::default();
    sim.read_sensors(&mut r);
    stack.step(&r, &cmd);
    let mut bad = r;
    bad.qd[4] = f64::NAN;
    assert_eq!(
        *stack.step(&bad, &cmd),
        JointCommand::damping(locoref_deploy::SAFE_DAMPING)
    );
    assert_eq!(stack.status(), StepStatus::RejectedReadings);
    let nan_cmd = Command {
        vx: f64::NAN,
        ..cmd
    };
    stack.step(&r, &nan_cmd);
    assert_eq!(stack.rejected_steps(), 2);
    let c = *stack.step(&r, &cmd);
    assert_eq!(stack.status(), StepStatus::Controlled);
    assert!(c.tau_ff.iter().chain(&c.q_des).all(|v| v.is_finite()));
    // a joint-space configuration is refused with a reason
    let joint = SimConfig::jointspace_recipe();
    let e = DeployStack::new(&model, &joint, None).err().unwrap();
    assert!(e.contains("structured"), "{e}");
}
