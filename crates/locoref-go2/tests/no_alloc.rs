//! The controller side of a tick allocates nothing after warm-up: validating a LowState,
//! the state machine walking with the deployable stack (policy included), filling and sealing
//! the LowCmd and encoding its CDR payload into a reused buffer. (The DDS library's own send
//! and receive are outside this.)

use locoref_control::types::SensorReadings;
use locoref_deploy::DeployStack;
use locoref_env::SimConfig;
use locoref_go2::crc::Crc;
use locoref_go2::joints::motor_of;
use locoref_go2::machine::{fill_lowcmd, Arrival, Machine, Mode, Reading, Request, Validator};
use locoref_go2::msg::{LowCmd, LowState};
use locoref_go2::{Go2Config, Message};
use locoref_test_support::alloc::thread_allocations;

locoref_test_support::counting_allocator!();

#[test]
fn a_walking_tick_from_lowstate_to_lowcmd_bytes_does_not_allocate() {
    let model = locoref_test_support::model();
    let cfg = SimConfig::default();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/policies/proposed-s0.safetensors"
    );
    let ck = locoref_rl::Checkpoint::load(std::path::Path::new(path)).unwrap();
    let policy = locoref_rl::Policy::from_checkpoint(&ck, 1).unwrap();
    let stack = DeployStack::new(&model, &cfg, Some(policy)).unwrap();
    let go2 = Go2Config::default();
    let mut m = Machine::new(&go2, stack, model.joint_range).unwrap();
    // a MuJoCo world standing; the motors close their PD loop on its encoders
    let mut sim = locoref_model::Go2Sim::new(&model);
    sim.enable_sensors().unwrap();
    let stance = *m.stance();
    sim.reset(
        &nalgebra::Vector3::new(0.0, 0.0, 0.33),
        &nalgebra::UnitQuaternion::identity(),
        &stance,
    );
    // the foot sensors calibrated: their forces reach the estimator
    let feet = locoref_go2::FootForceConfig {
        scale: [0.5; 4],
        offset: [10.0; 4],
    };
    let (mut v, mut crc) = (Validator::new(&feet), Crc::default());
    let (mut state, mut cmd, mut reading) =
        (LowState::default(), LowCmd::initial(), Reading::default());
    let mut sensors = SensorReadings::default();
    let mut body = Vec::new();
    let mut tick = 0u32;
    let mut t = 0.0;
    let mut run = |n: usize, request: Option<Request>, m: &mut Machine<DeployStack>| {
        for k in 0..n {
            sim.read_sensors(&mut sensors);
            let q = sensors.imu_quat_wb.quaternion();
            state.imu_state.quaternion = [q.w as f32, q.i as f32, q.j as f32, q.k as f32];
            state.imu_state.gyroscope = sensors.gyro_b.map(|x| x as f32).into();
            state.imu_state.accelerometer = sensors.accel_b.map(|x| x as f32).into();
            for j in 0..12 {
                state.motor_state[motor_of(j)].q = sensors.q[j] as f32;
                state.motor_state[motor_of(j)].dq = sensors.qd[j] as f32;
            }
            state.foot_force = [90, 95, 80, 85];
            tick += 1;
            state.tick = tick;
            state.crc = crc.of(&state);
            v.check(&state, &mut reading).unwrap();
            let out = *m
                .tick(
                    t,
                    Arrival::Valid(&reading),
                    if k == 0 { request } else { None },
                )
                .unwrap();
            fill_lowcmd(&out, &mut cmd, &mut crc);
            cmd.encode_cdr_body(&mut body);
            let s = sim.state();
            sim.set_torques(&out.torques(&s.q, &s.qd));
            sim.step();
            t += go2.period;
        }
    };
    run(5, Some(Request::Stand), &mut m);
    run(1100, None, &mut m);
    assert_eq!(m.mode(), Mode::Stand);
    run(400, Some(Request::Walk), &mut m); // warm up through stance and swing of every leg
    assert_eq!(m.mode(), Mode::Walk);
    let before = thread_allocations();
    run(500, None, &mut m);
    let n = thread_allocations() - before;
    assert_eq!(n, 0, "{n} allocations in 500 ticks");
    assert_eq!(m.mode(), Mode::Walk, "still walking ({:?})", m.cause());
}
