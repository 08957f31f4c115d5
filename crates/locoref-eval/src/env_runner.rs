#![allow(clippy::needless_range_loop)]
//! The simulation side of the protocol: episodes of a controller in the controller-in-the-loop
//! environment (evaluation configuration: no friction randomization, no training disturbances,
//! observation noise as in training), one instantaneous velocity change per episode.

use crate::grid::CellSpec;
use crate::recovery::{MotionSample, RecoveryConfig, RecoveryMeter};
use crate::runner::{EpisodeOutcome, EpisodeRunner};
use crate::stats::NominalRecord;
use locoref_control::Command;
use locoref_env::env::{LocoEnv, ResetOptions, ScheduledDisturbance, StepOutput};
use locoref_env::episode::Plant;
use locoref_model::Go2Model;
use locoref_rl::LocorefConfig;
use locoref_rl::Policy;
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// Protocol constants of Sec. III-C.
#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    /// Mean forward command (m/s).
    pub vx: f64,
    /// Half-width of the uniform forward-command range (m/s).
    pub vx_half_width: f64,
    /// Gait cycles before the onset window.
    pub settle_cycles: f64,
    /// Post-disturbance survival window (s).
    pub window: f64,
}

impl Default for Protocol {
    fn default() -> Self {
        Self {
            vx: 0.8,
            vx_half_width: 0.05,
            settle_cycles: 3.0,
            window: 5.5,
        }
    }
}

/// Which controller drives the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerKind {
    /// The model-based backbone: the zero structured action.
    Backbone,
    /// The MPC+WBIC baseline (env driver "mpc").
    Mpc,
    /// A trained structured-reference policy (deterministic mean action, its normalizer).
    Policy,
}

impl ControllerKind {
    /// Display name.
    pub fn name(&self) -> &'static str {
        match self {
            ControllerKind::Backbone => "backbone",
            ControllerKind::Mpc => "mpc_wbic",
            ControllerKind::Policy => "policy",
        }
    }
}

/// When the disturbance of an episode arrives (Sec. III-C: "onset is sampled over gait phase
/// after three cycles").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnsetRule {
    /// By the clock at the neutral cadence: `settle_cycles · T + u · T`, T = 0.4 s. Exact for
    /// controllers whose scheduler never changes its rate (backbone, MPC+WBIC).
    Clock,
    /// By the controller's own scheduler: the first tick at which its gait has progressed
    /// `settle_cycles + u` cycles (u uniform), so a policy that changes cadence is pushed after
    /// three of its own cycles at a uniformly drawn phase.
    GaitCycles,
}

/// The outcome of an episode whose policy produced a non-finite action: a failure (the
/// environment refuses the step), never a survival.
fn non_finite_failure(time: f64) -> EpisodeOutcome {
    EpisodeOutcome {
        survived: false,
        fall_reason: Some("non_finite_action".into()),
        fall_time: Some(time),
        recovery: None,
    }
}

/// The outcome of an episode whose controller never reached the onset phase within the time
/// limit (its scheduler stalled): counted as a failure, since it was never tested.
fn no_onset_failure(time: f64) -> EpisodeOutcome {
    EpisodeOutcome {
        survived: false,
        fall_reason: Some("no_onset".into()),
        fall_time: Some(time),
        recovery: None,
    }
}

/// Onset of one episode: the clock time at the neutral cadence and the scheduler-cycle target.
#[derive(Debug, Clone, Copy)]
struct Onset {
    time: f64,
    cycles: f64,
}

/// The base's motion in the true state at time `t` (for the recovery measures).
fn motion_sample(plant: &Plant, t: f64) -> MotionSample {
    let s = plant.sim.state();
    let yaw = s.rpy().z;
    MotionSample {
        t,
        pos_xy_w: [s.pos_w.x, s.pos_w.y],
        yaw,
        forward_speed: yaw.cos() * s.vel_w.x + yaw.sin() * s.vel_w.y,
        yaw_rate: (s.quat_wb * s.omega_b).z,
    }
}

/// The outcome of an episode that completed its window.
const SURVIVED: EpisodeOutcome = EpisodeOutcome {
    survived: true,
    fall_reason: None,
    fall_time: None,
    recovery: None,
};

