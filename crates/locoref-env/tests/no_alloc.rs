//! The 500 Hz hot path (state read, dynamics snapshot, controller tick, torques, mj_step)
//! performs no heap allocation after construction.

use locoref_control::{Command, References};
use locoref_env::episode::Plant;
use locoref_env::SimConfig;
use locoref_model::Go2Model;
use locoref_test_support::alloc::thread_allocations;
use rand::SeedableRng;

locoref_test_support::counting_allocator!();

/// Each test counts its own thread's allocations (an env steps on the caller's thread): the
/// process-wide count also saw the test harness's bookkeeping for a test that had just
/// finished, two allocations in about one run of five. They still take turns, so the timing
/// of one does not disturb another's.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn plant_tick_does_not_allocate() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let model = Go2Model::load_default().unwrap();
    let cfg = SimConfig::default();
    let mut plant = Plant::new(&model, &cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    plant.reset_random(&cfg, &mut rng, 0.0);
    let cmd = Command {
        vx: 0.8,
        vy: 0.1,
        yaw_rate: 0.1,
    };
    let refs = References::neutral(125.0, 0.005);
    // Warm up through stance and swing of every leg.
    for _ in 0..400 {
        plant.tick(&cmd, &refs);
    }
    let before = thread_allocations();
    for _ in 0..1000 {
        plant.tick(&cmd, &refs);
    }
    let after = thread_allocations();
    assert_eq!(
        after - before,
        0,
        "{} allocations in 1000 ticks",
        after - before
    );
    assert!(plant.fall_reason(&cfg).is_none());
}

#[test]
fn joint_space_env_step_does_not_allocate() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use locoref_env::env::{LocoEnv, StepOutput};
    let model = Go2Model::load_default().unwrap();
    let mut cfg = SimConfig::jointspace_recipe();
    cfg.env.random_initial_time = false;
    cfg.env.joint.push_interval = 0.1; // pushes and command resampling on the measured path
    cfg.env.joint.commands.resampling_time = 0.2;
    let mut env = LocoEnv::new(&model, &cfg, 0, 3);
    let mut out = StepOutput::for_driver(cfg.env.driver);
    let action: Vec<f32> = (0..12).map(|j| (j as f32 - 6.0) * 0.05).collect();
    for _ in 0..20 {
        env.step(&action, 0, &mut out);
    }
    let before = thread_allocations();
    let mut resets = 0;
    for _ in 0..200 {
        env.step(&action, 0, &mut out);
        resets += usize::from(out.terminated || out.truncated);
    }
    let after = thread_allocations();
    assert_eq!(
        after - before,
        0,
        "{} allocations in 200 steps ({resets} resets)",
        after - before
    );
}

#[test]
fn structured_env_step_does_not_allocate() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use locoref_env::env::LocoEnv;
    let model = Go2Model::load_default().unwrap();
    let mut cfg = SimConfig::default();
    cfg.env.random_initial_time = false;
    cfg.env.time_limit = 0.5; // resets on the measured path
    cfg.env.disturbance.interval = 0.1; // training disturbances on the measured path
    assert!(cfg.env.noise.enabled && cfg.env.disturbance.enabled);
    let mut env = LocoEnv::new(&model, &cfg, 0, 3);
    let action: Vec<f32> = (0..25).map(|i| (i as f32 - 12.0) * 0.02).collect();
    let (allocs, resets, pushes) = measured_steps(&mut env, &action, 10_000_000, 20, 200);
    assert!(
        resets >= 2 && pushes >= 2,
        "{resets} resets, {pushes} pushes"
    );
    assert_eq!(
        allocs, 0,
        "{allocs} allocations in 200 steps ({resets} resets)"
    );
}

#[test]
fn env_step_on_terrain_does_not_allocate() {
    // the ground is generated anew at every reset (inside the step that ends an episode)
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use locoref_env::env::LocoEnv;
    use locoref_env::terrain::TerrainKind;
    let model = Go2Model::load_default().unwrap();
    // a mix draws its kind, difficulty and direction at each reset (curriculum level past
    // the first stage)
    for kind in [
        TerrainKind::Rough,
        TerrainKind::Slope,
        TerrainKind::Steps,
        TerrainKind::Mix,
    ] {
        let mut cfg = SimConfig::default();
        cfg.terrain.kind = kind;
        cfg.terrain.mix.levels = vec![0.0, 1.0];
        cfg.terrain.mix.switch_transitions = vec![100];
        cfg.terrain.length = 8.0;
        cfg.terrain.back = 2.0;
        cfg.terrain.width = 3.0;
        cfg.env.random_initial_time = false;
        cfg.env.time_limit = 0.5; // resets on the measured path
        let mut env = LocoEnv::new(&model, &cfg, 0, 3);
        assert!(env.plant().sim.floor_heightfield().is_some());
        let action: Vec<f32> = (0..25).map(|i| (i as f32 - 12.0) * 0.02).collect();
        let (allocs, resets, _) = measured_steps(&mut env, &action, 1_000, 20, 200);
        assert!(resets >= 2, "{kind:?}: {resets} resets");
        assert_eq!(
            allocs, 0,
            "{kind:?}: {allocs} allocations in 200 steps ({resets} resets)"
        );
    }
}

