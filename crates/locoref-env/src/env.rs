//! One controller-in-the-loop environment (paper Sec. III-A): a 100 Hz policy step holds the
//! decoded action for five 2 ms ticks of scheduler + planner + WBIC + mj_step.

use crate::action::{channel_name, decode, sanitize, ACTION_DIM};
use crate::config::{DisturbanceMode, Driver, SimConfig, StateSource};
use crate::domain::{self, EpisodeDomain};
use crate::episode::{FallReason, Plant};
use crate::estimation::Estimation;
use crate::joint::{self, AirTime, JOINT_ACTION_DIM, JOINT_N_TERMS, JOINT_OBS_DIM};
use crate::reward::{self, RewardInputs, N_TERMS};
use locoref_control::types::{RobotState, NJ};
use locoref_control::Command;
use locoref_model::Go2Model;
use locoref_model::LegContacts;
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Observation dimension (Table II).
pub const OBS_DIM: usize = 54;
/// Names of the observation blocks with their start index and length (Table II order).
pub const OBS_LAYOUT: [(&str, usize, usize); 10] = [
    ("commanded_vx", 0, 1),
    ("body_linear_velocity_b", 1, 3),
    ("body_angular_velocity_b", 4, 3),
    ("roll_pitch_yaw", 7, 3),
    ("joint_positions", 10, 12),
    ("joint_velocities", 22, 12),
    ("scheduled_contacts", 34, 4),
    ("foot_positions_b", 38, 12),
    ("mean_swing_phase_sin_cos", 50, 2),
    ("measured_and_nominal_height", 52, 2),
];

/// Observation dimension of a driver's policy (54 structured, 48 joint-space; the MPC
/// baseline reports the structured observation).
pub fn obs_dim(driver: Driver) -> usize {
    match driver {
        Driver::Joint => JOINT_OBS_DIM,
        Driver::Structured | Driver::Mpc => OBS_DIM,
    }
}

/// The driver a trained policy of a run with `driver` acts through: the joint-space
/// interface for joint-space runs, else the structured action.
pub fn policy_driver(driver: Driver) -> Driver {
    match driver {
        Driver::Joint => Driver::Joint,
        Driver::Structured | Driver::Mpc => Driver::Structured,
    }
}

/// Action dimension of a driver (25 structured, 12 joint offsets).
pub fn action_dim(driver: Driver) -> usize {
    match driver {
        Driver::Joint => JOINT_ACTION_DIM,
        Driver::Structured | Driver::Mpc => ACTION_DIM,
    }
}

/// Names of a driver's reward terms (Table III for the structured action, the recipe's for
/// the joint-space baseline).
pub fn reward_term_names(driver: Driver) -> &'static [&'static str] {
    match driver {
        Driver::Joint => &joint::JOINT_TERM_NAMES,
        Driver::Structured | Driver::Mpc => &reward::TERM_NAMES,
    }
}

/// An instantaneous or pulsed disturbance scheduled at a given time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledDisturbance {
    /// Onset (s since episode start).
    pub time: f64,
    /// Body-frame velocity change Δv_b at onset (m/s).
    pub dv_b: Vector3<f64>,
    /// Onset by the controller's own scheduler instead of the clock: the first tick at which
    /// its gait has progressed this many cycles since reset (`time` is then ignored).
    pub at_gait_cycles: Option<f64>,
}

/// Per-episode overrides (used by evaluation): a fixed command and/or one disturbance instead
/// of the training schedule.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ResetOptions {
    /// Fixed command instead of a sampled one.
    pub command: Option<Command>,
    /// A single disturbance (replaces the training schedule for this episode).
    pub disturbance: Option<ScheduledDisturbance>,
    /// Initial gait phase θ₀; `None`: uniform in [0, 1) when `env.random_initial_phase` is on
    /// (training), else 0.
    pub theta0: Option<f64>,
}

/// Why an environment step did not run.
#[derive(Debug, Clone, PartialEq)]
pub enum EnvError {
    /// A non-finite action entry: the step was refused and the episode reset.
    NonFiniteAction {
        /// Environment index.
        env: usize,
        /// Action channel.
        channel: usize,
        /// The value.
        value: f32,
        /// The channel's name in the driver's action.
        name: String,
    },
}

impl std::fmt::Display for EnvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EnvError::NonFiniteAction {
                env,
                channel,
                value,
                name,
            } => write!(
                f,
                "env {env}: non-finite action {value} in channel {channel} ({name}); step refused, episode reset"
            ),
        }
    }
}

impl std::error::Error for EnvError {}

/// The result of one policy step of one environment.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// Observation after the step (after auto-reset: the new episode's first observation).
    pub obs: Vec<f32>,
    /// Reward of the step.
    pub reward: f32,
    /// The episode ended by a fall.
    pub terminated: bool,
    /// The episode ended by the time limit (or a refused step).
    pub truncated: bool,
    /// The observation at the end of the finished episode (valid when terminated/truncated).
    pub final_obs: Vec<f32>,
    /// Weighted reward terms of the step (the driver's [`reward_term_names`] order).
    pub reward_terms: Vec<f32>,
    /// Length of the finished episode in policy steps (valid when it ended).
    pub episode_length: u32,
    /// Return of the finished episode (valid when it ended).
    pub episode_return: f32,
    /// The fall criterion, if terminated.
    pub fall_reason: Option<FallReason>,
    /// A refused step's error.
    pub error: Option<EnvError>,
    /// The body-frame velocity change Δv_b a disturbance applied during this step (m/s):
    /// a scheduled or fixed push (a force pulse: its matched Δv), or the joint-space recipe's
    /// planar velocity push; `None` when none fired.
    pub disturbance_dv_b: Option<[f32; 3]>,
}

