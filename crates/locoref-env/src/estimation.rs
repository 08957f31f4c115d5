//! `env.state = "estimated"`: the simulated IMU and encoders (MuJoCo sensors with noise, bias
//! and latency) and the base state estimator between the simulator and the controller, so
//! the controller and the policy read what a robot would know.

use crate::config::{SensorNoiseConfig, MAX_SENSOR_LATENCY_TICKS};
use locoref_control::gait::GaitScheduler;
use locoref_control::types::{DynamicsSnapshot, RobotState, SensorReadings, NJ, NLEGS};
use locoref_control::{EstimatorConfig, LegKinematics, StateEstimator};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Mixed into an environment's seed for its sensor-noise stream, so that initial states,
/// commands and disturbances are the same under both state sources.
const SENSOR_STREAM: u64 = 0x5e45_0a5e_0f15_e2d7;

/// Where the estimator starts at an episode's first measurement.
#[derive(Clone, Copy, Debug)]
pub enum StartAt<'a> {
    /// At this state's base position and velocity (the simulator's initial state).
    State(&'a RobotState),
    /// Standing on the ground at the world origin's horizontal position, at rest, the height
    /// from the feet's kinematics (a robot switching its controller on).
    Standing,
}

/// The estimator between the readings and the controller: the dynamics snapshot at the prior
/// estimate, the feet's kinematics from it, the gait's contact trust, the filter step, and the
/// state the controller and the policy read. Used by the environment and by a deployed stack.
#[derive(Clone, Debug)]
pub struct EstimatorFrontEnd {
    estimator: StateEstimator,
    prior: RobotState,
    needs_reset: bool,
}

impl EstimatorFrontEnd {
    /// A front end with an estimator configured by `cfg`, (re)started at the first measurement.
    pub fn new(cfg: &EstimatorConfig) -> Self {
        Self {
            estimator: StateEstimator::new(cfg),
            prior: RobotState::default(),
            needs_reset: true,
        }
    }

    /// The estimator is re-initialized at the next measurement.
    pub fn restart(&mut self) {
        self.needs_reset = true;
    }

    /// The estimator.
    pub fn estimator(&self) -> &StateEstimator {
        &self.estimator
    }

    /// One tick: evaluates the dynamics snapshot at the prior estimate (IMU orientation,
    /// gyroscope, encoders, the estimator's predicted position and velocity), runs the
    /// estimator with the feet's kinematics and the gait's contact trust, and writes the
    /// estimate into `out`; the snapshot's foot positions are moved with the estimate (nothing
    /// else in it depends on base position or linear velocity).
    #[allow(clippy::too_many_arguments)]
    pub fn measure(
        &mut self,
        readings: &SensorReadings,
        start: StartAt<'_>,
        gait: &GaitScheduler,
        dt: f64,
        evaluate: impl FnOnce(&RobotState, &mut DynamicsSnapshot),
        snapshot: &mut DynamicsSnapshot,
        out: &mut RobotState,
    ) {
        let r = readings;
        let (p, v) = match (self.needs_reset, start) {
            (false, _) => (self.estimator.position_w(), self.estimator.velocity_w()),
            (true, StartAt::State(s)) => (s.pos_w, s.vel_w),
            (true, StartAt::Standing) => (Vector3::zeros(), Vector3::zeros()),
        };
        self.prior.pos_w = p;
        self.prior.vel_w = v;
        self.prior.quat_wb = r.imu_quat_wb;
        self.prior.omega_b = r.gyro_b;
        self.prior.q = r.q;
        self.prior.qd = r.qd;
        evaluate(&self.prior, snapshot);
        let nu = self.prior.generalized_velocity();
        let mut kin = LegKinematics::default();
        // A stance foot rolls: the point at rest is the sphere's lowest, `rolling_radius`
        // below its centre, which moves with ω_calf × (rolling_radius · ẑ).
        let rho = Vector3::new(0.0, 0.0, self.estimator.config().foot_rolling_radius);
        for leg in 0..NLEGS {
            kin.foot_rel_w[leg] = snapshot.foot_pos_w[leg] - p;
            let w_calf = snapshot.calf_rot_jac[leg] * nu;
            kin.foot_rel_vel_w[leg] = snapshot.foot_jac[leg] * nu - w_calf.cross(&rho) - v;
        }
        if self.needs_reset {
            match start {
                StartAt::State(_) => self.estimator.reset(&p, &v, &kin),
                StartAt::Standing => self.estimator.reset_from_kinematics([p.x, p.y], &kin),
            }
            self.needs_reset = false;
        } else {
            let cfg = self.estimator.config();
            let (trust, vertical) = cfg.contact_trusts(
                std::array::from_fn(|leg| gait.contact(leg)),
                std::array::from_fn(|leg| gait.stance_progress(leg)),
                r.foot_force,
            );
            self.estimator.step_split(dt, r, &kin, &trust, &vertical);
        }
        self.estimator.write_state(r, out);
        let shift = out.pos_w - p;
        for f in snapshot.foot_pos_w.iter_mut() {
            *f += shift;
        }
    }
}

/// What one tick of the environment's estimation reads: the raw sensor readings, the true
/// state (only to start the estimator at an episode's start), the gait schedule (contact
/// trust) and the tick's duration.
#[derive(Clone, Copy, Debug)]
pub struct TickInputs<'a> {
    /// Noise-free readings of the simulated sensors.
    pub raw: &'a SensorReadings,
    /// The simulator's state.
    pub truth: &'a RobotState,
    /// The controller's gait scheduler.
    pub gait: &'a GaitScheduler,
    /// Tick duration (s).
    pub dt: f64,
}

