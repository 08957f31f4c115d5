//! One controller-in-the-loop episode of the backbone at 500 Hz: randomized initialization,
//! optional instantaneous disturbance (eq. 10), survival criteria and nominal metrics.

use crate::config::{Driver, SimConfig};
use locoref_control::mpc::MpcController;
use locoref_control::types::{DynamicsSnapshot, RobotState, NJ};
use locoref_control::{Command, LocomotionController, References};
use locoref_model::constants::{nominal_leg_angles, FOOT_RADIUS};
use locoref_model::{DynamicsEvaluator, Go2Model, Go2Sim};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// An instantaneous base-velocity change Δv_b (body frame) applied at a given time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disturbance {
    /// Onset time t₀ (s).
    pub time: f64,
    /// Velocity change in the body frame at onset (m/s).
    pub dv_b: Vector3<f64>,
}

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSpec {
    /// Locomotion command (body frame).
    pub command: Command,
    /// Episode duration (s).
    pub duration: f64,
    /// Seed of the initialization.
    pub seed: u64,
    /// Optional disturbance.
    pub disturbance: Option<Disturbance>,
    /// Time excluded from the speed statistics while the gait starts (s).
    pub warmup: f64,
}

impl Default for EpisodeSpec {
    fn default() -> Self {
        Self {
            command: Command {
                vx: 0.8,
                vy: 0.0,
                yaw_rate: 0.0,
            },
            duration: 20.0,
            seed: 0,
            disturbance: None,
            warmup: 1.0,
        }
    }
}

/// Why an episode ended early.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FallReason {
    /// Base contact force above the threshold.
    BaseContact,
    /// |roll| above the threshold.
    Roll,
    /// |pitch| above the threshold.
    Pitch,
    /// A non-finite state.
    NonFinite,
}

/// Figures of one episode.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeResult {
    /// Whether the whole duration passed without a fall.
    pub survived: bool,
    /// The fall criterion that ended the episode, if any.
    pub fall_reason: Option<FallReason>,
    /// Simulated time reached (s).
    pub time: f64,
    /// Mean forward speed in the heading frame after the warm-up (m/s).
    pub mean_forward_speed: f64,
    /// Mean lateral speed in the heading frame after the warm-up (m/s).
    pub mean_lateral_speed: f64,
    /// Mean yaw rate after the warm-up (rad/s).
    pub mean_yaw_rate: f64,
    /// Joint-torque RMS over all joints and ticks (N·m).
    pub torque_rms: f64,
    /// Mean absolute mechanical power Σ|τ q̇| (W).
    pub mean_abs_power: f64,
    /// Mechanical cost of transport ∫Σ|τ q̇|dt / (m g D_xy).
    pub cost_of_transport: f64,
    /// Largest |roll| (rad).
    pub max_abs_roll: f64,
    /// Largest |pitch| (rad).
    pub max_abs_pitch: f64,
    /// Mean |base height − nominal| (m).
    pub mean_height_error: f64,
    /// Fraction of ticks whose WBIC QP failed.
    pub qp_failure_fraction: f64,
    /// Time the disturbance was applied (s after the start), if it was.
    pub disturbance_time: Option<f64>,
}

/// The simulated robot with its controller: one environment's plant and backbone.
#[derive(Clone)]
pub struct Plant {
    /// The MuJoCo simulation.
    pub sim: Go2Sim,
    /// The controller-owned dynamics evaluator.
    pub dynamics: DynamicsEvaluator,
    /// The backbone (unused while the MPC baseline drives).
    pub controller: LocomotionController,
    /// The MPC+WBIC baseline, when `env.driver = "mpc"`.
    pub mpc: Option<Box<MpcController>>,
    /// The last dynamics snapshot.
    pub snapshot: DynamicsSnapshot,
    /// The last measured state.
    pub state: RobotState,
}

