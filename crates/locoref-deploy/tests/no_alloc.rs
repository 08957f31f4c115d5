//! The deployable stack's 500 Hz step performs no heap allocation after construction.

use locoref_control::types::SensorReadings;
use locoref_control::Command;
use locoref_deploy::DeployStack;
use locoref_env::SimConfig;
use locoref_test_support::alloc::thread_allocations;

locoref_test_support::counting_allocator!();

#[test]
fn a_step_with_the_policy_does_not_allocate() {
    let model = locoref_test_support::model();
    let cfg = SimConfig::default();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/policies/proposed-s0.safetensors"
    );
    let ck = locoref_rl::Checkpoint::load(std::path::Path::new(path)).unwrap();
    let policy = locoref_rl::Policy::from_checkpoint(&ck, 1).unwrap();
    let mut stack = DeployStack::new(&model, &cfg, Some(policy)).unwrap();
    let mut sim = locoref_model::Go2Sim::new(&model);
    sim.enable_sensors().unwrap();
    let (hip, knee) = locoref_model::constants::nominal_leg_angles(0.32);
    let q = [
        0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee,
    ];
    sim.reset(
        &nalgebra::Vector3::new(0.0, 0.0, 0.345),
        &nalgebra::UnitQuaternion::identity(),
        &q,
    );
    let cmd = Command {
        vx: 0.8,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let mut r = SensorReadings::default();
    let mut run = |sim: &mut locoref_model::Go2Sim, stack: &mut DeployStack, n: usize| {
        for _ in 0..n {
            sim.read_sensors(&mut r);
            let c = *stack.step(&r, &cmd);
            let s = sim.state();
            sim.set_torques(&c.torques(&s.q, &s.qd));
            sim.step();
        }
    };
    run(&mut sim, &mut stack, 400); // warm up through stance and swing of every leg
    let before = thread_allocations();
    run(&mut sim, &mut stack, 1000);
    let n = thread_allocations() - before;
    assert_eq!(n, 0, "{n} allocations in 1000 ticks");
    assert!(sim.state().pos_w.z > 0.2);
}
