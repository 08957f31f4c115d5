//! What every action interface shares: the plant and its 2 ms ticks, the episode clock and
//! command, measurement (noise or the state estimator), disturbances and the fall criteria.

mod disturbance;

pub use disturbance::ScheduledDisturbance;

use crate::config::{SimConfig, StateSource};
use crate::domain::{self, EpisodeDomain};
use crate::episode::{FallReason, Plant};
use crate::estimation::Estimation;
use locoref_control::types::{RobotState, NJ};
use locoref_control::Command;
use locoref_model::Go2Model;
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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

/// One environment's world: everything of [`crate::env::LocoEnv`] but its action interface.
#[derive(Clone)]
pub struct World {
    pub(crate) id: usize,
    pub(crate) cfg: SimConfig,
    pub(crate) plant: Plant,
    pub(crate) rng: ChaCha8Rng,
    /// The state the controller and the policy read (noisy truth or the estimate).
    pub(crate) measured: RobotState,
    pub(crate) command: Command,
    /// Time since the episode started (s).
    pub(crate) time: f64,
    /// Policy steps since the episode started.
    pub(crate) steps: u32,
    pub(crate) episode_return: f64,
    /// The commanded heading, integrated from the command's yaw rate (rad).
    pub(crate) heading_cmd: f64,
    /// The commanded path's point, integrated from the command's planar velocity (m).
    pub(crate) path_w: Vector2<f64>,
    /// Time of the next disturbance (−∞: at a gait-cycle count; +∞: none).
    pub(crate) next_disturbance: f64,
    pub(crate) fixed_disturbance: Option<ScheduledDisturbance>,
    /// Ticks a force pulse still acts for (its force is removed at the start of the tick
    /// where this reaches zero); `None` when no pulse acts.
    pub(crate) pulse_ticks_left: Option<u32>,
    /// Time at which the episode's fixed disturbance was applied.
    pub(crate) disturbed_at: Option<f64>,
    /// The same for the episode the last step ended (cleared by the next step).
    pub(crate) ended_disturbed_at: Option<f64>,
    pub(crate) mass: f64,
    /// Torques applied at the last physics step (paper joint order, clamped).
    pub(crate) last_tau: [f64; NJ],
    /// Δv_b of a disturbance applied during the current step.
    pub(crate) step_dv_b: Option<Vector3<f64>>,
    /// The sensors and the state estimator, when `env.state = "estimated"`.
    pub(crate) estimation: Option<Box<Estimation>>,
    /// This episode reads the paper's noisy truth although the estimator is configured
    /// (`env.truth_share`).
    pub(crate) episode_truth: bool,
    /// Whether a measurement evaluates the dynamics snapshot (the model-based controller of
    /// the interface reads it).
    evaluates_snapshot: bool,
    /// The domain stream (`[env.domain]`), apart from `rng` so that a domain's draws leave the
    /// episodes' initial states, commands and pushes unchanged.
    domain_rng: ChaCha8Rng,
    /// This episode's draw of `[env.domain]`.
    pub(crate) domain: EpisodeDomain,
    /// The fixed disturbance's repetition still to come (`env.disturbance.repeat_after`).
    pub(crate) repeat_dv_b: Option<Vector3<f64>>,
    /// The robot's nominal total mass (kg); `mass` adds the episode's payload.
    nominal_mass: f64,
    /// The terrain stream (`[terrain]`), apart from `rng` like the domain's.
    terrain_rng: ChaCha8Rng,
    /// This episode's terrain seed (0 on the plane).
    pub(crate) terrain_seed: u64,
    /// This episode's ground (`[terrain]`; its kind, difficulty and direction under a mix).
    pub(crate) ground: crate::terrain::EpisodeGround,
    /// Global transitions at the last step (the terrain curriculum's clock at a reset).
    pub(crate) global_transitions: u64,
}

impl World {
    /// The world of environment `id` seeded with `seed` (call [`begin_episode`] before use);
    /// `evaluates_snapshot`: the interface's controller reads the dynamics snapshot.
    ///
    /// [`begin_episode`]: Self::begin_episode
    pub(crate) fn new(
        model: &Go2Model,
        cfg: &SimConfig,
        id: usize,
        seed: u64,
        evaluates_snapshot: bool,
    ) -> Self {
        let mut world = Self {
            id,
            cfg: cfg.clone(),
            plant: Plant::new(model, cfg),
            rng: ChaCha8Rng::seed_from_u64(seed),
            measured: RobotState::default(),
            command: Command::default(),
            time: 0.0,
            steps: 0,
            episode_return: 0.0,
            heading_cmd: 0.0,
            path_w: Vector2::zeros(),
            next_disturbance: f64::INFINITY,
            fixed_disturbance: None,
            pulse_ticks_left: None,
            disturbed_at: None,
            ended_disturbed_at: None,
            mass: model.total_mass(),
            last_tau: [0.0; NJ],
            step_dv_b: None,
            estimation: None,
            episode_truth: false,
            evaluates_snapshot,
            domain_rng: domain::domain_rng(seed),
            domain: EpisodeDomain::default(),
            repeat_dv_b: None,
            nominal_mass: model.total_mass(),
            terrain_rng: crate::terrain::terrain_rng(seed),
            terrain_seed: 0,
            ground: cfg.terrain.fixed_ground(0),
            global_transitions: 0,
        };
        if cfg.env.state == StateSource::Estimated {
            if let Err(e) = world.plant.sim.enable_sensors() {
                panic!("env.state = \"estimated\": {e}");
            }
            world.estimation = Some(Box::new(Estimation::new(
                &cfg.env.sensors,
                &cfg.env.estimator,
                seed,
            )));
        }
        world
    }