impl Plant {
    /// Builds a plant over a shared model.
    ///
    /// With `[terrain]` other than the plane the simulation runs on the terrain's heightfield
    /// model ([`crate::terrain::model_for`]); [`reset_terrain`](Self::reset_terrain) generates
    /// an episode's ground.
    pub fn new(model: &Go2Model, cfg: &SimConfig) -> Self {
        let terrain_model;
        let model = if cfg.terrain.is_plane() {
            model
        } else {
            terrain_model = crate::terrain::model_for(model, &cfg.terrain)
                .unwrap_or_else(|e| panic!("[terrain]: {e}"));
            &terrain_model
        };
        Self {
            sim: Go2Sim::with_physics(model, &cfg.physics),
            dynamics: DynamicsEvaluator::new(model),
            controller: LocomotionController::new(cfg.controller.clone()),
            mpc: match cfg.env.driver {
                Driver::Structured | Driver::Joint => None,
                Driver::Mpc => {
                    let mut c = cfg.controller.clone();
                    c.wbic.w_floating_base = cfg.mpc_baseline.w_floating_base;
                    Some(Box::new(MpcController::new(
                        c,
                        cfg.mpc_baseline.mpc.clone(),
                    )))
                }
            },
            snapshot: DynamicsSnapshot::default(),
            state: RobotState::default(),
        }
    }

    /// Randomized reset: pose, joint angles and spawn height (paper Sec. III-B); the lowest
    /// foot is placed `foot_clearance` above the floor.
    pub fn reset_random(&mut self, cfg: &SimConfig, rng: &mut impl Rng, theta0: f64) {
        let init = &cfg.init;
        let nominal = cfg.controller.body.nominal_height;
        let dz = rng.random_range(-1.0..=1.0) * init.spawn_height_range;
        let (hip, knee) = nominal_leg_angles(nominal + dz);
        let mut q = [0.0; NJ];
        for leg in 0..4 {
            q[3 * leg] = rng.random_range(-1.0..=1.0) * init.joint_range;
            q[3 * leg + 1] = hip + rng.random_range(-1.0..=1.0) * init.joint_range;
            q[3 * leg + 2] = knee + rng.random_range(-1.0..=1.0) * init.joint_range;
        }
        let rp = init.roll_pitch_range;
        let quat = UnitQuaternion::from_euler_angles(
            rng.random_range(-1.0..=1.0) * rp,
            rng.random_range(-1.0..=1.0) * rp,
            rng.random_range(-1.0..=1.0) * init.yaw_range,
        );
        let mut pos = Vector3::new(0.0, 0.0, nominal + dz);
        self.sim.reset(&pos, &quat, &q);
        // Lift or lower the body so the lowest foot clears the floor by foot_clearance.
        self.sim.read_state(&mut self.state);
        self.dynamics.evaluate(&self.state, &mut self.snapshot);
        let lowest = self
            .snapshot
            .foot_pos_w
            .iter()
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min);
        pos.z += FOOT_RADIUS + init.foot_clearance - lowest;
        self.sim.reset(&pos, &quat, &q);
        self.controller.reset(theta0);
        if let Some(m) = &mut self.mpc {
            m.reset(theta0);
        }
    }

    /// Generates the episode's ground (`[terrain]`, not the plane) from terrain seed `seed`,
    /// laid along the robot's current heading from its current position (call it after
    /// [`reset_random`](Self::reset_random)). Allocation-free; nothing happens on the plane.
    pub fn reset_terrain(&mut self, cfg: &SimConfig, seed: u64) {
        self.reset_ground(cfg, &cfg.terrain.fixed_ground(seed));
    }

    /// Like [`reset_terrain`](Self::reset_terrain) for a drawn episode ground (a mix's kind,
    /// difficulty and direction).
    pub fn reset_ground(&mut self, cfg: &SimConfig, g: &crate::terrain::EpisodeGround) {
        if cfg.terrain.is_plane() {
            return;
        }
        self.sim.read_state(&mut self.state);
        let start = [self.state.pos_w.x, self.state.pos_w.y];
        let yaw = self.state.rpy().z;
        if let Err(e) = crate::terrain::generate_ground(&cfg.terrain, &mut self.sim, g, start, yaw)
        {
            panic!("{e}");
        }
    }

    /// The scheduler/planner/WBIC stack in use (the MPC baseline's own, when it drives).
    pub fn backbone(&self) -> &LocomotionController {
        match &self.mpc {
            Some(m) => m.controller(),
            None => &self.controller,
        }
    }

    /// Runs the active controller for one tick on `state` and the current snapshot.
    pub fn control(&mut self, state: &RobotState, cmd: &Command, refs: &References) -> [f64; NJ] {
        match &mut self.mpc {
            Some(m) => m.tick(state, &self.snapshot, cmd).tau,
            None => self.controller.tick(state, &self.snapshot, cmd, refs).tau,
        }
    }

    /// A tick's control half on the true state: measure, evaluate dynamics, run the
    /// controller and apply the torques (everything but `mj_step`).
    pub fn command(&mut self, cmd: &Command, refs: &References) -> [f64; NJ] {
        self.sim.read_state(&mut self.state);
        self.dynamics.evaluate(&self.state, &mut self.snapshot);
        let state = self.state.clone();
        let tau = self.control(&state, cmd, refs);
        self.sim.set_torques(&tau);
        tau
    }

    /// One 2 ms tick: [`command`](Self::command), then step the physics.
    pub fn tick(&mut self, cmd: &Command, refs: &References) -> [f64; NJ] {
        let tau = self.command(cmd, refs);
        self.sim.step();
        tau
    }

    /// Checks the fall criteria on the current simulator state.
    pub fn fall_reason(&mut self, cfg: &SimConfig) -> Option<FallReason> {
        self.sim.read_state(&mut self.state);
        let s = &self.state;
        let finite = s
            .pos_w
            .iter()
            .chain(s.vel_w.iter())
            .chain(s.omega_b.iter())
            .all(|v| v.is_finite())
            && s.q.iter().chain(s.qd.iter()).all(|v| v.is_finite())
            && s.quat_wb.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Some(FallReason::NonFinite);
        }
        let rpy = s.rpy();
        let t = &cfg.termination;
        if rpy.x.abs() > t.max_roll {
            return Some(FallReason::Roll);
        }
        if rpy.y.abs() > t.max_pitch {
            return Some(FallReason::Pitch);
        }
        if self.sim.base_contact_force() > t.max_base_contact_force {
            return Some(FallReason::BaseContact);
        }
        None
    }
}