impl Default for StepOutput {
    /// Buffers sized for the structured driver (they are resized by the first step otherwise).
    fn default() -> Self {
        Self::for_driver(Driver::Structured)
    }
}

impl StepOutput {
    /// Buffers sized for `driver`'s observation and reward terms (no allocation in steps).
    pub fn for_driver(driver: Driver) -> Self {
        Self {
            obs: vec![0.0; obs_dim(driver)],
            reward: 0.0,
            terminated: false,
            truncated: false,
            final_obs: vec![0.0; obs_dim(driver)],
            reward_terms: vec![0.0; reward_term_names(driver).len()],
            episode_length: 0,
            episode_return: 0.0,
            fall_reason: None,
            error: None,
            disturbance_dv_b: None,
        }
    }
}

/// One controller-in-the-loop Go2 environment.
///
/// A clone is a snapshot: simulator, controller, noise RNG and episode bookkeeping are all
/// copied, so stepping the clone with the same actions reproduces the original bit for bit.
#[derive(Clone)]
pub struct LocoEnv {
    id: usize,
    cfg: SimConfig,
    plant: Plant,
    rng: ChaCha8Rng,
    measured: RobotState,
    command: Command,
    refs: locoref_control::References,
    action: [f64; ACTION_DIM],
    prev_action: [f64; ACTION_DIM],
    time: f64,
    steps: u32,
    episode_return: f64,
    heading_cmd: f64,
    path_w: Vector2<f64>,
    prev_vel_w: Vector3<f64>,
    next_disturbance: f64,
    fixed_disturbance: Option<ScheduledDisturbance>,
    /// Ticks a force pulse still acts for (its force is removed at the start of the tick
    /// where this reaches zero); `None` when no pulse acts.
    pulse_ticks_left: Option<u32>,
    /// Time at which the episode's fixed disturbance was applied.
    disturbed_at: Option<f64>,
    /// The same for the episode the last step ended (cleared by the next step).
    ended_disturbed_at: Option<f64>,
    obs: Vec<f32>,
    mass: f64,
    /// Torques applied at the last physics step (paper joint order).
    last_tau: [f64; NJ],
    /// The joint-space baseline's state, when it drives.
    joint: Option<Box<JointState>>,
    /// Δv_b of a disturbance applied during the current step.
    step_dv_b: Option<Vector3<f64>>,
    /// The sensors and the state estimator, when `env.state = "estimated"`.
    estimation: Option<Box<Estimation>>,
    /// The domain stream (`[env.domain]`), apart from `rng` so that a domain's draws leave the
    /// episodes' initial states, commands and pushes unchanged.
    domain_rng: ChaCha8Rng,
    /// This episode's draw of `[env.domain]`.
    domain: EpisodeDomain,
    /// The fixed disturbance's repetition still to come (`env.disturbance.repeat_after`).
    repeat_dv_b: Option<Vector3<f64>>,
    /// The robot's nominal total mass (kg); `mass` adds the episode's payload.
    nominal_mass: f64,
}

/// Per-environment state of the joint-space recipe.
#[derive(Clone, Debug)]
struct JointState {
    default_q: [f64; NJ],
    soft_limits: [[f64; 2]; NJ],
    actions: [f64; NJ],
    last_actions: [f64; NJ],
    last_qd: [f64; NJ],
    air: AirTime,
    contacts: LegContacts,
    /// (v_x, v_y, ω_z) commands as the policy sees them.
    commands: [f64; 3],
    /// The sampled absolute heading target; `None`: follow the integrated command heading.
    heading_target: Option<f64>,
    /// Whether commands are the recipe's samples (resampled) or fixed by the episode.
    sampled: bool,
    /// Policy steps since construction (the push clock).
    push_counter: u64,
}

impl LocoEnv {
    /// Creates environment `id` seeded with `seed` and resets it.
    pub fn new(model: &Go2Model, cfg: &SimConfig, id: usize, seed: u64) -> Self {
        let mut env = Self {
            id,
            cfg: cfg.clone(),
            plant: Plant::new(model, cfg),
            rng: ChaCha8Rng::seed_from_u64(seed),
            measured: RobotState::default(),
            command: Command::default(),
            refs: locoref_control::References::default(),
            action: [0.0; ACTION_DIM],
            prev_action: [0.0; ACTION_DIM],
            time: 0.0,
            steps: 0,
            episode_return: 0.0,
            heading_cmd: 0.0,
            path_w: Vector2::zeros(),
            prev_vel_w: Vector3::zeros(),
            next_disturbance: f64::INFINITY,
            fixed_disturbance: None,
            pulse_ticks_left: None,
            disturbed_at: None,
            ended_disturbed_at: None,
            obs: vec![0.0; obs_dim(cfg.env.driver)],
            mass: model.total_mass(),
            last_tau: [0.0; NJ],
            joint: (cfg.env.driver == Driver::Joint).then(|| {
                let j = &cfg.env.joint;
                Box::new(JointState {
                    default_q: j.default_q(),
                    soft_limits: j.soft_limits(&model.joint_range),
                    actions: [0.0; NJ],
                    last_actions: [0.0; NJ],
                    last_qd: [0.0; NJ],
                    air: AirTime::default(),
                    contacts: LegContacts::default(),
                    commands: [0.0; 3],
                    heading_target: None,
                    sampled: false,
                    push_counter: 0,
                })
            }),
            step_dv_b: None,
            estimation: None,
            domain_rng: domain::domain_rng(seed),
            domain: EpisodeDomain::default(),
            repeat_dv_b: None,
            nominal_mass: model.total_mass(),
        };
        if cfg.env.state == StateSource::Estimated {
            if let Err(e) = env.plant.sim.enable_sensors() {
                panic!("env.state = \"estimated\": {e}");
            }
            env.estimation = Some(Box::new(Estimation::new(
                &cfg.env.sensors,
                &cfg.env.estimator,
                seed,
            )));
        }
        env.restart();
        env
    }