/// The pre-disturbance part of one episode: the environment at the last policy step before
/// onset (or the fall that ended the episode before it).
struct Prefix {
    env: LocoEnv,
    onset: Onset,
    early_fall: Option<EpisodeOutcome>,
}

/// Runs protocol episodes of one controller.
///
/// Episode seeds do not depend on the cell ([`crate::grid::episode_seed`]), so the part of an
/// episode before the disturbance is the same in every cell. With prefix sharing on (the
/// default) it is simulated once per seed, kept as a snapshot, and each cell continues from a
/// clone of it — bit-identical to simulating the whole episode, about a quarter fewer ticks.
pub struct EnvRunner {
    model: Go2Model,
    cfg: LocorefConfig,
    controller: ControllerKind,
    protocol: Protocol,
    policy: Option<Policy>,
    share_prefix: bool,
    onset_rule: OnsetRule,
    recovery: Option<RecoveryConfig>,
    prefixes: Mutex<HashMap<u64, Arc<OnceLock<Prefix>>>>,
}

impl EnvRunner {
    /// A runner over `cfg` switched to its evaluation variant.
    ///
    /// # Panics
    /// For [`ControllerKind::Policy`], which needs [`EnvRunner::with_policy`].
    pub fn new(model: &Go2Model, cfg: &LocorefConfig, controller: ControllerKind) -> Self {
        assert!(
            controller != ControllerKind::Policy,
            "a policy runner is built with EnvRunner::with_policy"
        );
        Self::build(model, cfg, controller, None)
    }

    /// A runner of a trained policy over `cfg` (its training config: the ablation masks stay
    /// in force), switched to the evaluation variant.
    pub fn with_policy(model: &Go2Model, cfg: &LocorefConfig, policy: Policy) -> Self {
        Self::build(model, cfg, ControllerKind::Policy, Some(policy))
    }

    fn build(
        model: &Go2Model,
        cfg: &LocorefConfig,
        controller: ControllerKind,
        policy: Option<Policy>,
    ) -> Self {
        let mut cfg = cfg.clone();
        cfg.env = cfg.env.for_evaluation();
        cfg.terrain = cfg.terrain.for_evaluation();
        use locoref_env::config::Driver;
        cfg.env.driver = match controller {
            ControllerKind::Backbone => Driver::Structured,
            // a policy keeps its own interface: the structured action or joint offsets
            ControllerKind::Policy => locoref_env::env::policy_driver(cfg.env.driver),
            ControllerKind::Mpc => Driver::Mpc,
        };
        let joint = cfg.env.driver == Driver::Joint;
        Self {
            model: model.clone(),
            cfg,
            controller,
            protocol: Protocol::default(),
            policy,
            share_prefix: true,
            // only a policy can change the cadence; fixed-cadence controllers keep the clock
            // rule, which is the same onset for them
            onset_rule: match controller {
                // the joint-space policy has no scheduler: an external 0.4 s phase clock
                ControllerKind::Policy if joint => OnsetRule::Clock,
                ControllerKind::Policy => OnsetRule::GaitCycles,
                ControllerKind::Backbone | ControllerKind::Mpc => OnsetRule::Clock,
            },
            recovery: None,
            prefixes: Mutex::new(HashMap::new()),
        }
    }

    /// Turns sharing of the pre-disturbance prefix across cells on (default) or off; results
    /// are identical either way, only the work differs.
    pub fn with_prefix_sharing(mut self, on: bool) -> Self {
        self.share_prefix = on;
        self
    }

    /// Overrides the onset rule (default: [`OnsetRule::GaitCycles`] for a policy, the clock
    /// otherwise).
    pub fn with_onset_rule(mut self, rule: OnsetRule) -> Self {
        self.onset_rule = rule;
        self
    }

    /// Measures the return to the commanded motion in every surviving episode (`None`: off,
    /// the default; survival alone).
    pub fn with_recovery(mut self, recovery: Option<RecoveryConfig>) -> Self {
        self.recovery = recovery;
        self
    }

    /// The recovery measurement in force, if any.
    pub fn recovery(&self) -> Option<RecoveryConfig> {
        self.recovery
    }

