//! The state machine a robot can trust, as pure logic: it is given the time, what arrived
//! from the robot (a validated reading, a rejected one, or nothing) and the operator's
//! requests, and returns the motor targets to send — or nothing before the first valid
//! reading. No DDS, no clock, no threads: the tests drive it with scripted readings.
//!
//! Modes: wait for the first LowState → passive (damping) → stand up (interpolate from the
//! measured pose to the stance with joint PD) → stand (hold it) → walk (the deployable stack,
//! restarted from the stood-up robot) → passive → lie down (interpolate to the lying pose) →
//! passive. Safety acts by itself in every mode but passive: the watchdog (no valid reading for
//! `watchdog` s), too many rejected readings in a row, the tilt, height (walking), joint-limit
//! and torque guards all switch to passive. Every target is clamped to the motors' limits.

use crate::config::{FootForceConfig, Go2Config};
use crate::crc::Crc;
use crate::joints::{motor_of, NJ};
use crate::joystick::{Button, Remote};
use crate::msg::{LowState, MOTOR_MODE_SERVO, NUM_MOTORS, POS_STOP_F, VEL_STOP_F};
use locoref_control::types::SensorReadings;
use locoref_control::Command;
use locoref_deploy::{DeployStack, JointCommand, StepStatus};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// A LowState that passed every check, in locoref's terms (paper joint order).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// IMU and encoders.
    pub sensors: SensorReadings,
    /// The robot's tick counter.
    pub tick: u32,
    /// The remote.
    pub remote: Remote,
    /// The motors' torque estimates (N·m).
    pub tau_est: [f64; NJ],
    /// The foot contact sensors as read (sensor units, feet FR, FL, RR, RL); in newtons in
    /// `sensors.foot_force` when calibrated.
    pub foot_raw: [f64; 4],
}

/// Why a LowState was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// Its CRC is wrong.
    BadCrc,
    /// An IMU or encoder value is NaN or infinite, or the quaternion is not a rotation.
    NonFinite,
    /// Its tick is not after the last accepted one (a repeat or out of order).
    StaleTick,
    /// The bytes did not decode as a LowState_.
    Malformed,
}

impl Reject {
    /// Short name (the log's).
    pub fn name(&self) -> &'static str {
        match self {
            Reject::BadCrc => "bad_crc",
            Reject::NonFinite => "non_finite",
            Reject::StaleTick => "stale_tick",
            Reject::Malformed => "malformed",
        }
    }
}

/// Turns LowStates into [`Reading`]s: CRC, finiteness, a unit quaternion and a strictly
/// increasing tick (modulo 2³², within half the range); the foot sensors through their
/// calibration (`[go2.foot_force]`; by default uncalibrated: none).
#[derive(Debug, Default)]
pub struct Validator {
    crc: Crc,
    last_tick: Option<u32>,
    foot_force: FootForceConfig,
}

/// Largest |q| deviation from unit norm an IMU quaternion may have.
const QUAT_NORM_TOLERANCE: f64 = 0.1;

impl Validator {
    /// A validator whose readings carry the foot forces of `foot_force`'s calibration.
    pub fn new(foot_force: &FootForceConfig) -> Self {
        Self {
            foot_force: foot_force.clone(),
            ..Self::default()
        }
    }

    /// Checks `s` and fills `out`; on rejection `out` is left as it was.
    pub fn check(&mut self, s: &LowState, out: &mut Reading) -> Result<(), Reject> {
        if !self.crc.check_state(s) {
            return Err(Reject::BadCrc);
        }
        if let Some(last) = self.last_tick {
            let d = s.tick.wrapping_sub(last);
            if d == 0 || d > u32::MAX / 2 {
                return Err(Reject::StaleTick);
            }
        }
        let imu = &s.imu_state;
        let q = imu.quaternion.map(f64::from);
        let finite = q
            .iter()
            .chain(&imu.gyroscope.map(f64::from))
            .chain(&imu.accelerometer.map(f64::from))
            .all(|v| v.is_finite())
            && (0..NJ).all(|j| {
                let m = &s.motor_state[motor_of(j)];
                m.q.is_finite() && m.dq.is_finite() && m.tau_est.is_finite()
            });
        let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        if !finite || (norm - 1.0).abs() > QUAT_NORM_TOLERANCE {
            return Err(Reject::NonFinite);
        }
        self.last_tick = Some(s.tick);
        let r = &mut out.sensors;
        r.imu_quat_wb = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
        r.gyro_b = Vector3::from(imu.gyroscope.map(f64::from));
        r.accel_b = Vector3::from(imu.accelerometer.map(f64::from));
        for j in 0..NJ {
            let m = &s.motor_state[motor_of(j)];
            r.q[j] = m.q as f64;
            r.qd[j] = m.dq as f64;
            out.tau_est[j] = m.tau_est as f64;
        }
        // the Go2's feet FR, FL, RR, RL are the paper's FR, FL, HR, HL
        r.foot_force = self.foot_force.newtons(&s.foot_force);
        out.foot_raw = s.foot_force.map(f64::from);
        out.tick = s.tick;
        out.remote = Remote::decode(&s.wireless_remote);
        Ok(())
    }
}