    /// Re-seeds the environment's random stream (initial states, commands, noise,
    /// disturbances); the next [`reset`](Self::reset) or [`restart`](Self::restart) draws from it.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.domain_rng = domain::domain_rng(seed);
        if let Some(e) = self.estimation.as_deref_mut() {
            e.reseed(seed);
        }
    }

    /// Starts afresh as a newly constructed environment does: a reset, and with
    /// `env.random_initial_time` the first episode starts part-way through its time limit
    /// (a staggered pool).
    pub fn restart(&mut self) {
        self.reset(&ResetOptions::default());
        if self.cfg.env.random_initial_time {
            self.time = self.rng.random_range(0.0..self.cfg.env.time_limit);
            self.set_disturbance(None);
        }
    }

    /// Replaces the per-step environment parameters (reward weights, noise, commands, ...;
    /// a training stage switch). The driver cannot change: that needs a new environment.
    pub fn set_env_config(&mut self, env: &crate::config::EnvConfig) -> Result<(), String> {
        if env.driver != self.cfg.env.driver {
            return Err(format!(
                "env.driver cannot change on a running environment ({:?} → {:?})",
                self.cfg.env.driver, env.driver
            ));
        }
        if (env.state, &env.sensors, &env.estimator)
            != (
                self.cfg.env.state,
                &self.cfg.env.sensors,
                &self.cfg.env.estimator,
            )
        {
            return Err(
                "env.state, env.sensors and env.estimator cannot change on a running \
                 environment"
                    .into(),
            );
        }
        self.cfg.env = env.clone();
        Ok(())
    }

    /// The configuration this environment runs with.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Environment index.
    pub fn id(&self) -> usize {
        self.id
    }

    /// The current observation ([`obs_dim`] of the driver).
    pub fn observation(&self) -> &[f32] {
        &self.obs
    }

    /// Observation dimension of this environment's driver.
    pub fn obs_dim(&self) -> usize {
        self.obs.len()
    }

    /// Action dimension of this environment's driver.
    pub fn action_dim(&self) -> usize {
        action_dim(self.cfg.env.driver)
    }

    /// Torques applied at the last physics step (N·m, paper joint order), for any driver.
    pub fn applied_torques(&self) -> &[f64; NJ] {
        &self.last_tau
    }

    /// The joint-space policy's current (v_x, v_y, ω_z) command, when that driver runs.
    pub fn joint_commands(&self) -> Option<[f64; 3]> {
        self.joint.as_ref().map(|j| j.commands)
    }

    /// The episode's command.
    pub fn command(&self) -> Command {
        self.command
    }

    /// Time since the episode started (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// When the episode's fixed disturbance ([`ResetOptions::disturbance`]) was applied (s), if
    /// it has been; right after a step that ended an episode (and auto-reset), that episode's.
    pub fn disturbed_at(&self) -> Option<f64> {
        self.disturbed_at.or(self.ended_disturbed_at)
    }

    /// The plant (simulation, dynamics, controller) for inspection.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Mutable plant access (tests, tools).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// Replaces the episode's fixed disturbance (as [`ResetOptions::disturbance`] would have set
    /// it); `None` leaves training disturbances to the schedule, if enabled. Used to branch one
    /// pre-disturbance snapshot into several disturbance conditions.
    pub fn set_disturbance(&mut self, disturbance: Option<ScheduledDisturbance>) {
        self.fixed_disturbance = disturbance;
        self.repeat_dv_b = None;
        self.disturbed_at = None;
        self.next_disturbance = match disturbance {
            Some(d) if d.at_gait_cycles.is_some() => f64::NEG_INFINITY,
            Some(d) => d.time,
            None if self.cfg.env.disturbance.enabled => {
                // The next scheduled training disturbance after the current time.
                let interval = self.cfg.env.disturbance.interval;
                ((self.time / interval).floor() + 1.0) * interval
            }
            None => f64::INFINITY,
        };
    }

    /// Starts a new episode: randomized pose and joints, sampled command and friction.
    pub fn reset(&mut self, opts: &ResetOptions) {
        let cfg = &self.cfg;
        let theta0 = match opts.theta0 {
            Some(t) => t,
            None if cfg.env.random_initial_phase => self.rng.random_range(0.0..1.0),
            None => 0.0,
        };
        if !cfg.env.domain.is_default() || self.domain != EpisodeDomain::default() {
            self.domain = cfg.env.domain.sample(&mut self.domain_rng);
            let d = &self.domain;
            if let Err(e) = self
                .plant
                .sim
                .set_payload(d.added_mass, &d.payload_offset_b)
            {
                panic!("env.domain: {e}");
            }
            self.mass = self.nominal_mass + d.added_mass;
        }
        self.plant.reset_random(cfg, &mut self.rng, theta0);
        let friction = cfg
            .env
            .friction_range
            .map(|[lo, hi]| self.rng.random_range(lo..=hi));
        self.plant.sim.set_ground_friction(friction);
        self.plant.sim.set_base_force_w(&Vector3::zeros());
        let c = &cfg.env.command;
        let sample = |rng: &mut ChaCha8Rng, r: [f64; 2]| {
            if r[0] < r[1] {
                rng.random_range(r[0]..=r[1])
            } else {
                r[0]
            }
        };
        self.command = opts.command.unwrap_or_else(|| Command {
            vx: sample(&mut self.rng, c.vx),
            vy: sample(&mut self.rng, c.vy),
            yaw_rate: sample(&mut self.rng, c.yaw_rate),
        });
        self.action = [0.0; ACTION_DIM];
        self.prev_action = [0.0; ACTION_DIM];
        self.refs = decode(&self.action);
        self.time = 0.0;
        self.steps = 0;
        self.episode_return = 0.0;
        let truth = self.plant.sim.state();
        self.heading_cmd = truth.rpy().z;
        self.path_w = truth.pos_w.xy();
        self.prev_vel_w = truth.vel_w;
        self.fixed_disturbance = opts.disturbance;
        self.repeat_dv_b = None;
        self.disturbed_at = None;
        self.next_disturbance = match opts.disturbance {
            Some(d) if d.at_gait_cycles.is_some() => f64::NEG_INFINITY,
            Some(d) => d.time,
            None if cfg.env.disturbance.enabled => {
                crate::pushes::next_interval(&cfg.env.disturbance, &mut self.rng)
            }
            None => f64::INFINITY,
        };
        self.pulse_ticks_left = None;
        self.last_tau = [0.0; NJ];
        if self.joint.is_some() {
            self.reset_joint(opts.command.is_none());
        }
        if let Some(e) = self.estimation.as_deref_mut() {
            e.start_episode();
            if let Some(lag) = self.domain.latency_ticks {
                e.set_latency_ticks(lag);
            }
        }
        self.measure();
        self.write_observation();
    }

    /// This episode's draw of `[env.domain]` (payload, latency, motors).
    pub fn episode_domain(&self) -> &EpisodeDomain {
        &self.domain
    }

    /// Resets the joint-space recipe's episode state; with `sample` the recipe's commands are
    /// drawn (training), else the episode's fixed command is used with the integrated heading.
    fn reset_joint(&mut self, sample: bool) {
        let Some(js) = self.joint.as_deref_mut() else {
            return;
        };
        js.actions = [0.0; NJ];
        js.last_actions = [0.0; NJ];
        js.last_qd = [0.0; NJ];
        js.air = AirTime::default();
        js.sampled = sample;
        js.commands = [self.command.vx, self.command.vy, self.command.yaw_rate];
        js.heading_target = None;
        if sample {
            self.resample_joint_commands();
        }
        self.update_joint_yaw_command();
    }

    /// Draws the recipe's commands (v_x, v_y, heading or ω_z); small planar commands are zeroed.
    fn resample_joint_commands(&mut self) {
        let c = self.cfg.env.joint.commands.clone();
        let rng = &mut self.rng;
        let mut draw = |r: [f64; 2]| {
            if r[0] < r[1] {
                rng.random_range(r[0]..=r[1])
            } else {
                r[0]
            }
        };
        let (vx, vy) = (draw(c.lin_vel_x), draw(c.lin_vel_y));
        let (heading, yaw) = if c.heading_command {
            (Some(draw(c.heading)), 0.0)
        } else {
            (None, draw(c.ang_vel_yaw))
        };
        let keep = (vx * vx + vy * vy).sqrt() > c.zero_below;
        if let Some(js) = self.joint.as_deref_mut() {
            js.commands = if keep { [vx, vy, yaw] } else { [0.0, 0.0, yaw] };
            js.heading_target = heading;
        }
    }

    /// Heading mode: ω_z command = clip(0.5 · wrap(ψ_target − ψ), ±1), with ψ_target the
    /// sampled heading (training) or the episode command's integrated heading (evaluation).
    fn update_joint_yaw_command(&mut self) {
        if !self.cfg.env.joint.commands.heading_command {
            return;
        }
        let yaw = self.plant.sim.state().rpy().z;
        let heading_cmd = self.heading_cmd;
        if let Some(js) = self.joint.as_deref_mut() {
            let target = js.heading_target.unwrap_or(heading_cmd);
            js.commands[2] = (0.5 * joint::wrap_to_pi(target - yaw)).clamp(-1.0, 1.0);
        }
    }

    /// Reads the true state, applies measurement noise and evaluates the dynamics snapshot the
    /// next controller tick and the observation use.
    fn measure(&mut self) {
        self.plant.sim.read_state(&mut self.plant.state);
        if self.estimation.is_some() {
            self.measure_estimated();
            return;
        }
        let n = &self.cfg.env.noise;
        self.measured.clone_from(&self.plant.state);
        if n.enabled {
            let rng = &mut self.rng;
            let mut u = |h: f64| {
                if h > 0.0 {
                    rng.random_range(-h..=h)
                } else {
                    0.0
                }
            };
            let rpy = self.measured.rpy();
            self.measured.quat_wb = UnitQuaternion::from_euler_angles(
                rpy.x + u(n.orientation),
                rpy.y + u(n.orientation),
                rpy.z + u(n.orientation),
            );
            // Linear-velocity noise in the body frame, as the observation reports it.
            let v_b = self.plant.state.quat_wb.inverse() * self.plant.state.vel_w
                + Vector3::new(
                    u(n.linear_velocity),
                    u(n.linear_velocity),
                    u(n.linear_velocity),
                );
            self.measured.vel_w = self.measured.quat_wb * v_b;
            for k in 0..3 {
                self.measured.omega_b[k] += u(n.angular_velocity);
            }
            for j in 0..NJ {
                self.measured.q[j] += u(n.joint_position);
                self.measured.qd[j] += u(n.joint_velocity);
            }
        }
        if self.joint.is_some() {
            // no model-based controller in the loop: no dynamics snapshot needed
            return;
        }
        let feedback = if n.enabled && n.on_controller_feedback {
            &self.measured
        } else {
            &self.plant.state
        };
        self.plant
            .dynamics
            .evaluate(feedback, &mut self.plant.snapshot);
    }

    /// `env.state = "estimated"`: the controller and the observation read the estimator's
    /// state from the delayed, noisy IMU and encoder readings.
    fn measure_estimated(&mut self) {
        let Some(e) = self.estimation.as_deref_mut() else {
            return;
        };
        let mut raw = locoref_control::SensorReadings::default();
        self.plant.sim.read_sensors(&mut raw);
        let plant = &mut self.plant;
        let gait = match &plant.mpc {
            Some(m) => m.controller().gait(),
            None => plant.controller.gait(),
        };
        let dynamics = &mut plant.dynamics;
        e.measure(
            crate::estimation::TickInputs {
                raw: &raw,
                truth: &plant.state,
                gait,
                dt: self.cfg.controller.gait.dt,
            },
            |s, snap| dynamics.evaluate(s, snap),
            &mut plant.snapshot,
            &mut self.measured,
        );
    }

    /// The sensors and the estimator, when `env.state = "estimated"`.
    pub fn estimation(&self) -> Option<&Estimation> {
        self.estimation.as_deref()
    }

    /// The state the controller and the policy read (noisy truth or the estimate).
    pub fn measured_state(&self) -> &RobotState {
        &self.measured
    }

    fn write_observation(&mut self) {
        if let Some(js) = self.joint.as_deref() {
            joint::write_observation(
                &self.cfg.env.joint,
                &js.default_q,
                &self.measured,
                &js.commands,
                &js.actions,
                &mut self.obs,
            );
            return;
        }
        let height = if self.estimation.is_some() {
            self.measured.pos_w.z
        } else {
            self.plant.state.pos_w.z
        };
        write_structured_observation(
            self.command.vx,
            &self.measured,
            height,
            self.plant.backbone().gait(),
            &self.plant.snapshot,
            self.cfg.controller.body.nominal_height,
            &mut self.obs,
        );
    }

    fn maybe_disturb(&mut self, global_transitions: u64) {
        if self.time + 1e-9 < self.next_disturbance {
            return;
        }
        let dcfg = &self.cfg.env.disturbance;
        let dt = self.cfg.controller.gait.dt;
        let push = if let Some(dv_b) = self.repeat_dv_b.take() {
            self.next_disturbance = f64::INFINITY;
            Some(crate::pushes::Push {
                mode: dcfg.mode,
                vector_b: dv_b,
                pulse_ticks: dcfg.pulse_ticks(dt),
            })
        } else if let Some(d) = self.fixed_disturbance {
            if let Some(c) = d.at_gait_cycles {
                if self.plant.backbone().gait().progress() + 1e-9 < c {
                    return;
                }
            }
            self.next_disturbance = f64::INFINITY;
            self.disturbed_at = Some(self.time);
            if dcfg.repeat_after > 0.0 {
                self.next_disturbance = self.time + dcfg.repeat_after;
                self.repeat_dv_b = Some(d.dv_b * dcfg.repeat_sign);
            }
            Some(crate::pushes::Push {
                mode: dcfg.mode,
                vector_b: d.dv_b,
                pulse_ticks: dcfg.pulse_ticks(dt),
            })
        } else {
            self.next_disturbance += crate::pushes::next_interval(dcfg, &mut self.rng);
            let ceiling = dcfg.ceiling(global_transitions);
            crate::pushes::sample_push(dcfg, ceiling, dt, &mut self.rng)
        };
        if let Some(p) = push {
            let dv_b = p.vector_b;
            self.step_dv_b = Some(dv_b);
            match p.mode {
                DisturbanceMode::VelocityJump => self.plant.sim.apply_velocity_change_b(&dv_b),
                DisturbanceMode::AngularJump => {
                    self.plant.sim.apply_angular_velocity_change_b(&dv_b)
                }
                DisturbanceMode::ForcePulse => {
                    // a whole number of ticks, the force scaled so that F·n·dt = m·Δv exactly
                    let ticks = p.pulse_ticks;
                    let dv_w = self.plant.state.quat_wb * dv_b;
                    let f_w = dv_w * (self.mass / (ticks as f64 * dt));
                    self.plant.sim.set_base_force_w(&f_w);
                    self.pulse_ticks_left = Some(ticks);
                }
            }
        }
    }

    /// One policy step with a raw action (25 entries); `global_transitions` sets the
    /// disturbance curriculum. Auto-resets when the episode ends.
    pub fn step(&mut self, raw_action: &[f32], global_transitions: u64, out: &mut StepOutput) {
        self.step_observed(raw_action, global_transitions, out, |_, _| {});
    }

    /// Like [`step`](Self::step), calling `observe(plant, t)` after every 2 ms tick (the
    /// episode time after it), the tick that ends the episode included, before any auto-reset.
    pub fn step_observed(
        &mut self,
        raw_action: &[f32],
        global_transitions: u64,
        out: &mut StepOutput,
        mut observe: impl FnMut(&Plant, f64),
    ) {
        self.ended_disturbed_at = None;
        self.step_dv_b = None;
        out.error = None;
        out.disturbance_dv_b = None;
        out.fall_reason = None;
        out.terminated = false;
        out.truncated = false;
        out.reward_terms
            .resize(reward_term_names(self.cfg.env.driver).len(), 0.0);
        if self.joint.is_some() {
            self.step_joint(raw_action, global_transitions, out, &mut observe);
            return;
        }
        let mut action = [0.0; ACTION_DIM];
        if let Err(e) = sanitize(raw_action, &self.cfg.env.ablations, &mut action) {
            self.refuse_step(out, e.channel, e.value, channel_name(e.channel));
            return;
        }
        self.prev_action = self.action;
        self.action = action;
        self.refs = decode(&action);
        let dt = self.cfg.controller.gait.dt;
        let mut fall = None;
        for _ in 0..self.cfg.env.ticks_per_step {
            self.begin_tick(global_transitions);
            let tau = self
                .plant
                .control(&self.measured, &self.command, &self.refs);
            fall = self.end_tick(&tau, dt, &mut observe);
            if fall.is_some() {
                break;
            }
        }
        self.steps += 1;
        let truth = &self.plant.state;
        if let Some(r) = fall {
            out.reward = self.cfg.env.fall_reward as f32;
            out.reward_terms.fill(0.0);
            out.terminated = true;
            out.fall_reason = Some(r);
        } else {
            let (ch, sh) = (self.heading_cmd.cos(), self.heading_cmd.sin());
            let d = truth.pos_w.xy() - self.path_w;
            let inputs = RewardInputs {
                vel_w: truth.vel_w,
                prev_vel_w: self.prev_vel_w,
                dt: dt * self.cfg.env.ticks_per_step as f64,
                omega_w: truth.quat_wb * truth.omega_b,
                quat_wb: truth.quat_wb,
                z: truth.pos_w.z,
                z_ref: self.cfg.controller.body.nominal_height,
                heading_cmd: self.heading_cmd,
                path_offset_y: -sh * d.x + ch * d.y,
                cmd: [self.command.vx, self.command.vy, self.command.yaw_rate],
                action: self.action,
                prev_action: self.prev_action,
            };
            let (r, terms) = reward::reward(&inputs);
            out.reward = r as f32;
            for i in 0..N_TERMS {
                out.reward_terms[i] = terms[i] as f32;
            }
            out.truncated = self.time + 1e-9 >= self.cfg.env.time_limit;
        }
        self.prev_vel_w = truth.vel_w;
        self.end_step(out);
    }

    /// Applies torques, steps the physics one tick, integrates the commanded path and heading
    /// and measures the new state.
    fn apply_and_step(&mut self, tau: &[f64; NJ], dt: f64) {
        let applied;
        let tau = if self.domain.nominal_motors() {
            tau
        } else {
            // the motors of this episode's domain: strength and realized PD gains
            let tau_ff = if self.joint.is_some() {
                [0.0; NJ]
            } else {
                self.plant.backbone().wbic_output().tau_ff
            };
            applied =
                self.domain
                    .applied_torques(tau, &tau_ff, &locoref_model::constants::TORQUE_LIMITS);
            &applied
        };
        self.plant.sim.set_torques(tau);
        self.last_tau = *tau;
        for (t, lim) in self.last_tau.iter_mut().zip(
            locoref_model::constants::TORQUE_LIMITS
                .iter()
                .cycle()
                .take(NJ),
        ) {
            *t = if t.is_finite() {
                t.clamp(-lim, *lim)
            } else {
                0.0
            };
        }
        self.plant.sim.step();
        if let Some(n) = &mut self.pulse_ticks_left {
            *n = n.saturating_sub(1);
        }
        self.time += dt;
        // Commanded path and heading integrate the external command.
        let heading = self.heading_cmd;
        let v_cmd = Vector2::new(
            self.command.vx * heading.cos() - self.command.vy * heading.sin(),
            self.command.vx * heading.sin() + self.command.vy * heading.cos(),
        );
        self.path_w += v_cmd * dt;
        self.heading_cmd += self.command.yaw_rate * dt;
        self.measure();
    }

    /// One policy step of the joint-space recipe: clipped offsets held for `ticks_per_step`
    /// physics steps of joint PD; then the recipe's post-step order: command resampling and
    /// heading, push, termination, reward, observation.
    fn step_joint(
        &mut self,
        raw_action: &[f32],
        global_transitions: u64,
        out: &mut StepOutput,
        observe: &mut impl FnMut(&Plant, f64),
    ) {
        let jc = self.cfg.env.joint.clone();
        let mut actions = [0.0; NJ];
        if let Err((channel, value)) =
            joint::clip_actions(raw_action, jc.clip_actions, &mut actions)
        {
            let name = format!(
                "{} {} offset",
                locoref_model::constants::PAPER_LEGS[channel / 3],
                locoref_model::constants::JOINT_KINDS[channel % 3]
            );
            self.refuse_step(out, channel, value, name);
            return;
        }
        let (default_q, last_qd) = {
            let js = self.joint.as_deref_mut().expect("joint driver");
            js.last_actions = js.actions;
            js.actions = actions;
            (js.default_q, js.last_qd)
        };
        let dt = self.cfg.controller.gait.dt;
        let noisy_feedback =
            self.cfg.env.noise.enabled && self.cfg.env.noise.on_controller_feedback;
        let mut fall = None;
        for _ in 0..self.cfg.env.ticks_per_step {
            self.begin_tick(global_transitions);
            let fb = if noisy_feedback {
                &self.measured
            } else {
                &self.plant.state
            };
            let tau = joint::pd_torques(&jc, &default_q, &actions, &fb.q, &fb.qd);
            fall = self.end_tick(&tau, dt, &mut *observe);
            if fall.is_some() {
                break;
            }
        }
        self.steps += 1;
        let policy_dt = dt * self.cfg.env.ticks_per_step as f64;
        // the recipe's post-physics callback: resampling, heading command, pushes
        let resample_every = (jc.commands.resampling_time / policy_dt).round().max(1.0) as u32;
        let sampled = self.joint.as_deref().is_some_and(|j| j.sampled);
        if sampled && self.steps.is_multiple_of(resample_every) {
            self.resample_joint_commands();
        }
        self.update_joint_yaw_command();
        let push_counter = {
            let js = self.joint.as_deref_mut().expect("joint driver");
            js.push_counter += 1;
            js.push_counter
        };
        if jc.push_interval > 0.0 && fall.is_none() {
            let every = (jc.push_interval / policy_dt).ceil().max(1.0) as u64;
            if push_counter.is_multiple_of(every) {
                let m = jc.max_push_vel_xy;
                let (vx, vy) = (self.rng.random_range(-m..=m), self.rng.random_range(-m..=m));
                let before_w = self.plant.sim.state().vel_w;
                self.plant.sim.set_base_velocity_xy_w(vx, vy);
                self.plant.sim.read_state(&mut self.plant.state);
                let dv_w = self.plant.state.vel_w - before_w;
                self.step_dv_b = Some(self.plant.state.quat_wb.inverse() * dv_w);
            }
        }
        // reward on the true state after the step
        self.plant.sim.read_state(&mut self.plant.state);
        let js = self.joint.as_deref_mut().expect("joint driver");
        self.plant.sim.leg_contacts(&mut js.contacts);
        let inputs = joint::JointRewardInputs {
            state: &self.plant.state,
            commands: js.commands,
            tau: self.last_tau,
            last_qd,
            actions: js.actions,
            last_actions: js.last_actions,
            dt: policy_dt,
            contacts: &js.contacts,
            soft_limits: &js.soft_limits,
            default_q: &js.default_q,
        };
        let (mut r, terms) = joint::reward(&jc, &inputs, &mut js.air);
        js.last_qd = self.plant.state.qd;
        for (o, &t) in out.reward_terms.iter_mut().zip(terms.iter()) {
            *o = t as f32;
        }
        if let Some(reason) = fall {
            let t = jc.reward.termination * policy_dt;
            r += t;
            out.reward_terms[JOINT_N_TERMS - 1] = t as f32;
            out.terminated = true;
            out.fall_reason = Some(reason);
        } else {
            out.truncated = self.time + 1e-9 >= self.cfg.env.time_limit;
        }
        out.reward = r as f32;
        self.end_step(out);
    }

    /// Refuses a step with a non-finite action entry: the error names the env and channel,
    /// the episode is truncated and reset.
    fn refuse_step(&mut self, out: &mut StepOutput, channel: usize, value: f32, name: String) {
        out.error = Some(EnvError::NonFiniteAction {
            env: self.id,
            channel,
            value,
            name,
        });
        out.reward = 0.0;
        out.reward_terms.fill(0.0);
        out.truncated = true;
        self.finish_episode(out);
    }

    /// The start of a tick: a due disturbance, and the end of a force pulse.
    fn begin_tick(&mut self, global_transitions: u64) {
        self.maybe_disturb(global_transitions);
        if self.pulse_ticks_left == Some(0) {
            self.plant.sim.set_base_force_w(&Vector3::zeros());
            self.pulse_ticks_left = None;
        }
    }

    /// The end of a tick: torques applied and the physics stepped, the observer called, the
    /// fall criteria checked.
    fn end_tick(
        &mut self,
        tau: &[f64; NJ],
        dt: f64,
        observe: &mut dyn FnMut(&Plant, f64),
    ) -> Option<FallReason> {
        self.apply_and_step(tau, dt);
        observe(&self.plant, self.time);
        self.plant.fall_reason(&self.cfg)
    }

    /// The end of a policy step: the return accumulated, the observation written, and the
    /// episode finished (auto-reset) if it ended.
    fn end_step(&mut self, out: &mut StepOutput) {
        out.disturbance_dv_b = self.step_dv_b.map(|d| [d.x as f32, d.y as f32, d.z as f32]);
        self.episode_return += out.reward as f64;
        self.write_observation();
        if out.terminated || out.truncated {
            self.finish_episode(out);
        } else {
            copy_into(&mut out.obs, &self.obs);
        }
    }

    fn finish_episode(&mut self, out: &mut StepOutput) {
        self.write_observation();
        copy_into(&mut out.final_obs, &self.obs);
        out.episode_length = self.steps;
        out.episode_return = self.episode_return as f32;
        let disturbed = self.disturbed_at;
        self.reset(&ResetOptions::default());
        self.ended_disturbed_at = disturbed;
        copy_into(&mut out.obs, &self.obs);
    }
}

