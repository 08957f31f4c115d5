//! One controller-in-the-loop environment (paper Sec. III-A): a 100 Hz policy step holds the
//! decoded action for `ticks_per_step` 2 ms ticks of controller + mj_step. [`LocoEnv`] runs the
//! step: the [`World`] (plant, ticks, disturbances, noise, termination) and an
//! [`ActionInterface`] (what the action means, what the policy observes and is rewarded for).

mod supervised;

pub use crate::interface::structured::{write_structured_observation, OBS_DIM, OBS_LAYOUT};
pub use crate::interface::{action_dim, obs_dim, policy_driver, reward_term_names};
pub use crate::world::{ResetOptions, ScheduledDisturbance, World};
pub use supervised::run_supervised_episode;

use crate::config::{Driver, EnvConfig, SimConfig};
use crate::episode::{FallReason, Plant};
use crate::estimation::Estimation;
use crate::interface::{ActionInterface, Interface, MeteredTorques, RefusedAction};
use locoref_control::types::{RobotState, NJ};
use locoref_control::Command;
use locoref_model::Go2Model;
use rand::Rng;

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

/// One controller-in-the-loop Go2 environment: a [`World`] driven through an action
/// [`Interface`].
///
/// A clone is a snapshot: simulator, controller, noise RNG and episode bookkeeping are all
/// copied, so stepping the clone with the same actions reproduces the original bit for bit.
#[derive(Clone)]
pub struct LocoEnv {
    world: World,
    interface: Interface,
    /// The current observation (the interface's dimension).
    obs: Vec<f32>,
}

impl LocoEnv {
    /// Creates environment `id` seeded with `seed` and resets it.
    pub fn new(model: &Go2Model, cfg: &SimConfig, id: usize, seed: u64) -> Self {
        let interface = Interface::new(model, cfg);
        let mut env = Self {
            world: World::new(model, cfg, id, seed, interface.uses_dynamics_snapshot()),
            obs: vec![0.0; interface.dims().obs],
            interface,
        };
        env.restart();
        env
    }

    /// Re-seeds the environment's random stream (initial states, commands, noise,
    /// disturbances); the next [`reset`](Self::reset) or [`restart`](Self::restart) draws from it.
    pub fn reseed(&mut self, seed: u64) {
        self.world.reseed(seed);
    }

    /// Starts afresh as a newly constructed environment does: a reset, and with
    /// `env.random_initial_time` the first episode starts part-way through its time limit
    /// (a staggered pool).
    pub fn restart(&mut self) {
        self.reset(&ResetOptions::default());
        if self.world.cfg.env.random_initial_time {
            self.world.time = self
                .world
                .rng
                .random_range(0.0..self.world.cfg.env.time_limit);
            self.world.set_disturbance(None);
        }
    }

    /// Replaces the per-step environment parameters (reward weights, noise, commands, ...;
    /// a training stage switch). The driver cannot change: that needs a new environment.
    pub fn set_env_config(&mut self, env: &EnvConfig) -> Result<(), String> {
        let current = &self.world.cfg.env;
        if env.driver != current.driver {
            return Err(format!(
                "env.driver cannot change on a running environment ({:?} → {:?})",
                current.driver, env.driver
            ));
        }
        if (env.state, &env.sensors, &env.estimator)
            != (current.state, &current.sensors, &current.estimator)
        {
            return Err(
                "env.state, env.sensors and env.estimator cannot change on a running \
                 environment"
                    .into(),
            );
        }
        self.world.cfg.env = env.clone();
        Ok(())
    }

    /// The configuration this environment runs with.
    pub fn config(&self) -> &SimConfig {
        &self.world.cfg
    }

    /// Environment index.
    pub fn id(&self) -> usize {
        self.world.id
    }

    /// The world (plant, clock, command, measurement) for inspection.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The action interface this environment runs.
    pub fn interface(&self) -> &Interface {
        &self.interface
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
        self.interface.dims().action
    }

    /// Torques applied at the last physics step (N·m, paper joint order), for any driver.
    pub fn applied_torques(&self) -> &[f64; NJ] {
        &self.world.last_tau
    }