/// What arrived since the last tick.
#[derive(Debug, Clone, Copy)]
pub enum Arrival<'a> {
    /// Nothing.
    Nothing,
    /// A reading that passed the checks.
    Valid(&'a Reading),
    /// A LowState that did not.
    Rejected(Reject),
}

/// The machine's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// No valid LowState yet: nothing is sent.
    WaitForState,
    /// Damping: kp 0, kd `damping_kd`, no torque.
    Passive,
    /// Interpolating from the measured pose to the stance.
    StandUp,
    /// Holding the stance with joint PD.
    Stand,
    /// The deployable stack walks.
    Walk,
    /// Interpolating to the lying pose.
    LieDown,
}

impl Mode {
    /// Short name (the log's).
    pub fn name(&self) -> &'static str {
        match self {
            Mode::WaitForState => "wait",
            Mode::Passive => "passive",
            Mode::StandUp => "stand_up",
            Mode::Stand => "stand",
            Mode::Walk => "walk",
            Mode::LieDown => "lie_down",
        }
    }

    /// All modes, for parsing.
    pub const ALL: [Mode; 6] = [
        Mode::WaitForState,
        Mode::Passive,
        Mode::StandUp,
        Mode::Stand,
        Mode::Walk,
        Mode::LieDown,
    ];
}

/// Why the machine is in its mode (the last transition's cause).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cause {
    /// Start-up.
    Start,
    /// The operator asked.
    Operator,
    /// A scripted motion finished.
    Done,
    /// No valid reading for the watchdog time.
    Watchdog,
    /// Too many rejected readings in a row.
    BadReadings,
    /// The body tilted beyond `max_tilt`.
    Tilt,
    /// The estimated height fell below `min_height` while walking.
    Height,
    /// A joint left its range by more than the margin.
    JointLimit,
    /// Commanded torque beyond the guard for too long.
    Torque,
    /// The process is exiting (Ctrl-C).
    Exit,
}

impl Cause {
    /// Short name (the log's).
    pub fn name(&self) -> &'static str {
        match self {
            Cause::Start => "start",
            Cause::Operator => "operator",
            Cause::Done => "done",
            Cause::Watchdog => "watchdog",
            Cause::BadReadings => "bad_readings",
            Cause::Tilt => "tilt",
            Cause::Height => "height",
            Cause::JointLimit => "joint_limit",
            Cause::Torque => "torque",
            Cause::Exit => "exit",
        }
    }

    /// All causes, for parsing.
    pub const ALL: [Cause; 10] = [
        Cause::Start,
        Cause::Operator,
        Cause::Done,
        Cause::Watchdog,
        Cause::BadReadings,
        Cause::Tilt,
        Cause::Height,
        Cause::JointLimit,
        Cause::Torque,
        Cause::Exit,
    ];

    /// Whether the machine acted by itself (a guard or the watchdog).
    pub fn is_fault(&self) -> bool {
        !matches!(
            self,
            Cause::Start | Cause::Operator | Cause::Done | Cause::Exit
        )
    }
}

/// An operator's request (a remote button or a key).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// Stand up (from passive, lying down or walking).
    Stand,
    /// Walk (from standing).
    Walk,
    /// Damping, from anything.
    Damp,
    /// Lie down (from passive or standing).
    LieDown,
}

impl Request {
    /// The remote's button for each request: Start stands, A walks, B damps, X lies down.
    pub const BUTTONS: [(Button, Request); 4] = [
        (Button::B, Request::Damp),
        (Button::Start, Request::Stand),
        (Button::A, Request::Walk),
        (Button::X, Request::LieDown),
    ];
}