    /// The onset rule in force.
    pub fn onset_rule(&self) -> OnsetRule {
        self.onset_rule
    }

    /// Number of pre-disturbance snapshots currently held.
    pub fn cached_prefixes(&self) -> usize {
        self.prefixes
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .len()
    }

    /// Drops the held pre-disturbance snapshots (their memory).
    pub fn clear_prefixes(&self) {
        self.prefixes
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clear();
    }

    /// The protocol constants its episodes follow (command range, settling, window).
    pub fn protocol(&self) -> &Protocol {
        &self.protocol
    }

    /// The evaluation configuration the episodes run with.
    pub fn config(&self) -> &LocorefConfig {
        &self.cfg
    }

    fn cycle_time(&self) -> f64 {
        let g = &self.cfg.controller.gait;
        g.dt / g.nominal_phase_increment
    }

    /// Sets up an episode: command 0.8 ± 0.05 m/s, onset uniform over one gait cycle after
    /// three cycles (the backbone's own scheduler; neutral cadence gives a 0.4 s cycle).
    fn episode(
        &self,
        seed: u64,
        dv_b: Option<Vector3<f64>>,
        min_duration: f64,
    ) -> (LocoEnv, Onset) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let p = &self.protocol;
        let vx = p.vx + rng.random_range(-1.0..=1.0) * p.vx_half_width;
        let cycle = self.cycle_time();
        let u = rng.random_range(0.0..cycle);
        let onset = Onset {
            time: p.settle_cycles * cycle + u,
            cycles: p.settle_cycles + u / cycle,
        };
        let mut cfg = self.cfg.clone();
        cfg.env.time_limit = match self.onset_rule {
            OnsetRule::Clock => (onset.time + p.window).max(min_duration) + 1.0,
            // room for a scheduler running at a quarter of the neutral rate
            OnsetRule::GaitCycles => {
                (4.0 * (p.settle_cycles + 1.0) * cycle + p.window).max(min_duration) + 1.0
            }
        };
        let mut env = LocoEnv::new(&self.model, &cfg, 0, rng.random());
        env.reset(&ResetOptions {
            command: Some(Command {
                vx,
                vy: 0.0,
                yaw_rate: 0.0,
            }),
            disturbance: dv_b.map(|dv_b| self.disturbance(&onset, dv_b)),
            theta0: Some(0.0),
        });
        (env, onset)
    }

    /// The scheduled disturbance of `onset` under the runner's rule.
    fn disturbance(&self, onset: &Onset, dv_b: Vector3<f64>) -> ScheduledDisturbance {
        ScheduledDisturbance {
            time: onset.time,
            dv_b,
            at_gait_cycles: (self.onset_rule == OnsetRule::GaitCycles).then_some(onset.cycles),
        }
    }

    /// The disturbance of a cell (`None`: undisturbed). Under the scheduler rule an undisturbed
    /// cell gets a zero velocity change, which marks its window's start without changing it.
    fn cell_disturbance(&self, onset: &Onset, cell: &CellSpec) -> Option<ScheduledDisturbance> {
        match (cell.direction, self.onset_rule) {
            (Some(_), _) => Some(self.disturbance(onset, Vector3::from(cell.dv_b()))),
            (None, OnsetRule::GaitCycles) => Some(self.disturbance(onset, Vector3::zeros())),
            (None, OnsetRule::Clock) => None,
        }
    }

    /// True once `env` has simulated the survival window after its onset.
    fn window_done(&self, env: &LocoEnv, onset: &Onset) -> bool {
        let t = env.time();
        match self.onset_rule {
            OnsetRule::Clock => t + 1e-9 >= onset.time + self.protocol.window,
            OnsetRule::GaitCycles => env
                .disturbed_at()
                .is_some_and(|t0| t + 1e-9 >= t0 + self.protocol.window),
        }
    }

    /// The outcome of an episode whose window loop ended without a fall: survived, or under
    /// the scheduler rule a failure if the onset never came.
    fn finished(&self, env: &LocoEnv) -> EpisodeOutcome {
        if self.onset_rule == OnsetRule::GaitCycles && env.disturbed_at().is_none() {
            no_onset_failure(env.time())
        } else {
            SURVIVED
        }
    }

    /// The controller's action for the env's current (noisy) observation; `policy` is this
    /// episode's copy of the policy (its buffers are mutable).
    fn action(env: &LocoEnv, policy: &mut Option<Policy>, a: &mut Vec<f32>) {
        a.resize(env.action_dim(), 0.0);
        // The backbone is the zero action; the MPC baseline ignores the action.
        match policy {
            Some(p) => p.act(env.observation(), a),
            None => a.fill(0.0),
        }
    }

    /// Five undisturbed full trajectories' nominal characteristics (speed, torque RMS,
    /// mechanical power, CoT_abs = ∫Σ|τ q̇|dt / (m g D_xy)) over `duration` seconds; power is
    /// sampled at every 100 Hz policy step.
    pub fn nominal(&self, episodes: u32, duration: f64, base_seed: u64) -> Vec<NominalRecord> {
        self.nominal_commanded(episodes, duration, base_seed)
            .into_iter()
            .map(|(r, _)| r)
            .collect()
    }

    /// The commanded forward speed v_x (m/s) of each of [`EnvRunner::nominal`]'s trials (the
    /// command is drawn from the trial's seed alone, whatever the controller).
    pub fn nominal_commands(&self, episodes: u32, duration: f64, base_seed: u64) -> Vec<f64> {
        (0..episodes)
            .map(|i| {
                let (env, _) = self.episode(
                    crate::grid::splitmix64(base_seed ^ i as u64),
                    None,
                    duration,
                );
                env.command().vx
            })
            .collect()
    }

    /// [`EnvRunner::nominal`] with each trial's commanded forward speed v_x (m/s), drawn from
    /// the protocol's command range by the trial's seed.
    pub fn nominal_commanded(
        &self,
        episodes: u32,
        duration: f64,
        base_seed: u64,
    ) -> Vec<(NominalRecord, f64)> {
        (0..episodes)
            .map(|i| {
                let (mut env, _) = self.episode(
                    crate::grid::splitmix64(base_seed ^ i as u64),
                    None,
                    duration,
                );
                let commanded_vx = env.command().vx;
                let mass = self.model.total_mass();
                let start = env.plant().sim.state().pos_w;
                let mut out = StepOutput::for_driver(self.cfg.env.driver);
                let mut policy = self.policy.clone();
                let mut a = Vec::new();
                let (mut tau_sq, mut power, mut n, mut vx) = (0.0, 0.0, 0usize, 0.0);
                let mut fell = false;
                let dt_step = self.cfg.controller.gait.dt * self.cfg.env.ticks_per_step as f64;
                let steps = (duration / dt_step).round() as usize;
                for _ in 0..steps {
                    Self::action(&env, &mut policy, &mut a);
                    env.step(&a, 0, &mut out);
                    let s = env.plant().sim.state();
                    let tau = *env.metered_torques().tau;
                    for j in 0..12 {
                        tau_sq += tau[j] * tau[j];
                        power += (tau[j] * s.qd[j]).abs();
                    }
                    let yaw = s.rpy().z;
                    vx += (UnitQuaternion::from_euler_angles(0.0, 0.0, yaw).inverse() * s.vel_w).x;
                    n += 1;
                    if out.terminated || out.truncated {
                        // a fall, or a refused (non-finite) action, which the grid counts as one
                        fell = out.terminated || out.error.is_some();
                        break;
                    }
                }
                let end = env.plant().sim.state().pos_w;
                let dist = (end - start).xy().norm();
                let record = NominalRecord {
                    controller: self.controller.name().to_string(),
                    episode: i,
                    forward_speed: vx / n.max(1) as f64,
                    torque_rms: (tau_sq / (12 * n.max(1)) as f64).sqrt(),
                    mean_abs_power: power / n.max(1) as f64,
                    cost_of_transport: power * dt_step / (mass * 9.81 * dist.max(1e-9)),
                    fell,
                };
                (record, commanded_vx)
            })
            .collect()
    }
}