    /// The configuration the world runs with.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The plant (simulation, dynamics, controller).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Whether this episode's controller and policy read the estimator (`env.state =
    /// "estimated"`, and not one of `env.truth_share`'s noisy-truth episodes).
    pub fn reads_estimate(&self) -> bool {
        self.estimation.is_some() && !self.episode_truth
    }

    /// The state the controller and the policy read (noisy truth or the estimate).
    pub fn measured_state(&self) -> &RobotState {
        &self.measured
    }

    /// The episode's command.
    pub fn command(&self) -> Command {
        self.command
    }

    /// Time since the episode started (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// This episode's terrain seed (`[terrain]`; 0 on the plane).
    pub fn terrain_seed(&self) -> u64 {
        self.terrain_seed
    }

    /// This episode's ground (`[terrain]`; under a mix, the kind, difficulty and direction
    /// drawn for it).
    pub fn episode_ground(&self) -> &crate::terrain::EpisodeGround {
        &self.ground
    }

    /// Re-seeds the random streams (the world's and the estimator's).
    pub(crate) fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.domain_rng = domain::domain_rng(seed);
        self.terrain_rng = crate::terrain::terrain_rng(seed);
        if let Some(e) = self.estimation.as_deref_mut() {
            e.reseed(seed);
        }
    }

    /// The first half of a reset, before the interface resets: randomized pose and joints,
    /// friction, the command (sampled unless fixed), the clock, the commanded path and the
    /// disturbance schedule.
    pub(crate) fn begin_episode(&mut self, opts: &ResetOptions) {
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
        // the state source of the episode: the domain's stream, drawn only under a mix
        self.episode_truth = cfg.env.truth_share > 0.0
            && self.domain_rng.random_range(0.0..1.0) < cfg.env.truth_share;
        self.plant.reset_random(cfg, &mut self.rng, theta0);
        if !cfg.terrain.is_plane() {
            self.ground = cfg
                .terrain
                .draw_episode(&mut self.terrain_rng, self.global_transitions);
            self.terrain_seed = self.ground.seed;
            self.plant.reset_ground(cfg, &self.ground);
        }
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
        self.time = 0.0;
        self.steps = 0;
        self.episode_return = 0.0;
        let truth = self.plant.sim.state();
        self.heading_cmd = truth.rpy().z;
        self.path_w = truth.pos_w.xy();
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
    }

    /// The second half of a reset, after the interface's: the estimator's episode starts and
    /// the first measurement is taken.
    pub(crate) fn finish_reset(&mut self) {
        if let Some(e) = self.estimation.as_deref_mut() {
            e.start_episode();
            if let Some(lag) = self.domain.latency_ticks {
                e.set_latency_ticks(lag);
            }
        }
        self.measure();
    }

    /// Whether the episode reached its time limit.
    pub(crate) fn time_is_up(&self) -> bool {
        self.time + 1e-9 >= self.cfg.env.time_limit
    }

    /// The start of a tick: a due disturbance, and the end of a force pulse.
    pub(crate) fn begin_tick(&mut self, global_transitions: u64) {
        self.maybe_disturb(global_transitions);
        if self.pulse_ticks_left == Some(0) {
            self.plant.sim.set_base_force_w(&Vector3::zeros());
            self.pulse_ticks_left = None;
        }
    }

    /// The end of a tick: torques applied and the physics stepped, the observer called, the
    /// fall criteria checked.
    pub(crate) fn end_tick(
        &mut self,
        tau: &[f64; NJ],
        dt: f64,
        observe: &mut dyn FnMut(&Plant, f64),
    ) -> Option<FallReason> {
        self.apply_and_step(tau, dt);
        observe(&self.plant, self.time);
        self.plant.fall_reason(&self.cfg)
    }

    /// Applies torques, steps the physics one tick, integrates the commanded path and heading
    /// and measures the new state.
    fn apply_and_step(&mut self, tau: &[f64; NJ], dt: f64) {
        let applied;
        let tau = if self.domain.nominal_motors() {
            tau
        } else {
            // the motors of this episode's domain: strength and realized PD gains (a
            // model-based interface's WBIC splits its command into feed-forward and feedback)
            let tau_ff = if self.evaluates_snapshot {
                self.plant.backbone().wbic_output().tau_ff
            } else {
                [0.0; NJ]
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

    /// Reads the true state, applies measurement noise and evaluates the dynamics snapshot the
    /// next controller tick and the observation use.
    fn measure(&mut self) {
        self.plant.sim.read_state(&mut self.plant.state);
        if self.reads_estimate() {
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
        if !self.evaluates_snapshot {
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
        if self.cfg.env.sensors.foot_force {
            // the foot force sensors: the normal force on each foot
            let mut contacts = locoref_model::LegContacts::default();
            self.plant.sim.leg_contacts(&mut contacts);
            raw.foot_force = Some(contacts.foot_force_z);
        }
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
}
