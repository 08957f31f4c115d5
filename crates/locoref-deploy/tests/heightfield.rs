//! Issue 44, item 1: on a flat heightfield the robot walks as on the plane. The deployable
//! stack (estimator from the IMU and encoders, backbone with or without the shipped policy)
//! drives the Go2 at 0.8 m/s on the floor plane and on a heightfield with 0.1 mm of relief;
//! the tracked speed agrees within 0.05 m/s and the trunk height within 1 cm.

use locoref_control::types::SensorReadings;
use locoref_control::Command;
use locoref_deploy::{DeployStack, JointCommand, StepStatus};
use locoref_env::episode::Plant;
use locoref_env::SimConfig;
use locoref_model::{Go2Model, Go2Sim, Heightfield};
use locoref_rl::{Checkpoint, Policy};
use locoref_test_support::model;
use rand::SeedableRng;

fn shipped_policy() -> Policy {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/policies/proposed-s0.safetensors"
    );
    let ck = Checkpoint::load(std::path::Path::new(path)).unwrap();
    Policy::from_checkpoint(&ck, 1).unwrap()
}

/// 12 m × 12 m around the start, 5 cm cells, heights in [0, 0.1 mm] (a fixed pseudo-random
/// pattern): "almost flat", the case.
fn nearly_flat() -> Heightfield {
    let (half, cell) = (6.0, 0.05);
    let n = (2.0 * half / cell) as usize + 1;
    let mut hf = Heightfield::flat(n, n, half, half);
    let mut x: u64 = 0x2545F4914F6CDD1D;
    for h in hf.heights.iter_mut() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        *h = 1e-4 * (x % 1001) as f64 / 1000.0;
    }
    hf
}

/// Drives 6 s at 0.8 m/s from the environment's seeded standing start; returns the mean
/// body-frame forward speed and mean trunk height over [2 s, 6 s), or panics on a fall.
fn walk(model: &Go2Model, policy: Option<Policy>) -> (f64, f64) {
    let cfg = SimConfig::default();
    let mut plant = Plant::new(model, &cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    plant.reset_random(&cfg, &mut rng, 0.0);
    let mut sim: Go2Sim = plant.sim;
    sim.enable_sensors().unwrap();
    let mut stack = DeployStack::new(model, &cfg, policy).unwrap();
    let cmd = Command {
        vx: 0.8,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let dt = model.timestep();
    let mut readings = SensorReadings::default();
    let (mut speed, mut height, mut n) = (0.0, 0.0, 0);
    for k in 0..(6.0 / dt).round() as usize {
        assert!(sim.read_sensors(&mut readings));
        let command: JointCommand = *stack.step(&readings, &cmd);
        assert_eq!(stack.status(), StepStatus::Controlled);
        let s = sim.state();
        sim.set_torques(&command.torques(&s.q, &s.qd));
        sim.step();
        let s = sim.state();
        let rpy = s.rpy();
        assert!(
            s.pos_w.z > 0.15 && rpy.x.abs() < 0.8 && rpy.y.abs() < 1.0,
            "fell at {:.2} s",
            k as f64 * dt
        );
        if k as f64 * dt >= 2.0 {
            speed += (s.quat_wb.inverse() * s.vel_w).x;
            height += s.pos_w.z;
            n += 1;
        }
    }
    (speed / n as f64, height / n as f64)
}

fn plane_and_heightfield_agree(policy: impl Fn() -> Option<Policy>) {
    let plane = model();
    let hfield = Go2Model::load_heightfield(&nearly_flat()).unwrap();
    assert!(hfield.floor_is_heightfield() && !plane.floor_is_heightfield());
    let (v_p, z_p) = walk(&plane, policy());
    let (v_h, z_h) = walk(&hfield, policy());
    eprintln!("plane {v_p:.4} m/s at {z_p:.4} m; heightfield {v_h:.4} m/s at {z_h:.4} m");
    assert!((v_p - 0.8).abs() < 0.1, "plane: {v_p} m/s");
    assert!(
        (v_h - v_p).abs() < 0.05,
        "heightfield {v_h} m/s vs plane {v_p} m/s"
    );
    assert!(
        (z_h - z_p).abs() < 0.01,
        "heightfield trunk at {z_h} m vs plane {z_p} m"
    );
}

#[test]
fn the_backbone_walks_on_a_flat_heightfield_as_on_the_plane() {
    plane_and_heightfield_agree(|| None);
}

#[test]
fn the_shipped_policy_walks_on_a_flat_heightfield_as_on_the_plane() {
    plane_and_heightfield_agree(|| Some(shipped_policy()));
}