/// Copies `src` into `dst`, resizing `dst` first if its length differs (a buffer sized for
/// its driver is never reallocated).
/// The structured policy's 54-D observation (Table II) from the state the controller reads:
/// command, body velocities, attitude, joints, scheduled contacts, feet relative to the base in
/// the body frame (from `snapshot`), mean swing phase, `height` and the nominal height.
pub fn write_structured_observation(
    command_vx: f64,
    s: &RobotState,
    height: f64,
    gait: &locoref_control::gait::GaitScheduler,
    snapshot: &locoref_control::DynamicsSnapshot,
    nominal_height: f64,
    o: &mut [f32],
) {
    assert_eq!(o.len(), OBS_DIM, "observation buffer length");
    let q_bw = s.quat_wb.inverse();
    let v_b = q_bw * s.vel_w;
    let rpy = s.rpy();
    o[0] = command_vx as f32;
    for k in 0..3 {
        o[1 + k] = v_b[k] as f32;
        o[4 + k] = s.omega_b[k] as f32;
        o[7 + k] = rpy[k] as f32;
    }
    for j in 0..NJ {
        o[10 + j] = s.q[j] as f32;
        o[22 + j] = s.qd[j] as f32;
    }
    for leg in 0..4 {
        o[34 + leg] = if gait.contact(leg) { 1.0 } else { 0.0 };
        let p_b = q_bw * (snapshot.foot_pos_w[leg] - s.pos_w);
        for k in 0..3 {
            o[38 + 3 * leg + k] = p_b[k] as f32;
        }
    }
    let sbar = gait.mean_swing_phase();
    let ang = 2.0 * std::f64::consts::PI * sbar;
    o[50] = ang.sin() as f32;
    o[51] = ang.cos() as f32;
    o[52] = height as f32;
    o[53] = nominal_height as f32;
}

