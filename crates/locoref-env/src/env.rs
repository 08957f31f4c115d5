//! One controller-in-the-loop environment (paper Sec. III-A): a 100 Hz policy step holds the
//! decoded action for five 2 ms ticks of scheduler + planner + WBIC + mj_step.

use crate::action::{channel_name, decode, sanitize, ACTION_DIM};
use crate::config::{DisturbanceMode, LocorefConfig};
use crate::episode::{FallReason, Plant};
use crate::reward::{self, RewardInputs, N_TERMS};
use locoref_control::types::{RobotState, NJ};
use locoref_control::Command;
use locoref_model::Go2Model;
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
    },
}

impl std::fmt::Display for EnvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EnvError::NonFiniteAction { env, channel, value } => write!(
                f,
                "env {env}: non-finite action {value} in channel {channel} ({}); step refused, episode reset",
                channel_name(*channel)
            ),
        }
    }
}

impl std::error::Error for EnvError {}

/// The result of one policy step of one environment.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// Observation after the step (after auto-reset: the new episode's first observation).
    pub obs: [f32; OBS_DIM],
    /// Reward of the step.
    pub reward: f32,
    /// The episode ended by a fall.
    pub terminated: bool,
    /// The episode ended by the time limit (or a refused step).
    pub truncated: bool,
    /// The observation at the end of the finished episode (valid when terminated/truncated).
    pub final_obs: [f32; OBS_DIM],
    /// Weighted reward terms of the step (Table III order).
    pub reward_terms: [f32; N_TERMS],
    /// Length of the finished episode in policy steps (valid when it ended).
    pub episode_length: u32,
    /// Return of the finished episode (valid when it ended).
    pub episode_return: f32,
    /// The fall criterion, if terminated.
    pub fall_reason: Option<FallReason>,
    /// A refused step's error.
    pub error: Option<EnvError>,
}

