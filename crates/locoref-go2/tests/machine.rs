//! The state machine on scripted readings, without DDS: nothing is sent before the first
//! valid reading, stand-up interpolates from the measured pose, the walker is restarted and
//! driven by the sticks, every guard and the watchdog damp by themselves, rejected readings
//! never reach the walker, targets are clamped, and Ctrl-C leaves damping.

use locoref_control::types::SensorReadings;
use locoref_control::Command;
use locoref_deploy::JointCommand;
use locoref_go2::config::FootForceConfig;
use locoref_go2::crc::Crc;
use locoref_go2::joystick::{Button, Remote};
use locoref_go2::machine::{is_damping, Arrival, Cause, Machine, Mode, Reading, Reject};
use locoref_go2::machine::{Request, Validator, Walker};
use locoref_go2::msg::LowState;
use locoref_go2::Go2Config;
use nalgebra::UnitQuaternion;

/// A walker that records what it is given and returns a fixed command.
#[derive(Default)]
struct Fake {
    restarts: u32,
    steps: u32,
    last_cmd: Command,
    height: f64,
    out: JointCommand,
}

impl Walker for Fake {
    fn restart(&mut self) {
        self.restarts += 1;
    }
    fn step(&mut self, s: &SensorReadings, c: &Command, out: &mut JointCommand) -> bool {
        assert!(s.is_finite(), "the walker got non-finite readings");
        self.steps += 1;
        self.last_cmd = *c;
        *out = self.out;
        true
    }
    fn estimate(&self) -> ([f64; 3], [f64; 3]) {
        ([0.0, 0.0, self.height], [0.0; 3])
    }
}

fn ranges() -> [[f64; 2]; 12] {
    locoref_test_support::model().joint_range
}

fn fake() -> Fake {
    Fake {
        height: 0.3,
        out: JointCommand {
            tau_ff: [1.0; 12],
            kp: [20.0; 12],
            kd: [0.5; 12],
            ..JointCommand::default()
        },
        ..Fake::default()
    }
}

fn machine() -> Machine<Fake> {
    Machine::new(&Go2Config::default(), fake(), ranges()).unwrap()
}

fn reading(q: [f64; 12], remote: Remote) -> Reading {
    Reading {
        sensors: SensorReadings {
            q,
            ..SensorReadings::default()
        },
        tick: 0,
        remote,
        tau_est: [0.0; 12],
        foot_raw: [0.0; 4],
    }
}

fn lying() -> [f64; 12] {
    std::array::from_fn(|j| Go2Config::default().lie_pose[j % 3])
}

const DT: f64 = 0.002;

/// Ticks from `t` for `n` periods with the same reading; returns the time after.
fn run(m: &mut Machine<Fake>, t: f64, n: usize, r: &Reading) -> f64 {
    let mut t = t;
    for _ in 0..n {
        m.tick(t, Arrival::Valid(r), None);
        t += DT;
    }
    t
}

/// A machine standing at t (returned).
fn standing(m: &mut Machine<Fake>) -> (f64, Reading) {
    let mut r = reading(lying(), Remote::default());
    m.tick(0.0, Arrival::Valid(&r), Some(Request::Stand));
    let t = run(m, DT, 1001, &r);
    assert_eq!(m.mode(), Mode::Stand);
    r.sensors.q = *m.stance();
    (run(m, t, 1, &r), r)
}

#[test]
fn nothing_is_sent_before_the_first_valid_reading_then_damping() {
    let mut m = machine();
    assert!(m.tick(0.0, Arrival::Nothing, None).is_none());
    assert!(m
        .tick(
            0.002,
            Arrival::Rejected(Reject::BadCrc),
            Some(Request::Stand)
        )
        .is_none());
    assert_eq!(m.mode(), Mode::WaitForState);
    let r = reading(lying(), Remote::default());
    let out = *m.tick(0.004, Arrival::Valid(&r), None).unwrap();
    assert_eq!(m.mode(), Mode::Passive);
    assert!(is_damping(&out));
    assert_eq!(out.kd, [Go2Config::default().damping_kd; 12]);
}