fn copy_into(dst: &mut Vec<f32>, src: &[f32]) {
    if dst.len() != src.len() {
        dst.resize(src.len(), 0.0);
    }
    dst.copy_from_slice(src);
}

/// Runs one episode of `spec` in the controller-in-the-loop environment with the action from
/// `act(observation, action)` at every policy step (a trained policy supervising the backbone,
/// or driving the joints under `driver = "joint"`), and measures it like [`crate::episode::run_episode`]. `cfg` should be an
/// evaluation variant (the observation noise it sets is what the policy sees); the figures are
/// sampled at the policy rate, `observe(plant, t)` is called at the start (t = 0) and after
/// every 2 ms tick (as in [`crate::episode::run_episode_observed`]), the tick of a fall
/// included.
pub fn run_supervised_episode(
    model: &Go2Model,
    cfg: &SimConfig,
    spec: &crate::episode::EpisodeSpec,
    act: &mut dyn FnMut(&[f32], &mut [f32]),
    mut observe: impl FnMut(&Plant, f64),
) -> crate::episode::EpisodeResult {
    let mut cfg = cfg.clone();
    cfg.env.time_limit = spec.duration + 1.0;
    let mut env = LocoEnv::new(model, &cfg, 0, spec.seed);
    env.reset(&ResetOptions {
        command: Some(spec.command),
        disturbance: spec.disturbance.map(|d| ScheduledDisturbance {
            time: d.time,
            dv_b: d.dv_b,
            at_gait_cycles: None,
        }),
        theta0: Some(0.0),
    });
    let dt = cfg.controller.gait.dt * cfg.env.ticks_per_step as f64;
    let steps = (spec.duration / dt).round() as usize;
    let mut meter = crate::episode::EpisodeMeter::new(
        &env.plant.sim.state(),
        cfg.controller.body.nominal_height,
    );
    let mut out = StepOutput::default();
    let mut action = vec![0.0f32; env.action_dim()];
    let (mut done, mut fall) = (0usize, None);
    let mut end = env.plant.sim.state();
    observe(&env.plant, 0.0);
    for k in 0..steps {
        act(&env.obs, &mut action);
        env.step_observed(&action, 0, &mut out, &mut observe);
        done = k + 1;
        if out.error.is_some() {
            fall = Some(FallReason::NonFinite);
            break;
        }
        if out.terminated {
            fall = out.fall_reason;
            break;
        }
        let t = done as f64 * dt;
        end = env.plant.sim.state();
        if env.joint.is_some() {
            meter.sample(&end, &env.last_tau, true, t > spec.warmup);
        } else {
            let w = env.plant.backbone().wbic_output();
            meter.sample(&end, &w.tau, w.qp_ok, t > spec.warmup);
        }
        if out.truncated {
            break;
        }
    }
    let mut r = meter.finish(&end, done, dt, model.total_mass(), fall);
    r.disturbance_time = env.disturbed_at();
    r
}