/// The simulated sensors' corruption and the estimator of one environment (allocation-free
/// per tick).
#[derive(Clone, Debug)]
pub struct Estimation {
    rng: ChaCha8Rng,
    noise: SensorNoiseConfig,
    front: EstimatorFrontEnd,
    /// Raw readings of the last `latency_ticks + 1` ticks (ring buffer).
    history: [SensorReadings; MAX_SENSOR_LATENCY_TICKS as usize + 1],
    head: usize,
    filled: usize,
    gyro_bias: Vector3<f64>,
    accel_bias: Vector3<f64>,
    orientation_bias: Vector3<f64>,
    /// The readings the estimator used last (delayed, noisy).
    readings: SensorReadings,
}

impl Estimation {
    /// The sensor model and an estimator for an environment seeded with `seed`.
    pub fn new(noise: &SensorNoiseConfig, estimator: &EstimatorConfig, seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed ^ SENSOR_STREAM),
            noise: noise.clone(),
            front: EstimatorFrontEnd::new(estimator),
            history: [SensorReadings::default(); MAX_SENSOR_LATENCY_TICKS as usize + 1],
            head: 0,
            filled: 0,
            gyro_bias: Vector3::zeros(),
            accel_bias: Vector3::zeros(),
            orientation_bias: Vector3::zeros(),
            readings: SensorReadings::default(),
        }
    }

    /// Re-seeds the sensor-noise stream (with the environment's seed).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ SENSOR_STREAM);
    }

    /// Starts an episode: new biases, an empty delay line, and the estimator re-initialized at
    /// the next measurement.
    pub fn start_episode(&mut self) {
        let n = &self.noise;
        let on = n.enabled;
        let (gb, ab, ob) = (n.gyro_bias, n.accel_bias, n.orientation_bias);
        let mut v3 = |s: f64| {
            if on && s > 0.0 {
                Vector3::new(
                    s * gauss(&mut self.rng),
                    s * gauss(&mut self.rng),
                    s * gauss(&mut self.rng),
                )
            } else {
                Vector3::zeros()
            }
        };
        self.gyro_bias = v3(gb);
        self.accel_bias = v3(ab);
        self.orientation_bias = v3(ob);
        self.filled = 0;
        self.front.restart();
    }

    /// Sets the readings' delay (ticks, at most `MAX_SENSOR_LATENCY_TICKS`) from the next
    /// tick on: a per-episode latency (`env.domain.latency_ticks`).
    pub fn set_latency_ticks(&mut self, ticks: u32) {
        self.noise.latency_ticks = ticks.min(MAX_SENSOR_LATENCY_TICKS);
    }

    /// The readings the estimator used last (delayed, with noise and bias).
    pub fn readings(&self) -> &SensorReadings {
        &self.readings
    }

    /// The estimator.
    pub fn estimator(&self) -> &StateEstimator {
        self.front.estimator()
    }

    /// One tick: takes the raw readings, delays and corrupts them, and runs the
    /// [`EstimatorFrontEnd`] on them, started at the episode's true initial state.
    pub fn measure(
        &mut self,
        tick: TickInputs<'_>,
        evaluate: impl FnOnce(&RobotState, &mut DynamicsSnapshot),
        snapshot: &mut DynamicsSnapshot,
        out: &mut RobotState,
    ) {
        self.push(tick.raw);
        self.corrupt();
        self.front.measure(
            &self.readings,
            StartAt::State(tick.truth),
            tick.gait,
            tick.dt,
            evaluate,
            snapshot,
            out,
        );
    }

    fn push(&mut self, raw: &SensorReadings) {
        let len = self.history.len();
        self.head = (self.head + 1) % len;
        self.history[self.head] = *raw;
        self.filled = (self.filled + 1).min(len);
        let lag = (self.noise.latency_ticks as usize).min(self.filled - 1);
        self.readings = self.history[(self.head + len - lag) % len];
    }

    fn corrupt(&mut self) {
        let n = &self.noise;
        if !n.enabled {
            return;
        }
        let rng = &mut self.rng;
        let r = &mut self.readings;
        let mut g = |s: f64| if s > 0.0 { s * gauss(rng) } else { 0.0 };
        let tilt = Vector3::new(
            self.orientation_bias.x + g(n.orientation_noise),
            self.orientation_bias.y + g(n.orientation_noise),
            self.orientation_bias.z + g(n.orientation_noise),
        );
        r.imu_quat_wb *= UnitQuaternion::from_scaled_axis(tilt);
        for k in 0..3 {
            r.gyro_b[k] += self.gyro_bias[k] + g(n.gyro_noise);
            r.accel_b[k] += self.accel_bias[k] + g(n.accel_noise);
        }
        for j in 0..NJ {
            r.q[j] += g(n.joint_position_noise);
            r.qd[j] += g(n.joint_velocity_noise);
        }
        if let Some(f) = r.foot_force.as_mut() {
            for v in f.iter_mut() {
                *v = (*v + g(n.foot_force_noise)).max(0.0);
            }
        }
    }
}

/// A standard normal sample (Box–Muller).
fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