    /// The torques an episode meter records for the last tick: the WBIC's with its QP status
    /// under the backbone, the applied ones under joint PD.
    pub fn metered_torques(&self) -> MeteredTorques<'_> {
        self.interface.metered_torques(&self.world)
    }

    /// The joint-space policy's current (v_x, v_y, ω_z) command, when that driver runs.
    pub fn joint_commands(&self) -> Option<[f64; 3]> {
        self.interface.as_joint_space().map(|j| j.commands())
    }

    /// The episode's command.
    pub fn command(&self) -> Command {
        self.world.command
    }

    /// Time since the episode started (s).
    pub fn time(&self) -> f64 {
        self.world.time
    }

    /// When the episode's fixed disturbance ([`ResetOptions::disturbance`]) was applied (s), if
    /// it has been; right after a step that ended an episode (and auto-reset), that episode's.
    pub fn disturbed_at(&self) -> Option<f64> {
        self.world.disturbed_at.or(self.world.ended_disturbed_at)
    }

    /// The plant (simulation, dynamics, controller) for inspection.
    pub fn plant(&self) -> &Plant {
        &self.world.plant
    }

    /// Mutable plant access (tests, tools).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.world.plant
    }

    /// Replaces the episode's fixed disturbance (as [`ResetOptions::disturbance`] would have set
    /// it); `None` leaves training disturbances to the schedule, if enabled. Used to branch one
    /// pre-disturbance snapshot into several disturbance conditions.
    pub fn set_disturbance(&mut self, disturbance: Option<ScheduledDisturbance>) {
        self.world.set_disturbance(disturbance);
    }

    /// Starts a new episode: randomized pose and joints, sampled command and friction, the
    /// interface's episode state.
    pub fn reset(&mut self, opts: &ResetOptions) {
        self.world.begin_episode(opts);
        self.interface
            .reset(&mut self.world, opts.command.is_none());
        self.world.finish_reset();
        self.write_observation();
    }

    /// This episode's draw of `[env.domain]` (payload, latency, motors).
    pub fn episode_domain(&self) -> &crate::domain::EpisodeDomain {
        &self.world.domain
    }

    /// The sensors and the estimator, when `env.state = "estimated"` and this episode reads
    /// them (not one of `env.truth_share`'s noisy-truth episodes).
    pub fn estimation(&self) -> Option<&Estimation> {
        self.world
            .estimation
            .as_deref()
            .filter(|_| self.world.reads_estimate())
    }

    /// The state the controller and the policy read (noisy truth or the estimate).
    pub fn measured_state(&self) -> &RobotState {
        &self.world.measured
    }

    fn write_observation(&mut self) {
        self.interface.observe(&self.world, &mut self.obs);
    }

    /// One policy step with a raw action (the interface's dimension); `global_transitions`
    /// sets the disturbance curriculum. Auto-resets when the episode ends.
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
        self.world.ended_disturbed_at = None;
        self.world.step_dv_b = None;
        self.world.global_transitions = global_transitions;
        out.error = None;
        out.disturbance_dv_b = None;
        out.fall_reason = None;
        out.terminated = false;
        out.truncated = false;
        out.reward_terms
            .resize(self.interface.dims().reward_terms.len(), 0.0);
        if let Err(refused) = self.interface.decode(raw_action, &self.world) {
            self.refuse_step(out, refused);
            return;
        }
        let dt = self.world.cfg.controller.gait.dt;
        let mut fall = None;
        for _ in 0..self.world.cfg.env.ticks_per_step {
            self.world.begin_tick(global_transitions);
            let tau = self.interface.torques(&mut self.world);
            fall = self.world.end_tick(&tau, dt, &mut observe);
            if fall.is_some() {
                break;
            }
        }
        self.world.steps += 1;
        out.reward = self
            .interface
            .finish_step(&mut self.world, fall, &mut out.reward_terms);
        match fall {
            Some(reason) => {
                out.terminated = true;
                out.fall_reason = Some(reason);
            }
            None => out.truncated = self.world.time_is_up(),
        }
        self.end_step(out);
    }

    /// Refuses a step with a non-finite action entry: the error names the env and channel,
    /// the episode is truncated and reset.
    fn refuse_step(&mut self, out: &mut StepOutput, refused: RefusedAction) {
        out.error = Some(EnvError::NonFiniteAction {
            env: self.world.id,
            channel: refused.channel,
            value: refused.value,
            name: refused.name,
        });
        out.reward = 0.0;
        out.reward_terms.fill(0.0);
        out.truncated = true;
        self.finish_episode(out);
    }

    /// The end of a policy step: the return accumulated, the observation written, and the
    /// episode finished (auto-reset) if it ended.
    fn end_step(&mut self, out: &mut StepOutput) {
        out.disturbance_dv_b = self
            .world
            .step_dv_b
            .map(|d| [d.x as f32, d.y as f32, d.z as f32]);
        self.world.episode_return += out.reward as f64;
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
        out.episode_length = self.world.steps;
        out.episode_return = self.world.episode_return as f32;
        let disturbed = self.world.disturbed_at;
        self.reset(&ResetOptions::default());
        self.world.ended_disturbed_at = disturbed;
        copy_into(&mut out.obs, &self.obs);
    }
}

/// Copies `src` into `dst`, resizing `dst` first if its length differs (a buffer sized for
/// its driver is never reallocated).
fn copy_into(dst: &mut Vec<f32>, src: &[f32]) {
    if dst.len() != src.len() {
        dst.resize(src.len(), 0.0);
    }
    dst.copy_from_slice(src);
}