#[test]
fn estimated_state_env_step_does_not_allocate() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use locoref_env::config::StateSource;
    use locoref_env::env::LocoEnv;
    let model = Go2Model::load_default().unwrap();
    let mut cfg = SimConfig::default();
    cfg.env.state = StateSource::Estimated;
    cfg.env.sensors.latency_ticks = 3;
    cfg.env.random_initial_time = false;
    cfg.env.time_limit = 0.5; // resets on the measured path
    let mut env = LocoEnv::new(&model, &cfg, 0, 3);
    let (allocs, resets, _) = measured_steps(&mut env, &[0.0; 25], 0, 20, 200);
    assert!(resets >= 2, "{resets}");
    assert_eq!(
        allocs, 0,
        "{allocs} allocations in 200 steps ({resets} resets)"
    );
}

#[test]
fn mpc_env_step_does_not_allocate() {
    // The MPC+WBIC baseline (`env.driver = "mpc"`, the action ignored), as configured by default
    // and by configs/mpc-faithful.toml (Cheetah-Software's timing, reference and planner), with
    // resets and observation noise on the measured path.
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use locoref_env::config::Driver;
    use locoref_env::env::LocoEnv;
    let model = Go2Model::load_default().unwrap();
    let faithful =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/mpc-faithful.toml");
    for (name, mut cfg) in [
        ("default", SimConfig::default()),
        ("faithful", SimConfig::load(&faithful).unwrap()),
    ] {
        cfg.env.driver = Driver::Mpc;
        cfg.env.random_initial_time = false;
        cfg.env.disturbance.enabled = false;
        cfg.env.time_limit = 0.5; // resets on the measured path
        let mut env = LocoEnv::new(&model, &cfg, 0, 3);
        let (allocs, resets, _) = measured_steps(&mut env, &[0.0; 25], 0, 20, 200);
        assert!(resets >= 2, "{name}: {resets}");
        assert_eq!(
            allocs, 0,
            "{name}: {allocs} allocations in 200 steps ({resets} resets)"
        );
    }
}

/// Steps `env` `warm` times, then `steps` times while counting heap allocations: (allocations,
/// episode ends, pushes) of the measured steps.
fn measured_steps(
    env: &mut locoref_env::env::LocoEnv,
    action: &[f32],
    transitions: u64,
    warm: usize,
    steps: usize,
) -> (u64, usize, usize) {
    let mut out = locoref_env::env::StepOutput::for_driver(env.config().env.driver);
    for _ in 0..warm {
        env.step(action, transitions, &mut out);
    }
    let before = thread_allocations();
    let (mut resets, mut pushes) = (0, 0);
    for _ in 0..steps {
        env.step(action, transitions, &mut out);
        resets += usize::from(out.terminated || out.truncated);
        pushes += usize::from(out.disturbance_dv_b.is_some());
    }
    ((thread_allocations() - before) as u64, resets, pushes)
}

#[test]
fn robot_world_env_step_does_not_allocate() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use locoref_env::env::LocoEnv;
    let model = Go2Model::load_default().unwrap();
    // configs/robot.toml: estimator with foot force sensors and the impact test, a payload,
    // latency, motors and gains per episode, 3-D pushes of three kinds 0.5-2.7 s apart
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robot.toml");
    let mut cfg = SimConfig::load(&path).unwrap();
    cfg.env.random_initial_time = false;
    cfg.env.time_limit = 1.5; // resets (new payloads) and pushes on the measured path
    let mut env = LocoEnv::new(&model, &cfg, 0, 3);
    let (allocs, resets, pushes) = measured_steps(&mut env, &[0.0; 25], 0, 20, 400);
    assert!(
        resets >= 2 && pushes >= 2,
        "{resets} resets, {pushes} pushes"
    );
    assert_eq!(
        allocs, 0,
        "{allocs} allocations in 400 steps ({resets} resets, {pushes} pushes)"
    );
}