impl EnvRunner {
    fn policy_dt(&self) -> f64 {
        self.cfg.controller.gait.dt * self.cfg.env.ticks_per_step as f64
    }

    /// Simulates `env` until `until` holds or a fall: the fall's outcome (a non-finite action
    /// counts as one), or `None` when the condition was reached (or the episode was truncated).
    fn advance(
        &self,
        env: &mut LocoEnv,
        policy: &mut Option<Policy>,
        until: impl Fn(&LocoEnv) -> bool,
    ) -> Option<EpisodeOutcome> {
        self.advance_observed(env, policy, until, &mut |_, _, _| {})
    }

    /// [`advance`](Self::advance), calling `observe(plant, raw action, t)` after every tick.
    fn advance_observed(
        &self,
        env: &mut LocoEnv,
        policy: &mut Option<Policy>,
        until: impl Fn(&LocoEnv) -> bool,
        observe: &mut impl FnMut(&Plant, &[f32], f64),
    ) -> Option<EpisodeOutcome> {
        let mut out = StepOutput::for_driver(self.cfg.env.driver);
        let mut a = Vec::new();
        while !until(env) {
            Self::action(env, policy, &mut a);
            let t = env.time();
            env.step_observed(&a, 0, &mut out, |p, t| observe(p, &a, t));
            if out.error.is_some() {
                return Some(non_finite_failure(t));
            }
            if out.terminated {
                return Some(EpisodeOutcome {
                    survived: false,
                    fall_reason: out.fall_reason.map(|r| format!("{r:?}").to_lowercase()),
                    fall_time: Some(out.episode_length as f64 * self.policy_dt()),
                    recovery: None,
                });
            }
            if out.truncated {
                break;
            }
        }
        None
    }