/// The controller that walks: the deployable stack, or a stand-in in tests.
pub trait Walker {
    /// Starts over from the next readings (standing, at rest).
    fn restart(&mut self);
    /// One tick; `false` when the readings were refused (the command is then damping).
    fn step(&mut self, sensors: &SensorReadings, command: &Command, out: &mut JointCommand)
        -> bool;
    /// The estimated base position and velocity, world frame (m, m/s).
    fn estimate(&self) -> ([f64; 3], [f64; 3]);
}

impl Walker for DeployStack {
    fn restart(&mut self) {
        self.reset();
    }
    fn step(
        &mut self,
        sensors: &SensorReadings,
        command: &Command,
        out: &mut JointCommand,
    ) -> bool {
        *out = *DeployStack::step(self, sensors, command);
        self.status() == StepStatus::Controlled
    }
    fn estimate(&self) -> ([f64; 3], [f64; 3]) {
        let s = self.state();
        (
            [s.pos_w.x, s.pos_w.y, s.pos_w.z],
            [s.vel_w.x, s.vel_w.y, s.vel_w.z],
        )
    }
}

/// The machine (see the module docs).
pub struct Machine<W: Walker> {
    cfg: Go2Config,
    walker: W,
    joint_range: [[f64; 2]; NJ],
    stance: [f64; NJ],
    lying: [f64; NJ],
    mode: Mode,
    cause: Cause,
    reading: Reading,
    have_reading: bool,
    last_valid: f64,
    rejected_in_row: u32,
    prev_remote: Remote,
    command: Command,
    from_q: [f64; NJ],
    motion_start: f64,
    torque_over_since: Option<f64>,
    walker_ok: bool,
    exiting: bool,
    out: JointCommand,
}