/// Runs one backbone episode (neutral references) and measures it.
pub fn run_episode(model: &Go2Model, cfg: &SimConfig, spec: &EpisodeSpec) -> EpisodeResult {
    run_episode_observed(model, cfg, spec, |_, _| {})
}

/// Like [`run_episode`], calling `observe(plant, t)` at the start (t = 0, before the
/// controller's first tick) and after every tick, the tick of a fall included (for traces and
/// viewers).
pub fn run_episode_observed(
    model: &Go2Model,
    cfg: &SimConfig,
    spec: &EpisodeSpec,
    mut observe: impl FnMut(&Plant, f64),
) -> EpisodeResult {
    let mut plant = Plant::new(model, cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    plant.reset_random(cfg, &mut rng, 0.0);
    if !cfg.terrain.is_plane() {
        // an episode of its own (an evaluation's): a mix at its final level
        let g = cfg
            .terrain
            .draw_episode(&mut crate::terrain::terrain_rng(spec.seed), u64::MAX);
        plant.reset_ground(cfg, &g);
    }
    let refs = References::neutral(125.0, cfg.controller.gait.nominal_phase_increment);
    let dt = model.timestep();
    let n_ticks = (spec.duration / dt).round() as usize;
    let mut meter = EpisodeMeter::new(&plant.sim.state(), cfg.controller.body.nominal_height);
    let mut disturbed = None;
    let mut fall = None;
    let mut ticks_done = 0;
    observe(&plant, 0.0);
    for k in 0..n_ticks {
        let t = k as f64 * dt;
        if let Some(d) = spec.disturbance {
            if disturbed.is_none() && t >= d.time {
                plant.sim.apply_velocity_change_b(&d.dv_b);
                disturbed = Some(t);
            }
        }
        let tau = plant.tick(&spec.command, &refs);
        ticks_done = k + 1;
        observe(&plant, t + dt);
        let qp_ok = plant.backbone().wbic_output().qp_ok;
        meter.sample(&plant.sim.state(), &tau, qp_ok, t >= spec.warmup);
        if let Some(r) = plant.fall_reason(cfg) {
            fall = Some(r);
            break;
        }
    }
    let mut r = meter.finish(&plant.sim.state(), ticks_done, dt, model.total_mass(), fall);
    r.disturbance_time = disturbed;
    r
}

/// The nominal figures of an episode, accumulated sample by sample (every tick, or every
/// policy step): torque RMS, mechanical power and CoT, extreme roll/pitch, height error, QP
/// failures, and the heading-frame speeds after the warm-up.
pub struct EpisodeMeter {
    start_xy: nalgebra::Vector2<f64>,
    nominal_height: f64,
    tau_sq: f64,
    power: f64,
    max_roll: f64,
    max_pitch: f64,
    height_err: f64,
    vx: f64,
    vy: f64,
    wz: f64,
    n_speed: usize,
    qp_fail: usize,
}

impl EpisodeMeter {
    /// A meter for an episode starting in `start` with body-height target `nominal_height`.
    pub fn new(start: &RobotState, nominal_height: f64) -> Self {
        Self {
            start_xy: start.pos_w.xy(),
            nominal_height,
            tau_sq: 0.0,
            power: 0.0,
            max_roll: 0.0,
            max_pitch: 0.0,
            height_err: 0.0,
            vx: 0.0,
            vy: 0.0,
            wz: 0.0,
            n_speed: 0,
            qp_fail: 0,
        }
    }

    /// One sample: the state after it, the joint torques applied, whether WBIC's QP solved, and
    /// whether the warm-up is over (speeds are averaged only after it).
    pub fn sample(&mut self, s: &RobotState, tau: &[f64; NJ], qp_ok: bool, moving: bool) {
        self.qp_fail += usize::from(!qp_ok);
        for j in 0..NJ {
            self.tau_sq += tau[j] * tau[j];
            self.power += (tau[j] * s.qd[j]).abs();
        }
        let rpy = s.rpy();
        self.max_roll = self.max_roll.max(rpy.x.abs());
        self.max_pitch = self.max_pitch.max(rpy.y.abs());
        self.height_err += (s.pos_w.z - self.nominal_height).abs();
        if moving {
            let v_h = UnitQuaternion::from_euler_angles(0.0, 0.0, rpy.z).inverse() * s.vel_w;
            self.vx += v_h.x;
            self.vy += v_h.y;
            self.wz += (s.quat_wb * s.omega_b).z;
            self.n_speed += 1;
        }
    }

    /// The episode's figures after `samples` samples `dt` apart, ending in `end`
    /// (`disturbance_time` is left for the caller, who applied the disturbance).
    pub fn finish(
        &self,
        end: &RobotState,
        samples: usize,
        dt: f64,
        mass: f64,
        fall: Option<FallReason>,
    ) -> EpisodeResult {
        let n = samples.max(1) as f64;
        let ns = self.n_speed.max(1) as f64;
        let dist = (end.pos_w.xy() - self.start_xy).norm();
        let energy = self.power * dt;
        EpisodeResult {
            survived: fall.is_none(),
            fall_reason: fall,
            time: samples as f64 * dt,
            mean_forward_speed: self.vx / ns,
            mean_lateral_speed: self.vy / ns,
            mean_yaw_rate: self.wz / ns,
            torque_rms: (self.tau_sq / (n * NJ as f64)).sqrt(),
            mean_abs_power: self.power / n,
            cost_of_transport: if dist > 1e-6 {
                energy / (mass * 9.81 * dist)
            } else {
                f64::INFINITY
            },
            max_abs_roll: self.max_roll,
            max_abs_pitch: self.max_pitch,
            mean_height_error: self.height_err / n,
            qp_failure_fraction: self.qp_fail as f64 / n,
            disturbance_time: None,
        }
    }
}