#[test]
fn stand_up_interpolates_from_the_measured_pose_to_the_stance_in_the_set_time() {
    let mut m = machine();
    let cfg = Go2Config::default();
    let r = reading(lying(), Remote::default());
    m.tick(0.0, Arrival::Valid(&r), Some(Request::Stand));
    assert_eq!(m.mode(), Mode::StandUp);
    let half = *m
        .tick(cfg.stand_duration / 2.0, Arrival::Valid(&r), None)
        .unwrap();
    for j in 0..12 {
        let mid = 0.5 * (lying()[j] + m.stance()[j]);
        assert!((half.q_des[j] - mid).abs() < 1e-9, "joint {j}");
        assert_eq!((half.kp[j], half.kd[j]), (cfg.pose_kp, cfg.pose_kd));
        assert_eq!(half.tau_ff[j], 0.0);
    }
    assert_eq!(m.mode(), Mode::StandUp);
    let end = *m
        .tick(cfg.stand_duration, Arrival::Valid(&r), None)
        .unwrap();
    assert_eq!(m.mode(), Mode::Stand);
    assert_eq!(end.q_des, *m.stance());
    // the stance puts the feet under the thighs at the configured height
    let (hip, knee) = locoref_model::constants::nominal_leg_angles(cfg.stand_height);
    assert_eq!(m.stance()[4..6], [hip, knee]);
}

#[test]
fn buttons_walk_with_the_sticks_command_then_damp_and_lie_down() {
    let mut m = machine();
    let (t, mut r) = standing(&mut m);
    let press = |b: Button, ly: f32| Remote {
        buttons: 1 << b as u8,
        ly,
        ..Remote::default()
    };
    r.remote = press(Button::A, 0.4);
    let t = run(&mut m, t, 3, &r); // held for 3 ticks: one press
    assert_eq!(m.mode(), Mode::Walk);
    assert_eq!(
        m.walker().restarts,
        1,
        "the stack starts over from the stood-up robot"
    );
    assert_eq!(m.walker().steps, 3);
    assert!((m.walker().last_cmd.vx - 0.8).abs() < 1e-6);
    // a tick without a reading repeats the command without stepping the walker
    let out = *m.tick(t, Arrival::Nothing, None).unwrap();
    assert_eq!(m.walker().steps, 3);
    assert_eq!(out.tau_ff, [1.0; 12]);
    r.remote = press(Button::B, 0.4);
    let t = run(&mut m, t + DT, 1, &r);
    assert_eq!((m.mode(), m.cause()), (Mode::Passive, Cause::Operator));
    r.remote = press(Button::X, 0.0);
    let t = run(&mut m, t, 1, &r);
    assert_eq!(m.mode(), Mode::LieDown);
    run(&mut m, t, 1001, &r);
    assert_eq!((m.mode(), m.cause()), (Mode::Passive, Cause::Done));
    // walking needs standing first
    m.tick(t + 3.0, Arrival::Valid(&r), Some(Request::Walk));
    assert_eq!(m.mode(), Mode::Passive);
}

#[test]
fn the_watchdog_damps_when_readings_stop_for_the_configured_time() {
    let cfg = Go2Config::default();
    let mut m = machine();
    let (t, r) = standing(&mut m);
    m.tick(t, Arrival::Valid(&r), Some(Request::Walk));
    let last = t;
    // within the watchdog time it walks on; one period after it, it damps
    let n = cfg.watchdog_ticks();
    for k in 1..=n + 1 {
        let now = last + k as f64 * DT;
        let out = *m.tick(now, Arrival::Nothing, None).unwrap();
        if k < n {
            assert_eq!(m.mode(), Mode::Walk, "still walking {} s after", now - last);
        }
        if k == n + 1 {
            assert_eq!((m.mode(), m.cause()), (Mode::Passive, Cause::Watchdog));
            assert!(is_damping(&out));
        }
    }
    // a stand request needs fresh readings
    m.tick(last + 1.0, Arrival::Nothing, Some(Request::Stand));
    assert_eq!(m.mode(), Mode::Passive);
}