    /// Runs the episode of `seed` up to the last policy step that ends before onset, so the
    /// disturbance (applied at tick resolution) falls inside the branch's first step.
    fn prefix(&self, seed: u64) -> Prefix {
        let (mut env, onset) = self.episode(seed, None, 0.0);
        let mut policy = self.policy.clone();
        let step = self.policy_dt();
        let early_fall = match self.onset_rule {
            OnsetRule::Clock => self.advance(&mut env, &mut policy, |e| {
                e.time() + step + 1e-9 >= onset.time
            }),
            OnsetRule::GaitCycles => {
                // stop while even the fastest cadence cannot reach the onset in the next step
                let g = &self.cfg.controller.gait;
                let reach = g.max_phase_increment() * self.cfg.env.ticks_per_step as f64;
                self.advance(&mut env, &mut policy, |e| {
                    e.plant().backbone().gait().progress() + reach + 1e-9 >= onset.cycles
                })
            }
        };
        Prefix {
            env,
            onset,
            early_fall,
        }
    }

    /// Simulates the survival window of `env` (its disturbance set) to its end or a fall; with
    /// recovery on, a survivor's outcome carries its recovery record.
    fn window(
        &self,
        env: &mut LocoEnv,
        policy: &mut Option<Policy>,
        onset: &Onset,
    ) -> EpisodeOutcome {
        let Some(rc) = self.recovery else {
            return self
                .advance(env, policy, |e| self.window_done(e, onset))
                .unwrap_or_else(|| self.finished(env));
        };
        let mut meter = RecoveryMeter::new(rc, self.cfg.controller.gait.dt, env.command().vx);
        // the samples of one policy step and the state before it (allocated once)
        let mut step: Vec<MotionSample> = Vec::with_capacity(self.cfg.env.ticks_per_step + 1);
        let mut before = motion_sample(env.plant(), env.time());
        let mut out = StepOutput::for_driver(self.cfg.env.driver);
        let mut a = Vec::new();
        while !self.window_done(env, onset) {
            Self::action(env, policy, &mut a);
            let t = env.time();
            step.clear();
            env.step_observed(&a, 0, &mut out, |p, t| step.push(motion_sample(p, t)));
            if out.error.is_some() {
                return non_finite_failure(t);
            }
            if out.terminated {
                return EpisodeOutcome {
                    survived: false,
                    fall_reason: out.fall_reason.map(|r| format!("{r:?}").to_lowercase()),
                    fall_time: Some(out.episode_length as f64 * self.policy_dt()),
                    recovery: None,
                };
            }
            if let Some(t0) = env.disturbed_at() {
                if !meter.started() {
                    // the state at the onset instant: the last sample at or before it
                    let at_onset = step
                        .iter()
                        .rev()
                        .find(|s| s.t <= t0 + 1e-9)
                        .copied()
                        .unwrap_or(before);
                    meter.start(at_onset, env.command().vx);
                }
                for s in step.iter().filter(|s| s.t > t0 + 1e-9) {
                    meter.sample(s);
                }
            }
            if let Some(last) = step.last() {
                before = *last;
            }
            if out.truncated {
                break;
            }
        }
        let mut done = self.finished(env);
        if done.survived {
            done.recovery = meter.finish(self.protocol.window);
        }
        done
    }