impl Default for StepOutput {
    fn default() -> Self {
        Self {
            obs: [0.0; OBS_DIM],
            reward: 0.0,
            terminated: false,
            truncated: false,
            final_obs: [0.0; OBS_DIM],
            reward_terms: [0.0; N_TERMS],
            episode_length: 0,
            episode_return: 0.0,
            fall_reason: None,
            error: None,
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
    cfg: LocorefConfig,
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
    pulse_until: f64,
    /// Time at which the episode's fixed disturbance was applied.
    disturbed_at: Option<f64>,
    /// The same for the episode the last step ended (cleared by the next step).
    ended_disturbed_at: Option<f64>,
    obs: [f32; OBS_DIM],
    mass: f64,
}

impl LocoEnv {
    /// Creates environment `id` seeded with `seed` and resets it.
    pub fn new(model: &Go2Model, cfg: &LocorefConfig, id: usize, seed: u64) -> Self {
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
            pulse_until: f64::NEG_INFINITY,
            disturbed_at: None,
            ended_disturbed_at: None,
            obs: [0.0; OBS_DIM],
            mass: model.total_mass(),
        };
        env.reset(&ResetOptions::default());
        if env.cfg.env.random_initial_time {
            // stagger the pool: the first episode starts part-way through its time limit
            env.time = env.rng.random_range(0.0..env.cfg.env.time_limit);
            env.set_disturbance(None);
        }
        env
    }

    /// Environment index.
    pub fn id(&self) -> usize {
        self.id
    }

    /// The current observation.
    pub fn observation(&self) -> &[f32; OBS_DIM] {
        &self.obs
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
        self.disturbed_at = None;
        self.next_disturbance = match opts.disturbance {
            Some(d) if d.at_gait_cycles.is_some() => f64::NEG_INFINITY,
            Some(d) => d.time,
            None if cfg.env.disturbance.enabled => cfg.env.disturbance.interval,
            None => f64::INFINITY,
        };
        self.pulse_until = f64::NEG_INFINITY;
        self.measure();
        self.write_observation();
    }

    /// Reads the true state, applies measurement noise and evaluates the dynamics snapshot the
    /// next controller tick and the observation use.
    fn measure(&mut self) {
        self.plant.sim.read_state(&mut self.plant.state);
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
        let feedback = if n.enabled && n.on_controller_feedback {
            &self.measured
        } else {
            &self.plant.state
        };
        self.plant
            .dynamics
            .evaluate(feedback, &mut self.plant.snapshot);
    }

    fn write_observation(&mut self) {
        let s = &self.measured;
        let o = &mut self.obs;
        let q_bw = s.quat_wb.inverse();
        let v_b = q_bw * s.vel_w;
        let rpy = s.rpy();
        o[0] = self.command.vx as f32;
        for k in 0..3 {
            o[1 + k] = v_b[k] as f32;
            o[4 + k] = s.omega_b[k] as f32;
            o[7 + k] = rpy[k] as f32;
        }
        for j in 0..NJ {
            o[10 + j] = s.q[j] as f32;
            o[22 + j] = s.qd[j] as f32;
        }
        let gait = self.plant.backbone().gait();
        for leg in 0..4 {
            o[34 + leg] = if gait.contact(leg) { 1.0 } else { 0.0 };
            let p_b = q_bw * (self.plant.snapshot.foot_pos_w[leg] - s.pos_w);
            for k in 0..3 {
                o[38 + 3 * leg + k] = p_b[k] as f32;
            }
        }
        let sbar = gait.mean_swing_phase();
        let ang = 2.0 * std::f64::consts::PI * sbar;
        o[50] = ang.sin() as f32;
        o[51] = ang.cos() as f32;
        o[52] = self.plant.state.pos_w.z as f32;
        o[53] = self.cfg.controller.body.nominal_height as f32;
    }

    fn maybe_disturb(&mut self, global_transitions: u64) {
        if self.time + 1e-9 < self.next_disturbance {
            return;
        }
        let dcfg = &self.cfg.env.disturbance;
        let dv_b = if let Some(d) = self.fixed_disturbance {
            if let Some(c) = d.at_gait_cycles {
                if self.plant.backbone().gait().progress() + 1e-9 < c {
                    return;
                }
            }
            self.next_disturbance = f64::INFINITY;
            self.disturbed_at = Some(self.time);
            Some(d.dv_b)
        } else {
            self.next_disturbance += dcfg.interval;
            if self.rng.random_bool(dcfg.skip_probability) {
                None
            } else {
                let ceiling = dcfg.ceiling(global_transitions);
                let upper = self.rng.random_bool(dcfg.upper_half_probability);
                let u: f64 = self.rng.random_range(0.0..=1.0);
                let mag = if upper {
                    ceiling * (0.5 + 0.5 * u)
                } else {
                    ceiling * 0.5 * u
                };
                let dir = self.rng.random_range(0..6usize);
                let mut e = Vector3::zeros();
                e[dir / 2] = if dir % 2 == 0 { 1.0 } else { -1.0 };
                Some(e * mag)
            }
        };
        if let Some(dv_b) = dv_b {
            match dcfg.mode {
                DisturbanceMode::VelocityJump => self.plant.sim.apply_velocity_change_b(&dv_b),
                DisturbanceMode::ForcePulse => {
                    let dv_w = self.plant.state.quat_wb * dv_b;
                    let f_w = dv_w * (self.mass / dcfg.pulse_duration);
                    self.plant.sim.set_base_force_w(&f_w);
                    self.pulse_until = self.time + dcfg.pulse_duration;
                }
            }
        }
    }

    /// One policy step with a raw action (25 entries); `global_transitions` sets the
    /// disturbance curriculum. Auto-resets when the episode ends.
    pub fn step(&mut self, raw_action: &[f32], global_transitions: u64, out: &mut StepOutput) {
        self.ended_disturbed_at = None;
        out.error = None;
        out.fall_reason = None;
        out.terminated = false;
        out.truncated = false;
        let mut action = [0.0; ACTION_DIM];
        if let Err(e) = sanitize(raw_action, &self.cfg.env.ablations, &mut action) {
            out.error = Some(EnvError::NonFiniteAction {
                env: self.id,
                channel: e.channel,
                value: e.value,
            });
            out.reward = 0.0;
            out.reward_terms = [0.0; N_TERMS];
            out.truncated = true;
            self.finish_episode(out);
            return;
        }
        self.prev_action = self.action;
        self.action = action;
        self.refs = decode(&action);
        let dt = self.cfg.controller.gait.dt;
        let mut fall = None;
        for _ in 0..self.cfg.env.ticks_per_step {
            self.maybe_disturb(global_transitions);
            if self.time >= self.pulse_until && self.pulse_until > f64::NEG_INFINITY {
                self.plant.sim.set_base_force_w(&Vector3::zeros());
                self.pulse_until = f64::NEG_INFINITY;
            }
            let tau = self
                .plant
                .control(&self.measured, &self.command, &self.refs);
            self.plant.sim.set_torques(&tau);
            self.plant.sim.step();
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
            if let Some(r) = self.plant.fall_reason(&self.cfg) {
                fall = Some(r);
                break;
            }
        }
        self.steps += 1;
        let truth = &self.plant.state;
        if let Some(r) = fall {
            out.reward = self.cfg.env.fall_reward as f32;
            out.reward_terms = [0.0; N_TERMS];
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
        self.episode_return += out.reward as f64;
        self.write_observation();
        if out.terminated || out.truncated {
            self.finish_episode(out);
        } else {
            out.obs = self.obs;
        }
    }

    fn finish_episode(&mut self, out: &mut StepOutput) {
        self.write_observation();
        out.final_obs = self.obs;
        out.episode_length = self.steps;
        out.episode_return = self.episode_return as f32;
        let disturbed = self.disturbed_at;
        self.reset(&ResetOptions::default());
        self.ended_disturbed_at = disturbed;
        out.obs = self.obs;
    }
}

/// Runs one episode of `spec` in the controller-in-the-loop environment with the 25-D action
/// from `act(observation, action)` at every 100 Hz policy step (a trained policy supervising
/// the backbone), and measures it like [`crate::episode::run_episode`]. `cfg` should be an
/// evaluation variant (the observation noise it sets is what the policy sees); the figures are
/// sampled at the policy rate, `observe(plant, t)` is called after every policy step.
pub fn run_supervised_episode(
    model: &Go2Model,
    cfg: &LocorefConfig,
    spec: &crate::episode::EpisodeSpec,
    act: &mut dyn FnMut(&[f32; OBS_DIM], &mut [f32; ACTION_DIM]),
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
    let mut action = [0.0f32; ACTION_DIM];
    let (mut done, mut fall) = (0usize, None);
    let mut end = env.plant.sim.state();
    for k in 0..steps {
        act(&env.obs, &mut action);
        env.step(&action, 0, &mut out);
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
        observe(&env.plant, t);
        end = env.plant.sim.state();
        let w = env.plant.backbone().wbic_output();
        meter.sample(&end, &w.tau, w.qp_ok, t > spec.warmup);
        if out.truncated {
            break;
        }
    }
    meter.finish(&end, done, dt, model.total_mass(), fall)
}