#[test]
fn rejected_readings_never_reach_the_walker_and_too_many_damp() {
    let cfg = Go2Config::default();
    let mut m = machine();
    let (t, r) = standing(&mut m);
    m.tick(t, Arrival::Valid(&r), Some(Request::Walk));
    let steps = m.walker().steps;
    let mut now = t;
    for i in 1..cfg.max_rejected_in_row {
        now += DT / 4.0; // faster than the watchdog
        m.tick(now, Arrival::Rejected(Reject::NonFinite), None);
        assert_eq!(m.mode(), Mode::Walk, "after {i} rejected");
    }
    assert_eq!(m.walker().steps, steps);
    m.tick(now + DT / 4.0, Arrival::Rejected(Reject::StaleTick), None);
    assert_eq!((m.mode(), m.cause()), (Mode::Passive, Cause::BadReadings));
}

fn sealed(tick: u32) -> LowState {
    let mut s = LowState::default();
    s.imu_state.quaternion = [1.0, 0.0, 0.0, 0.0];
    s.tick = tick;
    for m in s.motor_state.iter_mut().take(12) {
        m.q = 0.5;
    }
    s.crc = Crc::default().of(&s);
    s
}

#[test]
fn the_validator_refuses_bad_crc_non_finite_and_out_of_order_ticks() {
    let mut v = Validator::default();
    let mut out = Reading::default();
    v.check(&sealed(10), &mut out).unwrap();
    assert_eq!((out.tick, out.sensors.q[0]), (10, 0.5));
    let mut bad = sealed(11);
    bad.crc ^= 1;
    assert_eq!(v.check(&bad, &mut out), Err(Reject::BadCrc));
    assert_eq!(v.check(&sealed(10), &mut out), Err(Reject::StaleTick));
    assert_eq!(v.check(&sealed(9), &mut out), Err(Reject::StaleTick));
    let mut nan = sealed(12);
    nan.motor_state[4].dq = f32::NAN;
    nan.crc = Crc::default().of(&nan);
    assert_eq!(v.check(&nan, &mut out), Err(Reject::NonFinite));
    let mut q = sealed(12);
    q.imu_state.quaternion = [0.0; 4];
    q.crc = Crc::default().of(&q);
    assert_eq!(v.check(&q, &mut out), Err(Reject::NonFinite));
    assert_eq!(out.tick, 10, "a refused reading leaves the last one");
    v.check(&sealed(12), &mut out).unwrap();
    // the tick wraps around
    let mut v = Validator::default();
    v.check(&sealed(u32::MAX), &mut out).unwrap();
    v.check(&sealed(1), &mut out).unwrap();
}

#[test]
fn calibrated_foot_sensors_reach_the_estimator_in_newtons_and_uncalibrated_ones_do_not() {
    let mut s = sealed(10);
    s.foot_force = [120, 20, -5, 400];
    s.crc = Crc::default().of(&s);
    let mut out = Reading::default();
    Validator::default().check(&s, &mut out).unwrap();
    assert_eq!(
        out.sensors.foot_force, None,
        "uncalibrated: the schedule alone"
    );
    assert_eq!(out.foot_raw, [120.0, 20.0, -5.0, 400.0]);
    let cal = FootForceConfig {
        scale: [0.5, 0.5, 0.25, 0.2],
        offset: [20.0, 20.0, 10.0, 0.0],
    };
    Validator::new(&cal).check(&s, &mut out).unwrap();
    // 0.5 (120 - 20); an unloaded foot 0; below its offset clamps to 0; 0.2 x 400
    assert_eq!(out.sensors.foot_force, Some([50.0, 0.0, 0.0, 80.0]));
    // a partial or negative calibration is refused naming the key
    for bad in [
        "scale = [1.0, 0.0, 1.0, 1.0]",
        "scale = [1.0, 1.0, 1.0, -1.0]",
    ] {
        let e = Go2Config::parse(&format!("[go2.foot_force]\n{bad}\n")).unwrap_err();
        assert!(e.contains("go2.foot_force.scale"), "{e}");
    }
    let c = Go2Config::parse(
        "[go2.foot_force]\nscale = [0.5, 0.5, 0.25, 0.2]\noffset = [20.0, 20.0, 10.0, 0.0]\n",
    )
    .unwrap();
    assert_eq!(c.foot_force, cal);
}