impl<W: Walker> Machine<W> {
    /// A machine around `walker` for a robot with joint ranges `joint_range` (paper order).
    pub fn new(cfg: &Go2Config, walker: W, joint_range: [[f64; 2]; NJ]) -> Result<Self, String> {
        cfg.validate()?;
        let (hip, knee) = locoref_model::constants::nominal_leg_angles(cfg.stand_height);
        let stance = std::array::from_fn(|j| [0.0, hip, knee][j % 3]);
        let lying = std::array::from_fn(|j| cfg.lie_pose[j % 3]);
        Ok(Self {
            cfg: cfg.clone(),
            walker,
            joint_range,
            stance,
            lying,
            mode: Mode::WaitForState,
            cause: Cause::Start,
            reading: Reading::default(),
            have_reading: false,
            last_valid: f64::NEG_INFINITY,
            rejected_in_row: 0,
            prev_remote: Remote::default(),
            command: Command::default(),
            from_q: [0.0; NJ],
            motion_start: 0.0,
            torque_over_since: None,
            walker_ok: true,
            exiting: false,
            out: JointCommand::damping(cfg.damping_kd),
        })
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Why the machine is in its mode.
    pub fn cause(&self) -> Cause {
        self.cause
    }

    /// The velocity command in force (from the sticks or [`Self::set_command`]).
    pub fn command(&self) -> Command {
        self.command
    }

    /// Sets the velocity command (a desk test's keys), clamped to the remote's range; the
    /// sticks override it when they move.
    pub fn set_command(&mut self, c: Command) {
        let j = &self.cfg.joystick;
        let clamp = |v: f64, [lo, hi]: [f64; 2]| if v.is_finite() { v.clamp(lo, hi) } else { 0.0 };
        self.command = Command {
            vx: clamp(c.vx, j.vx_range),
            vy: clamp(c.vy, j.vy_range),
            yaw_rate: clamp(c.yaw_rate, j.yaw_rate_range),
        };
    }

    /// The last valid reading.
    pub fn reading(&self) -> Option<&Reading> {
        self.have_reading.then_some(&self.reading)
    }

    /// Time of the last valid reading (s; −∞ before the first).
    pub fn last_valid_time(&self) -> f64 {
        self.last_valid
    }

    /// The walker.
    pub fn walker(&self) -> &W {
        &self.walker
    }

    /// The stance the stand-up targets (paper order, rad).
    pub fn stance(&self) -> &[f64; NJ] {
        &self.stance
    }

    /// The lying pose (paper order, rad).
    pub fn lying_pose(&self) -> &[f64; NJ] {
        &self.lying
    }

    /// Whether the last walking tick's readings were accepted by the walker.
    pub fn walker_ok(&self) -> bool {
        self.walker_ok
    }

    fn enter(&mut self, mode: Mode, cause: Cause, now: f64) {
        if mode == self.mode && mode == Mode::Passive {
            return;
        }
        self.mode = mode;
        self.cause = cause;
        self.motion_start = now;
        self.torque_over_since = None;
        if self.have_reading {
            self.from_q = self.reading.sensors.q;
        }
        if mode == Mode::Walk {
            self.walker.restart();
        }
    }

    /// The Ctrl-C path: damping from now on; later requests (keys, buttons) are ignored.
    pub fn exit(&mut self, now: f64) {
        self.exiting = true;
        if self.mode != Mode::WaitForState {
            self.enter(Mode::Passive, Cause::Exit, now);
            self.cause = Cause::Exit;
            self.out = JointCommand::damping(self.cfg.damping_kd);
        }
    }

    fn request(&mut self, r: Request, now: f64) {
        if self.exiting {
            return;
        }
        let fresh = now - self.last_valid <= self.cfg.watchdog;
        match (r, self.mode) {
            (_, Mode::WaitForState) => {}
            (Request::Damp, _) => self.enter(Mode::Passive, Cause::Operator, now),
            (Request::Stand, Mode::Passive | Mode::LieDown | Mode::Walk) if fresh => {
                self.enter(Mode::StandUp, Cause::Operator, now)
            }
            (Request::Walk, Mode::Stand) if fresh => self.enter(Mode::Walk, Cause::Operator, now),
            (Request::LieDown, Mode::Passive | Mode::Stand) if fresh => {
                self.enter(Mode::LieDown, Cause::Operator, now)
            }
            _ => {}
        }
    }

    /// One tick at time `now` (s, monotonic): takes what arrived and an optional operator
    /// request, returns the (clamped) targets to send, or `None` before the first valid
    /// reading.
    pub fn tick(
        &mut self,
        now: f64,
        arrival: Arrival<'_>,
        request: Option<Request>,
    ) -> Option<&JointCommand> {
        let fresh_reading = match arrival {
            Arrival::Valid(r) => {
                self.reading = *r;
                self.have_reading = true;
                self.last_valid = now;
                self.rejected_in_row = 0;
                true
            }
            Arrival::Rejected(_) => {
                self.rejected_in_row += 1;
                false
            }
            Arrival::Nothing => false,
        };
        if !self.have_reading {
            return None;
        }
        if self.mode == Mode::WaitForState {
            self.enter(Mode::Passive, Cause::Start, now);
        }
        // the operator: the remote's button presses, then the given request
        if fresh_reading {
            let remote = self.reading.remote;
            for (b, r) in Request::BUTTONS {
                if remote.pressed(&self.prev_remote, b) {
                    self.request(r, now);
                }
            }
            let sticks = remote.command(&self.cfg.joystick);
            let prev = self.prev_remote.command(&self.cfg.joystick);
            if sticks != prev {
                self.command = sticks;
            }
            self.prev_remote = remote;
        }
        if let Some(r) = request {
            self.request(r, now);
        }
        // safety that acts by itself
        if self.mode != Mode::Passive {
            if now - self.last_valid > self.cfg.watchdog {
                self.enter(Mode::Passive, Cause::Watchdog, now);
            } else if self.rejected_in_row >= self.cfg.max_rejected_in_row {
                self.enter(Mode::Passive, Cause::BadReadings, now);
            } else if fresh_reading {
                if let Some(c) = self.guard() {
                    self.enter(Mode::Passive, c, now);
                }
            }
        }
        self.compute(now, fresh_reading);
        // the height guard reads the walker's estimate, which exists once it has stepped
        if self.mode == Mode::Walk
            && fresh_reading
            && self.walker.estimate().0[2] < self.cfg.min_height
        {
            self.enter(Mode::Passive, Cause::Height, now);
            self.compute(now, false);
        }
        if self.mode != Mode::Passive && self.torque_guard(now) {
            self.enter(Mode::Passive, Cause::Torque, now);
            self.compute(now, false);
        }
        self.clamp();
        Some(&self.out)
    }

    fn guard(&self) -> Option<Cause> {
        let s = &self.reading.sensors;
        let q = s.imu_quat_wb.quaternion();
        let rzz = 1.0 - 2.0 * (q.i * q.i + q.j * q.j);
        if rzz.clamp(-1.0, 1.0).acos() > self.cfg.max_tilt {
            return Some(Cause::Tilt);
        }
        let m = self.cfg.joint_limit_margin;
        if (0..NJ).any(|j| {
            let [lo, hi] = self.joint_range[j];
            s.q[j] < lo - m || s.q[j] > hi + m
        }) {
            return Some(Cause::JointLimit);
        }
        None
    }

    fn torque_guard(&mut self, now: f64) -> bool {
        let s = &self.reading.sensors;
        let tau = self.out.torques(&s.q, &s.qd);
        let over = (0..NJ)
            .any(|j| tau[j].abs() > self.cfg.torque_guard_ratio * self.cfg.torque_limit[j % 3]);
        match (over, self.torque_over_since) {
            (false, _) => {
                self.torque_over_since = None;
                false
            }
            (true, None) => {
                self.torque_over_since = Some(now);
                false
            }
            (true, Some(t0)) => now - t0 > self.cfg.torque_guard_time,
        }
    }

    fn pose(&mut self, target: [f64; NJ], alpha: f64) {
        for j in 0..NJ {
            self.out.q_des[j] = (1.0 - alpha) * self.from_q[j] + alpha * target[j];
            self.out.qd_des[j] = 0.0;
            self.out.tau_ff[j] = 0.0;
            self.out.kp[j] = self.cfg.pose_kp;
            self.out.kd[j] = self.cfg.pose_kd;
        }
    }

    fn compute(&mut self, now: f64, fresh_reading: bool) {
        let elapsed = now - self.motion_start;
        match self.mode {
            Mode::WaitForState | Mode::Passive => {
                self.out = JointCommand::damping(self.cfg.damping_kd);
            }
            Mode::StandUp => {
                let a = (elapsed / self.cfg.stand_duration).clamp(0.0, 1.0);
                self.pose(self.stance, a);
                if a >= 1.0 {
                    self.mode = Mode::Stand;
                    self.cause = Cause::Done;
                }
            }
            Mode::Stand => {
                self.from_q = self.stance;
                self.pose(self.stance, 1.0);
            }
            Mode::LieDown => {
                let a = (elapsed / self.cfg.lie_duration).clamp(0.0, 1.0);
                self.pose(self.lying, a);
                if a >= 1.0 {
                    self.enter(Mode::Passive, Cause::Done, now);
                }
            }
            Mode::Walk => {
                // a tick without a new reading repeats the last command (the stack's
                // estimator integrates one reading per period)
                if fresh_reading {
                    self.walker_ok =
                        self.walker
                            .step(&self.reading.sensors, &self.command, &mut self.out);
                }
            }
        }
    }

    fn clamp(&mut self) {
        for j in 0..NJ {
            let k = j % 3;
            let [lo, hi] = self.joint_range[j];
            let t = self.cfg.torque_limit[k];
            let v = self.cfg.velocity_limit[k];
            let o = &mut self.out;
            o.q_des[j] = o.q_des[j].clamp(lo, hi);
            o.qd_des[j] = o.qd_des[j].clamp(-v, v);
            o.tau_ff[j] = o.tau_ff[j].clamp(-t, t);
            o.kp[j] = o.kp[j].max(0.0);
            o.kd[j] = o.kd[j].max(0.0);
        }
    }
}

/// Writes paper-order targets into a LowCmd (Unitree order; the 8 unused slots keep the stop
/// targets with zero gains) and seals its CRC.
pub fn fill_lowcmd(out: &JointCommand, cmd: &mut crate::msg::LowCmd, crc: &mut Crc) {
    for m in 0..NUM_MOTORS {
        let c = &mut cmd.motor_cmd[m];
        c.mode = MOTOR_MODE_SERVO;
        c.q = POS_STOP_F;
        c.dq = VEL_STOP_F;
        c.tau = 0.0;
        c.kp = 0.0;
        c.kd = 0.0;
    }
    for j in 0..NJ {
        let c = &mut cmd.motor_cmd[motor_of(j)];
        c.q = out.q_des[j] as f32;
        c.dq = out.qd_des[j] as f32;
        c.tau = out.tau_ff[j] as f32;
        c.kp = out.kp[j] as f32;
        c.kd = out.kd[j] as f32;
    }
    crc.seal(cmd);
}

/// Whether a command is the damping command (no torque, no position gain).
pub fn is_damping(out: &JointCommand) -> bool {
    (0..NJ).all(|j| out.tau_ff[j] == 0.0 && out.kp[j] == 0.0 && out.qd_des[j] == 0.0)
        && out.kd.iter().all(|&k| k > 0.0)
}