    /// The window after the prefix: a clone of the snapshot with `cell`'s disturbance.
    fn branch(&self, prefix: &Prefix, cell: &CellSpec) -> (EpisodeOutcome, Option<f64>) {
        if let Some(fall) = &prefix.early_fall {
            return (fall.clone(), None);
        }
        let mut env = prefix.env.clone();
        env.set_disturbance(self.cell_disturbance(&prefix.onset, cell));
        let mut policy = self.policy.clone();
        let outcome = self.window(&mut env, &mut policy, &prefix.onset);
        (outcome, env.disturbed_at())
    }

    /// One episode of `cell` and the time its disturbance arrived (`None`: undisturbed under
    /// the clock rule, or the episode ended before onset).
    pub fn run_with_onset(
        &self,
        cell: &CellSpec,
        episode_seed: u64,
    ) -> (EpisodeOutcome, Option<f64>) {
        if !self.share_prefix {
            let (mut env, onset) = self.episode(episode_seed, None, 0.0);
            env.set_disturbance(self.cell_disturbance(&onset, cell));
            let mut policy = self.policy.clone();
            let outcome = self.window(&mut env, &mut policy, &onset);
            return (outcome, env.disturbed_at());
        }
        let slot = self
            .prefixes
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .entry(episode_seed)
            .or_default()
            .clone();
        let prefix = slot.get_or_init(|| self.prefix(episode_seed));
        self.branch(prefix, cell)
    }
}

/// An episode run by [`EnvRunner::run_observed`].
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedEpisode {
    /// Its outcome, as the grid records it.
    pub outcome: EpisodeOutcome,
    /// When its disturbance arrived (s), if it did.
    pub onset: Option<f64>,
    /// The episode's sampled command.
    pub command: Command,
}

impl EnvRunner {
    /// Runs one episode of `cell` exactly as [`run_with_onset`](Self::run_with_onset) does
    /// (the same outcome and onset; the prefix is simulated, not shared), calling
    /// `observe(plant, raw action, t)` at the start (t = 0, zero action) and after every 2 ms
    /// tick, the tick of a fall included. The raw action is the controller's output before
    /// clipping and ablation (zero for the backbone; the MPC baseline ignores it).
    pub fn run_observed(
        &self,
        cell: &CellSpec,
        episode_seed: u64,
        mut observe: impl FnMut(&Plant, &[f32], f64),
    ) -> ObservedEpisode {
        let (mut env, onset) = self.episode(episode_seed, None, 0.0);
        let command = env.command();
        env.set_disturbance(self.cell_disturbance(&onset, cell));
        observe(env.plant(), &vec![0.0; env.action_dim()], env.time());
        let mut policy = self.policy.clone();
        let outcome = self
            .advance_observed(
                &mut env,
                &mut policy,
                |e| self.window_done(e, &onset),
                &mut observe,
            )
            .unwrap_or_else(|| self.finished(&env));
        ObservedEpisode {
            outcome,
            onset: env.disturbed_at(),
            command,
        }
    }

    /// The controller this runner drives.
    pub fn controller(&self) -> ControllerKind {
        self.controller
    }
}

impl EpisodeRunner for EnvRunner {
    fn run(&self, cell: &CellSpec, episode_seed: u64) -> EpisodeOutcome {
        self.run_with_onset(cell, episode_seed).0
    }
}