#[test]
fn tilt_joint_limit_height_and_torque_guards_damp_by_themselves() {
    let cfg = Go2Config::default();
    // tilt
    let mut m = machine();
    let (t, mut r) = standing(&mut m);
    r.sensors.imu_quat_wb = UnitQuaternion::from_euler_angles(cfg.max_tilt + 0.05, 0.0, 0.0);
    run(&mut m, t, 1, &r);
    assert_eq!((m.mode(), m.cause()), (Mode::Passive, Cause::Tilt));
    // joint limit
    let mut m = machine();
    let (t, mut r) = standing(&mut m);
    r.sensors.q[5] = ranges()[5][0] - cfg.joint_limit_margin - 0.01;
    run(&mut m, t, 1, &r);
    assert_eq!((m.mode(), m.cause()), (Mode::Passive, Cause::JointLimit));
    // height while walking
    let mut m = machine();
    let (t, r) = standing(&mut m);
    m.tick(t, Arrival::Valid(&r), Some(Request::Walk));
    let t = run(&mut m, t + DT, 5, &r);
    assert_eq!(m.mode(), Mode::Walk);
    // (the fake's estimate is set through a fresh machine: height below the guard)
    let mut low = fake();
    low.height = cfg.min_height - 0.01;
    let mut m2 = Machine::new(&cfg, low, ranges()).unwrap();
    let (t2, r2) = standing(&mut m2);
    m2.tick(t2, Arrival::Valid(&r2), Some(Request::Walk));
    run(&mut m2, t2 + DT, 1, &r2);
    assert_eq!((m2.mode(), m2.cause()), (Mode::Passive, Cause::Height));
    // torque: a walker asking for twice the limit, for longer than the guard time
    let mut big = fake();
    big.out.tau_ff = [0.0; 12];
    big.out.kp = [100.0; 12];
    big.out.q_des = *m.stance();
    big.out.q_des[2] += 1.0; // 100 N·m on a calf
    let mut m3 = Machine::new(&cfg, big, ranges()).unwrap();
    let (t3, r3) = standing(&mut m3);
    m3.tick(t3, Arrival::Valid(&r3), Some(Request::Walk));
    let n = (cfg.torque_guard_time / DT) as usize;
    let t3 = run(&mut m3, t3 + DT, n, &r3);
    assert_eq!(m3.mode(), Mode::Walk, "not before the guard time");
    run(&mut m3, t3, 2, &r3);
    assert_eq!((m3.mode(), m3.cause()), (Mode::Passive, Cause::Torque));
    let _ = t;
}

#[test]
fn targets_are_clamped_to_the_motor_limits() {
    let cfg = Go2Config::default();
    let mut wild = fake();
    wild.out.tau_ff = [100.0; 12];
    wild.out.qd_des = [-100.0; 12];
    wild.out.q_des = [10.0; 12];
    let mut m = Machine::new(&cfg, wild, ranges()).unwrap();
    let (t, r) = standing(&mut m);
    m.tick(t, Arrival::Valid(&r), Some(Request::Walk));
    let out = *m.tick(t + DT, Arrival::Valid(&r), None).unwrap();
    for j in 0..12 {
        assert_eq!(out.tau_ff[j], cfg.torque_limit[j % 3]);
        assert_eq!(out.qd_des[j], -cfg.velocity_limit[j % 3]);
        assert_eq!(out.q_des[j], ranges()[j][1]);
    }
}

#[test]
fn a_keyed_command_is_clamped_to_the_remotes_range() {
    let mut m = machine();
    let j = Go2Config::default().joystick;
    m.set_command(Command {
        vx: 10.0,
        vy: -10.0,
        yaw_rate: f64::NAN,
    });
    let c = m.command();
    assert_eq!(
        (c.vx, c.vy, c.yaw_rate),
        (j.vx_range[1], j.vy_range[0], 0.0)
    );
}

#[test]
fn exit_damps_and_ignores_later_requests() {
    let mut m = machine();
    let (t, r) = standing(&mut m);
    m.exit(t);
    let out = *m
        .tick(t + DT, Arrival::Valid(&r), Some(Request::Stand))
        .unwrap();
    assert_eq!((m.mode(), m.cause()), (Mode::Passive, Cause::Exit));
    assert!(is_damping(&out));
    let pressed = reading(
        r.sensors.q,
        Remote {
            buttons: 1 << Button::Start as u8,
            ..Remote::default()
        },
    );
    m.tick(t + 2.0 * DT, Arrival::Valid(&pressed), None);
    assert_eq!(m.mode(), Mode::Passive);
}
