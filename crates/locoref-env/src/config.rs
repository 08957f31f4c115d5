//! The typed configuration (`configs/paper.toml` holds the paper's values).

use crate::domain::DomainConfig;
use crate::terrain::TerrainConfig;
use locoref_control::ControllerConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Episode initialization and survival parameters (paper Sec. III-B/C).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitConfig {
    /// Half-width of the uniform spawn-height perturbation (m).
    pub spawn_height_range: f64,
    /// Half-width of the uniform initial roll and pitch (rad).
    pub roll_pitch_range: f64,
    /// Half-width of the uniform initial yaw (rad).
    pub yaw_range: f64,
    /// Half-width of the uniform initial joint-angle perturbation about the nominal stance (rad).
    pub joint_range: f64,
    /// Clearance of the lowest foot above the floor at spawn (m).
    pub foot_clearance: f64,
}

impl Default for InitConfig {
    fn default() -> Self {
        Self {
            spawn_height_range: 0.03,
            roll_pitch_range: 0.05,
            yaw_range: std::f64::consts::PI,
            joint_range: 0.1,
            foot_clearance: 0.002,
        }
    }
}

/// Survival / termination criteria (paper Sec. III-C).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerminationConfig {
    /// Base contact force above which the robot has fallen (N).
    pub max_base_contact_force: f64,
    /// Roll magnitude above which the robot has fallen (rad).
    pub max_roll: f64,
    /// Pitch magnitude above which the robot has fallen (rad).
    pub max_pitch: f64,
}

impl Default for TerminationConfig {
    fn default() -> Self {
        Self {
            max_base_contact_force: 1.0,
            max_roll: 0.8,
            max_pitch: 1.0,
        }
    }
}

/// Uniform observation-noise half-widths (paper Sec. III-C); body position is unperturbed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Whether noise is applied at all.
    pub enabled: bool,
    /// Whether the controller's 500 Hz state feedback is noisy too (the paper evaluates with
    /// noisy state), not only the policy's observation.
    pub on_controller_feedback: bool,
    /// Roll/pitch/yaw half-width (rad).
    pub orientation: f64,
    /// Base linear-velocity half-width (m/s).
    pub linear_velocity: f64,
    /// Base angular-velocity half-width (rad/s).
    pub angular_velocity: f64,
    /// Joint-position half-width (rad).
    pub joint_position: f64,
    /// Joint-velocity half-width (rad/s).
    pub joint_velocity: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            on_controller_feedback: true,
            orientation: 0.05,
            linear_velocity: 0.1,
            angular_velocity: 0.2,
            joint_position: 0.01,
            joint_velocity: 1.5,
        }
    }
}

/// Where the controller's feedback and the policy's observation come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StateSource {
    /// The simulator's true state with the paper's uniform noise (`[env.noise]`; the paper).
    #[default]
    NoisyTruth,
    /// What a robot has: IMU and encoder readings (`[env.sensors]`) and the base position and
    /// velocity of the state estimator (`[env.estimator]`).
    Estimated,
}

impl StateSource {
    /// Whether this is the default (the paper's noisy truth).
    pub fn is_default(&self) -> bool {
        *self == StateSource::NoisyTruth
    }
}

/// Noise, bias and latency of the simulated IMU and joint encoders (`env.state = "estimated"`).
/// Gaussian white noise per 2 ms reading (σ), a constant bias per episode drawn from
/// N(0, bias²), and a delay of whole ticks. Defaults: a Bosch BMI088-class MEMS IMU (gyroscope
/// 0.014 °/s/√Hz and accelerometer 175 µg/√Hz noise densities over a ≈ 230 Hz bandwidth;
/// calibrated biases) and the Go2's rotor encoders behind a 6.33:1 gear (position noise well
/// below 1e-3 rad; velocity from differencing); assumed values, not measured on a Go2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorNoiseConfig {
    /// Whether noise and bias are applied (latency applies either way).
    pub enabled: bool,
    /// Gyroscope white noise σ (rad/s).
    pub gyro_noise: f64,
    /// Gyroscope per-episode bias σ (rad/s).
    pub gyro_bias: f64,
    /// Accelerometer white noise σ (m/s²).
    pub accel_noise: f64,
    /// Accelerometer per-episode bias σ (m/s²).
    pub accel_bias: f64,
    /// IMU orientation white noise σ per axis (rad).
    pub orientation_noise: f64,
    /// IMU orientation per-episode bias σ per axis (rad).
    pub orientation_bias: f64,
    /// Joint-encoder position white noise σ (rad).
    pub joint_position_noise: f64,
    /// Joint-encoder velocity white noise σ (rad/s).
    pub joint_velocity_noise: f64,
    /// Ticks (2 ms) by which every reading is delayed, at most 16.
    pub latency_ticks: u32,
    /// Whether the readings carry foot contact forces (the Go2's foot force sensors; the
    /// simulation's normal force on each foot), which the estimator can use to tell feet in
    /// the air (`env.estimator.contact_force_threshold`).
    pub foot_force: bool,
    /// Foot force sensor white noise σ (N).
    pub foot_force_noise: f64,
}

/// The largest `env.sensors.latency_ticks`.
pub const MAX_SENSOR_LATENCY_TICKS: u32 = 16;

impl Default for SensorNoiseConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            gyro_noise: 0.0037,
            gyro_bias: 0.002,
            accel_noise: 0.026,
            accel_bias: 0.05,
            orientation_noise: 0.002,
            orientation_bias: 0.005,
            joint_position_noise: 1.0e-4,
            joint_velocity_noise: 0.02,
            latency_ticks: 0,
            foot_force: false,
            foot_force_noise: 2.0,
        }
    }
}

impl SensorNoiseConfig {
    /// Whether this is the default.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks that every σ is finite and ≥ 0 and the latency at most 16 ticks.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("gyro_noise", self.gyro_noise),
            ("gyro_bias", self.gyro_bias),
            ("accel_noise", self.accel_noise),
            ("accel_bias", self.accel_bias),
            ("orientation_noise", self.orientation_noise),
            ("orientation_bias", self.orientation_bias),
            ("joint_position_noise", self.joint_position_noise),
            ("joint_velocity_noise", self.joint_velocity_noise),
            ("foot_force_noise", self.foot_force_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("env.sensors.{name} must be >= 0, got {v}"));
            }
        }
        if self.latency_ticks > MAX_SENSOR_LATENCY_TICKS {
            return Err(format!(
                "env.sensors.latency_ticks must be at most {MAX_SENSOR_LATENCY_TICKS}, got {}",
                self.latency_ticks
            ));
        }
        Ok(())
    }
}

fn is_default_estimator(c: &locoref_control::EstimatorConfig) -> bool {
    *c == locoref_control::EstimatorConfig::default()
}

/// Per-episode command sampling ranges (paper Sec. III-B).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommandConfig {
    /// Forward velocity range (m/s).
    pub vx: [f64; 2],
    /// Lateral velocity range (m/s).
    pub vy: [f64; 2],
    /// Yaw-rate range (rad/s).
    pub yaw_rate: [f64; 2],
}

impl Default for CommandConfig {
    fn default() -> Self {
        Self {
            vx: [0.0, 1.0],
            vy: [-0.2, 0.2],
            yaw_rate: [-0.2, 0.2],
        }
    }
}

/// How a disturbance is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum DisturbanceMode {
    /// Instantaneous base-velocity change v⁺ = v⁻ + R_wb Δv_b (eq. 10).
    VelocityJump,
    /// Constant world-frame force on the base for `pulse_duration` with F·Δt = m·Δv.
    ForcePulse,
    /// Instantaneous change of the base's body-frame angular velocity ω⁺_b = ω⁻_b + Δω_b (a
    /// rotational kick; the disturbance vector is read as Δω_b in rad/s).
    AngularJump,
}

/// Where training pushes point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PushDirections {
    /// The six signed body axes (the paper).
    #[default]
    Axes,
    /// Uniform on the unit sphere (any 3-D direction).
    Sphere,
}

fn is_default_directions(d: &PushDirections) -> bool {
    *d == PushDirections::Axes
}

fn is_zero_range(r: &[f64; 2]) -> bool {
    *r == [0.0, 0.0]
}

fn is_one(x: &f64) -> bool {
    *x == 1.0
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// The training disturbance schedule and curriculum (paper Sec. III-B). The keys after
/// `pulse_duration` extend it for a robot (`crate::pushes`); at their defaults they are not
/// written, so the paper's configuration serializes as before they existed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceConfig {
    /// Whether training disturbances are applied.
    pub enabled: bool,
    /// Velocity jump or force pulse.
    pub mode: DisturbanceMode,
    /// Interval between disturbance opportunities (s).
    pub interval: f64,
    /// Probability that an opportunity is skipped.
    pub skip_probability: f64,
    /// Probability of drawing from the upper half of [0, ceiling].
    pub upper_half_probability: f64,
    /// Ceiling (m/s) per curriculum stage.
    pub ceilings: Vec<f64>,
    /// Global transition counts at which the next stage starts.
    pub switch_transitions: Vec<u64>,
    /// Force-pulse duration (s).
    pub pulse_duration: f64,
    /// Push directions: the six body axes (the paper) or any 3-D direction.
    #[serde(skip_serializing_if = "is_default_directions")]
    pub directions: PushDirections,
    /// With `directions = "sphere"`: the probability that a push is along one of the six body
    /// axes instead (the paper's directions; the grid's pushes); 0: every push on the sphere.
    #[serde(skip_serializing_if = "is_zero")]
    pub axes_probability: f64,
    /// Relative weights of the six body axes a push along an axis is drawn from, in the order
    /// +x, −x, +y, −y, +z, −z (forward, backward, left, right, up, down); empty: each 1/6 (the
    /// paper's draw).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub axis_weights: Vec<f64>,
    /// Seconds between opportunities drawn uniformly from `[lo, hi]` each time (repeated
    /// pushes); `[0, 0]` keeps the fixed `interval`.
    #[serde(skip_serializing_if = "is_zero_range")]
    pub interval_range: [f64; 2],
    /// Kinds drawn with equal probability per push; empty: `mode` only.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub modes: Vec<DisturbanceMode>,
    /// Force-pulse durations drawn uniformly from `[lo, hi]` (s); `[0, 0]` keeps
    /// `pulse_duration`.
    #[serde(skip_serializing_if = "is_zero_range")]
    pub pulse_duration_range: [f64; 2],
    /// A rotational kick's size (rad/s) per m/s of the drawn magnitude.
    #[serde(skip_serializing_if = "is_one")]
    pub angular_scale: f64,
    /// An evaluation's fixed disturbance comes again this many seconds after the first (a
    /// double push; 0: once, the paper). Training pushes use `interval_range` instead.
    #[serde(skip_serializing_if = "is_zero")]
    pub repeat_after: f64,
    /// The repeated push's direction: 1 the same side, −1 the opposite side.
    #[serde(skip_serializing_if = "is_one")]
    pub repeat_sign: f64,
}

impl Default for DisturbanceConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            mode: DisturbanceMode::VelocityJump,
            interval: 1.6,
            skip_probability: 0.2,
            upper_half_probability: 0.75,
            ceilings: vec![1.0, 2.0, 3.0],
            switch_transitions: vec![8_100_000, 24_300_000],
            pulse_duration: 0.2,
            directions: PushDirections::Axes,
            axes_probability: 0.0,
            axis_weights: Vec::new(),
            interval_range: [0.0, 0.0],
            modes: Vec::new(),
            pulse_duration_range: [0.0, 0.0],
            angular_scale: 1.0,
            repeat_after: 0.0,
            repeat_sign: 1.0,
        }
    }
}

impl DisturbanceConfig {
    /// Ticks of `dt` seconds a force pulse lasts: `pulse_duration / dt` rounded, at least one
    /// (the force is scaled to the applied duration, so the impulse is exactly m·Δv).
    pub fn pulse_ticks(&self, dt: f64) -> u32 {
        ((self.pulse_duration / dt).round() as u32).max(1)
    }

    /// The disturbance ceiling (m/s) after `global_transitions` transitions.
    pub fn ceiling(&self, global_transitions: u64) -> f64 {
        let stage = self
            .switch_transitions
            .iter()
            .filter(|&&s| global_transitions >= s)
            .count();
        self.ceilings[stage.min(self.ceilings.len() - 1)]
    }
}

/// Action groups that can be held neutral (training-time channel ablations, Sec. III-D).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionGroup {
    /// Body v_x, v_y and yaw-rate residuals (0–2).
    BodyVelocity,
    /// Stance forces (3–14); neutral f_x = f_y = 0, f_z = 125 N.
    Force,
    /// Foothold offsets (15–22).
    Foothold,
    /// Body-height residual (23).
    Height,
    /// Phase increment (24); neutral 0.005 per tick.
    Cadence,
}

/// Which controller the environment runs in its 500 Hz loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Driver {
    /// The backbone supervised through the 25-D structured action (zero action: the backbone).
    #[default]
    Structured,
    /// The MPC+WBIC baseline: convex MPC forces into WBIC; the action is ignored.
    Mpc,
    /// The joint-space RL baseline (Sec. III-C): 12 joint-position offsets about the recipe's
    /// default stance, tracked by joint PD at the physics rate; no backbone in the loop.
    Joint,
}

/// Reward weights of the joint-space recipe (legged_gym's `rewards.scales`, with the Go2
/// overrides); each term is multiplied by the policy period, as the source recipe does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointRewardScales {
    /// exp(−‖v_cmd,xy − v_xy‖²/σ) (body frame).
    pub tracking_lin_vel: f64,
    /// exp(−(ω_cmd,z − ω_z)²/σ).
    pub tracking_ang_vel: f64,
    /// v_z² (body frame).
    pub lin_vel_z: f64,
    /// ω_x² + ω_y² (body frame).
    pub ang_vel_xy: f64,
    /// g_x² + g_y² of the projected gravity.
    pub orientation: f64,
    /// Σ τ².
    pub torques: f64,
    /// Σ q̇².
    pub dof_vel: f64,
    /// Σ ((q̇ − q̇_prev)/Δt)².
    pub dof_acc: f64,
    /// (z − base_height_target)²; 0 in the source recipe's first stage.
    pub base_height: f64,
    /// Σ (t_air − 0.5) over feet touching down, when the commanded speed exceeds 0.1 m/s.
    pub feet_air_time: f64,
    /// Number of thighs and calves with contact force above 0.1 N.
    pub collision: f64,
    /// Σ (a − a_prev)².
    pub action_rate: f64,
    /// Σ |q − q_default| under a near-zero command.
    pub stand_still: f64,
    /// Σ distance of q outside the soft joint limits.
    pub dof_pos_limits: f64,
    /// Added once at a fall (after the positive clip).
    pub termination: f64,
}

impl Default for JointRewardScales {
    fn default() -> Self {
        Self {
            tracking_lin_vel: 1.0,
            tracking_ang_vel: 0.5,
            lin_vel_z: -2.0,
            ang_vel_xy: -0.05,
            orientation: 0.0,
            torques: -0.0002,
            dof_vel: 0.0,
            dof_acc: -2.5e-7,
            base_height: 0.0,
            feet_air_time: 1.0,
            collision: -1.0,
            action_rate: -0.01,
            stand_still: 0.0,
            dof_pos_limits: -10.0,
            termination: 0.0,
        }
    }
}

/// Command sampling of the joint-space recipe (legged_gym's `commands`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointCommandConfig {
    /// Forward velocity range (m/s).
    pub lin_vel_x: [f64; 2],
    /// Lateral velocity range (m/s).
    pub lin_vel_y: [f64; 2],
    /// Yaw-rate range when not in heading mode (rad/s).
    pub ang_vel_yaw: [f64; 2],
    /// Heading-target range in heading mode (rad).
    pub heading: [f64; 2],
    /// Heading mode: the yaw-rate command is clip(0.5·wrap(ψ_target − ψ), ±1).
    pub heading_command: bool,
    /// Commands are resampled every this many seconds of an episode.
    pub resampling_time: f64,
    /// Planar commands with norm below this are set to zero.
    pub zero_below: f64,
}

impl Default for JointCommandConfig {
    // the source recipe's heading range is written ±3.14, not ±π
    #[allow(clippy::approx_constant)]
    fn default() -> Self {
        Self {
            lin_vel_x: [-1.0, 1.0],
            lin_vel_y: [-1.0, 1.0],
            ang_vel_yaw: [-1.0, 1.0],
            heading: [-3.14, 3.14],
            heading_command: true,
            resampling_time: 10.0,
            zero_below: 0.2,
        }
    }
}

/// The joint-space RL baseline's own interface (Sec. III-C; the numbers of unitree_rl_gym's
/// Go2 configuration over legged_gym's defaults, listed in docs/jointspace.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointConfig {
    /// Default joint angles per paper leg (hip, thigh, calf), rad: the zero action's targets.
    pub default_angles: [[f64; 3]; 4],
    /// Target = default + action_scale · a (rad).
    pub action_scale: f64,
    /// Actions are clipped to ± this before use.
    pub clip_actions: f64,
    /// Joint PD stiffness (N·m/rad).
    pub kp: f64,
    /// Joint PD damping (N·m·s/rad).
    pub kd: f64,
    /// Observation scale of the base linear velocity.
    pub scale_lin_vel: f64,
    /// Observation scale of the base angular velocity.
    pub scale_ang_vel: f64,
    /// Observation scale of the joint positions (about the default).
    pub scale_dof_pos: f64,
    /// Observation scale of the joint velocities.
    pub scale_dof_vel: f64,
    /// Observations are clipped to ± this.
    pub clip_observations: f64,
    /// Soft joint limits: this fraction of each joint's range about its midpoint.
    pub soft_dof_pos_limit: f64,
    /// σ of the tracking rewards.
    pub tracking_sigma: f64,
    /// Base-height target of the base_height term (m); the paper's stage two uses 0.30.
    pub base_height_target: f64,
    /// Negative total rewards are clipped to zero (before the termination term).
    pub only_positive_rewards: bool,
    /// Contact force (N, world z) above which a foot counts as touching the ground.
    pub foot_contact_force: f64,
    /// Contact force (N) above which a thigh or calf counts as colliding.
    pub collision_force: f64,
    /// Training pushes: every this many seconds the planar base velocity is set to a uniform
    /// draw in ±`max_push_vel_xy` (0 disables).
    pub push_interval: f64,
    /// Push velocity bound (m/s).
    pub max_push_vel_xy: f64,
    /// Reward weights.
    pub reward: JointRewardScales,
    /// Command sampling.
    pub commands: JointCommandConfig,
}

impl Default for JointConfig {
    fn default() -> Self {
        Self {
            // FR, FL, HR, HL (paper order): hip ∓0.1 right/left, thigh 0.8 front / 1.0 rear
            default_angles: [
                [-0.1, 0.8, -1.5],
                [0.1, 0.8, -1.5],
                [-0.1, 1.0, -1.5],
                [0.1, 1.0, -1.5],
            ],
            action_scale: 0.25,
            clip_actions: 100.0,
            kp: 20.0,
            kd: 0.5,
            scale_lin_vel: 2.0,
            scale_ang_vel: 0.25,
            scale_dof_pos: 1.0,
            scale_dof_vel: 0.05,
            clip_observations: 100.0,
            soft_dof_pos_limit: 0.9,
            tracking_sigma: 0.25,
            base_height_target: 0.25,
            only_positive_rewards: true,
            foot_contact_force: 1.0,
            collision_force: 0.1,
            push_interval: 15.0,
            max_push_vel_xy: 1.0,
            reward: JointRewardScales::default(),
            commands: JointCommandConfig::default(),
        }
    }
}

impl JointConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("action_scale", self.action_scale),
            ("clip_actions", self.clip_actions),
            ("clip_observations", self.clip_observations),
            ("tracking_sigma", self.tracking_sigma),
            ("soft_dof_pos_limit", self.soft_dof_pos_limit),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("env.joint.{name} must be finite and > 0, got {v}"));
            }
        }
        if !(self.kp >= 0.0 && self.kd >= 0.0) {
            return Err("env.joint.kp and kd must be >= 0".into());
        }
        if !(self.push_interval >= 0.0 && self.commands.resampling_time > 0.0) {
            return Err(
                "env.joint.push_interval must be >= 0 and commands.resampling_time > 0".into(),
            );
        }
        let c = &self.commands;
        for (name, r) in [
            ("lin_vel_x", c.lin_vel_x),
            ("lin_vel_y", c.lin_vel_y),
            ("ang_vel_yaw", c.ang_vel_yaw),
            ("heading", c.heading),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                return Err(format!(
                    "env.joint.commands.{name} must be [lo, hi] with lo <= hi, got {r:?}"
                ));
            }
        }
        Ok(())
    }
}

/// The MPC+WBIC baseline (Kim et al.'s architecture on the same plant).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcBaselineConfig {
    /// Convex MPC parameters.
    pub mpc: locoref_control::mpc::MpcConfig,
    /// WBIC floating-base weight for this architecture: the Mini Cheetah value 0.1, so the
    /// MPC's (dynamically consistent) forces pass through WBIC almost unchanged; the shared
    /// 1000 of the backbone would let WBIC re-plan them from its motion tasks.
    pub w_floating_base: [f64; 6],
}

impl Default for MpcBaselineConfig {
    fn default() -> Self {
        Self {
            mpc: locoref_control::mpc::MpcConfig::default(),
            w_floating_base: [0.1; 6],
        }
    }
}

/// The controller-in-the-loop environment's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Episode time limit (s); reaching it truncates (not terminates) the episode.
    pub time_limit: f64,
    /// Controller ticks per policy step (5 × 2 ms = 100 Hz).
    pub ticks_per_step: usize,
    /// Reward on a fall (termination).
    pub fall_reward: f64,
    /// Ground-friction randomization range for training; `None` keeps the model's 1.0.
    pub friction_range: Option<[f64; 2]>,
    /// Observation noise.
    pub noise: NoiseConfig,
    /// Command sampling.
    pub command: CommandConfig,
    /// Training disturbances.
    pub disturbance: DisturbanceConfig,
    /// Action groups overwritten with their neutral value before every step.
    pub ablations: Vec<ActionGroup>,
    /// The controller in the loop.
    pub driver: Driver,
    /// Training episodes start at a gait phase drawn uniformly from [0, 1) instead of 0 (so the
    /// 1.6 s training pushes, four neutral cycles apart, do not all land at one phase);
    /// evaluation sets its own onset rule and turns this off.
    pub random_initial_phase: bool,
    /// The first episode of each training environment starts at a uniform time in
    /// [0, time_limit), so a pool's environments do not all reach the time limit in the same
    /// iteration (rsl_rl's randomized episode length buffer); off for evaluation.
    pub random_initial_time: bool,
    /// The joint-space baseline's interface (used when `driver = "joint"`).
    pub joint: JointConfig,
    /// What the controller and the policy read: the paper's noisy truth or the estimate from
    /// the sensors (written only when not the default, so the paper's configuration
    /// serializes as before).
    #[serde(skip_serializing_if = "StateSource::is_default")]
    pub state: StateSource,
    /// With `state = "estimated"`: the share of training episodes that read the paper's noisy
    /// truth instead of the estimate (drawn per episode; a policy for the robot that keeps
    /// the state's skills); 0 (the default, not written): every episode from the estimator;
    /// evaluation sets it to 0, and under noisy truth every episode reads it already (so a
    /// policy trained with a share evaluates with `env.state = "noisy_truth"` as set).
    #[serde(skip_serializing_if = "is_zero")]
    pub truth_share: f64,
    /// The simulated sensors' noise, bias and latency (`state = "estimated"`).
    #[serde(skip_serializing_if = "SensorNoiseConfig::is_default")]
    pub sensors: SensorNoiseConfig,
    /// The base state estimator (`state = "estimated"`).
    #[serde(skip_serializing_if = "is_default_estimator")]
    pub estimator: locoref_control::EstimatorConfig,
    /// Per-episode randomization of the robot and its sensors (payload, latency, motors;
    /// `crate::domain`); not written at its default (the nominal robot).
    #[serde(skip_serializing_if = "DomainConfig::is_default")]
    pub domain: DomainConfig,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            time_limit: 20.0,
            ticks_per_step: 5,
            fall_reward: -10.0,
            friction_range: Some([0.6, 1.2]),
            noise: NoiseConfig::default(),
            command: CommandConfig::default(),
            disturbance: DisturbanceConfig::default(),
            ablations: Vec::new(),
            driver: Driver::Structured,
            random_initial_phase: true,
            random_initial_time: true,
            joint: JointConfig::default(),
            state: StateSource::NoisyTruth,
            truth_share: 0.0,
            sensors: SensorNoiseConfig::default(),
            estimator: locoref_control::EstimatorConfig::default(),
            domain: DomainConfig::default(),
        }
    }
}

impl EnvConfig {
    /// The evaluation variant: friction randomization, training disturbances (the joint-space
    /// recipe's pushes too), the training randomization of initial phase and episode time and
    /// the domain's ranges off (its fixed values, conditions of the world, kept), and every
    /// episode from the state source `state` names (`truth_share` 0).
    pub fn for_evaluation(&self) -> Self {
        Self {
            joint: JointConfig {
                push_interval: 0.0,
                ..self.joint.clone()
            },
            // a fixed friction is a condition of the world (kept), a range randomization (off)
            friction_range: self.friction_range.filter(|[lo, hi]| lo == hi),
            random_initial_phase: false,
            random_initial_time: false,
            disturbance: DisturbanceConfig {
                enabled: false,
                ..self.disturbance.clone()
            },
            domain: self.domain.for_evaluation(),
            truth_share: 0.0,
            ..self.clone()
        }
    }

    /// Checks ranges and schedule consistency.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.time_limit.is_finite() && self.time_limit > 0.0) {
            return Err(format!(
                "env.time_limit must be > 0 s, got {}",
                self.time_limit
            ));
        }
        if self.ticks_per_step == 0 {
            return Err("env.ticks_per_step must be at least 1".into());
        }
        if let Some([lo, hi]) = self.friction_range {
            if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
                return Err(format!(
                    "env.friction_range must satisfy 0 < lo <= hi, got [{lo}, {hi}]"
                ));
            }
        }
        for (name, r) in [
            ("vx", self.command.vx),
            ("vy", self.command.vy),
            ("yaw_rate", self.command.yaw_rate),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                return Err(format!(
                    "env.command.{name} must be [lo, hi] with lo <= hi, got {r:?}"
                ));
            }
        }
        let d = &self.disturbance;
        if d.ceilings.len() != d.switch_transitions.len() + 1 {
            return Err(format!(
                "env.disturbance: {} ceilings need {} switch_transitions, got {}",
                d.ceilings.len(),
                d.ceilings.len().saturating_sub(1),
                d.switch_transitions.len()
            ));
        }
        if d.switch_transitions.windows(2).any(|w| w[0] > w[1]) {
            return Err("env.disturbance.switch_transitions must be ascending".into());
        }
        for (name, p) in [
            ("skip_probability", d.skip_probability),
            ("upper_half_probability", d.upper_half_probability),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!("env.disturbance.{name} must be in [0, 1], got {p}"));
            }
        }
        if !d.axis_weights.is_empty()
            && (d.axis_weights.len() != 6
                || d.axis_weights.iter().any(|w| !(w.is_finite() && *w >= 0.0))
                || d.axis_weights.iter().sum::<f64>() <= 0.0)
        {
            return Err(format!(
                "env.disturbance.axis_weights must be empty (each axis 1/6) or six weights >= 0 \
                 with a positive sum (+x, -x, +y, -y, +z, -z), got {:?}",
                d.axis_weights
            ));
        }
        if !(d.interval > 0.0 && d.pulse_duration > 0.0) {
            return Err("env.disturbance.interval and pulse_duration must be > 0".into());
        }
        for (name, r) in [
            ("interval_range", d.interval_range),
            ("pulse_duration_range", d.pulse_duration_range),
        ] {
            if !(r == [0.0, 0.0] || (r[0] > 0.0 && r[0] <= r[1] && r[1].is_finite())) {
                return Err(format!(
                    "env.disturbance.{name} must be [0, 0] (off) or [lo, hi] with 0 < lo <= hi, got {r:?}"
                ));
            }
        }
        if !(d.angular_scale.is_finite() && d.angular_scale >= 0.0) {
            return Err(format!(
                "env.disturbance.angular_scale must be >= 0 rad/s per m/s, got {}",
                d.angular_scale
            ));
        }
        if !(0.0..=1.0).contains(&d.axes_probability) {
            return Err(format!(
                "env.disturbance.axes_probability must be in [0, 1], got {}",
                d.axes_probability
            ));
        }
        if d.axes_probability > 0.0 && d.directions != PushDirections::Sphere {
            return Err(
                "env.disturbance.axes_probability mixes axis pushes into directions = \"sphere\"; \
                 with directions = \"axes\" every push is already along an axis"
                    .into(),
            );
        }
        if !(d.repeat_after.is_finite() && d.repeat_after >= 0.0) {
            return Err(format!(
                "env.disturbance.repeat_after must be >= 0 s, got {}",
                d.repeat_after
            ));
        }
        if d.repeat_sign != 1.0 && d.repeat_sign != -1.0 {
            return Err(format!(
                "env.disturbance.repeat_sign must be 1 (same side) or -1 (opposite side), got {}",
                d.repeat_sign
            ));
        }
        self.domain.validate(MAX_SENSOR_LATENCY_TICKS)?;
        if self.domain.joint_gain_scale != [1.0, 1.0] && self.driver != Driver::Structured {
            return Err(
                "env.domain.joint_gain_scale needs the structured driver (its WBIC's feed-forward \
                 and feedback torques)"
                    .into(),
            );
        }
        self.sensors.validate()?;
        self.estimator.validate()?;
        if !(0.0..=1.0).contains(&self.truth_share) {
            return Err(format!(
                "env.truth_share must be in [0, 1] (a share of training episodes), got {}",
                self.truth_share
            ));
        }
        if self.state == StateSource::Estimated && self.driver == Driver::Joint {
            return Err(
                "env.state = \"estimated\" needs a model-based driver (structured or \
                        mpc): the joint-space recipe has no gait schedule to tell stance feet"
                    .into(),
            );
        }
        self.joint.validate()
    }
}

/// The sections of the configuration the environment reads: the backbone, initialization,
/// termination, the environment itself, the MPC+WBIC baseline and the simulator (the whole
/// file, with `[train]`, is `locoref_rl::SimConfig`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// The model-based backbone.
    pub controller: ControllerConfig,
    /// Episode initialization.
    pub init: InitConfig,
    /// Termination criteria.
    pub termination: TerminationConfig,
    /// The controller-in-the-loop environment.
    pub env: EnvConfig,
    /// The MPC+WBIC baseline.
    pub mpc_baseline: MpcBaselineConfig,
    /// The simulator's contact and solver options.
    pub physics: locoref_model::PhysicsConfig,
    /// The ground (`crate::terrain`); not written at its default (the plane).
    #[serde(skip_serializing_if = "TerrainConfig::is_default")]
    pub terrain: TerrainConfig,
}

/// Applies one `key.path=value` override to a configuration's TOML tree (a TOML value; a bare
/// word is read as a string). `special(key, value, table)` may take the override itself (it
/// returns `true`), e.g. a recipe switch that resets a table. Errors name the key.
pub fn apply_override(
    root: &mut toml::Value,
    set: &str,
    special: &dyn Fn(&str, &toml::Value, &mut toml::Table) -> Result<bool, String>,
) -> Result<(), String> {
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| format!("override `{set}` must look like key.path=value"))?;
    let key = key.trim();
    let raw = raw.trim();
    let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let parts: Vec<&str> = key.split('.').collect();
    let (last, parents) = parts.split_last().expect("split yields a part");
    let mut node = root;
    for part in parents {
        node = node
            .as_table_mut()
            .ok_or_else(|| format!("override `{key}`: `{part}` is not inside a table"))?
            .get_mut(*part)
            .ok_or_else(|| format!("override `{key}`: unknown section `{part}`"))?;
    }
    let table = node
        .as_table_mut()
        .ok_or_else(|| format!("override `{key}`: `{last}` is not inside a table"))?;
    if !table.contains_key(*last) {
        return Err(format!("override `{key}`: unknown key `{last}`"));
    }
    if !special(key, &value, table)? {
        table.insert((*last).to_string(), value);
    }
    Ok(())
}

/// The keys a configuration omits when they hold their defaults (so the paper's configuration
/// serializes as it did before they existed: `env.state`, `env.sensors`, `env.estimator`,
/// `env.truth_share`, `train.init_from`): an override of one of them first puts its default
/// into the tree.
fn insert_omitted_env_default(root: &mut toml::Value, set: &str) -> Result<(), String> {
    let key = set.split_once('=').map_or(set, |(k, _)| k).trim();
    if key.starts_with("terrain.") {
        // `[terrain]`, omitted at its default (the plane)
        let default = toml::Value::try_from(TerrainConfig::default()).map_err(|e| e.to_string())?;
        if let Some(root) = root.as_table_mut() {
            root.entry("terrain".to_string()).or_insert(default);
        }
        return Ok(());
    }
    if key.starts_with("controller.ground.") {
        // `[controller.ground]`, omitted at its default (the flat floor)
        let default = toml::Value::try_from(locoref_control::ground::GroundConfig::default())
            .map_err(|e| e.to_string())?;
        if let Some(c) = root.get_mut("controller").and_then(|v| v.as_table_mut()) {
            c.entry("ground".to_string()).or_insert(default);
        }
        return Ok(());
    }
    if key == "train.init_from" {
        // an optional path, absent when unset
        if let Some(train) = root.get_mut("train").and_then(|v| v.as_table_mut()) {
            train
                .entry("init_from".to_string())
                .or_insert(toml::Value::String(String::new()));
        }
        return Ok(());
    }
    let Some(rest) = key.strip_prefix("env.") else {
        return Ok(());
    };
    let mut path = rest.split('.');
    let name = path.next().unwrap_or(rest);
    if name == "disturbance" {
        // the robot extensions of the push schedule, omitted at their defaults
        let Some(field) = path.next() else {
            return Ok(());
        };
        let d = DisturbanceConfig::default();
        let default = match field {
            "directions" => toml::Value::try_from(d.directions),
            "axes_probability" => toml::Value::try_from(d.axes_probability),
            "axis_weights" => toml::Value::try_from(d.axis_weights),
            "interval_range" => toml::Value::try_from(d.interval_range),
            "modes" => toml::Value::try_from(d.modes),
            "pulse_duration_range" => toml::Value::try_from(d.pulse_duration_range),
            "angular_scale" => toml::Value::try_from(d.angular_scale),
            "repeat_after" => toml::Value::try_from(d.repeat_after),
            "repeat_sign" => toml::Value::try_from(d.repeat_sign),
            _ => return Ok(()),
        }
        .map_err(|e| e.to_string())?;
        if let Some(t) = root
            .get_mut("env")
            .and_then(|v| v.get_mut("disturbance"))
            .and_then(|v| v.as_table_mut())
        {
            t.entry(field.to_string()).or_insert(default);
        }
        return Ok(());
    }
    let default = match name {
        "domain" => toml::Value::try_from(DomainConfig::default()),
        "state" => toml::Value::try_from(StateSource::default()),
        "truth_share" => Ok(toml::Value::Float(0.0)),
        "sensors" => toml::Value::try_from(SensorNoiseConfig::default()),
        "estimator" => toml::Value::try_from(locoref_control::EstimatorConfig::default()),
        _ => return Ok(()),
    }
    .map_err(|e| e.to_string())?;
    if let Some(env) = root.get_mut("env").and_then(|v| v.as_table_mut()) {
        env.entry(name.to_string()).or_insert(default);
    }
    let field = path.next();
    if name == "estimator" {
        if let Some(
            flag @ ("ground_from_feet" | "airborne_schedule_trust" | "airborne_vertical_only"),
        ) = field
        {
            // omitted when off, also from a written [env.estimator]
            if let Some(t) = root
                .get_mut("env")
                .and_then(|v| v.get_mut("estimator"))
                .and_then(|v| v.as_table_mut())
            {
                t.entry(flag.to_string())
                    .or_insert(toml::Value::Boolean(false));
            }
        }
    }
    Ok(())
}

/// A planner table with its keys that are omitted at their defaults spelled out.
fn full_planner_table(p: &locoref_control::planner::PlannerConfig) -> Result<toml::Value, String> {
    let mut v = toml::Value::try_from(p).map_err(|e| e.to_string())?;
    if let Some(t) = v.as_table_mut() {
        t.entry("lateral_velocity_gain".to_string())
            .or_insert(toml::Value::Float(p.lateral_velocity_gain));
        t.entry("interleave_y".to_string())
            .or_insert(toml::Value::try_from(p.interleave_y).map_err(|e| e.to_string())?);
    }
    Ok(v)
}

/// The MPC baseline's fidelity keys (issue 46) and the planner's lateral terms, omitted from
/// the configuration at their defaults: an override of one of them (or of a key inside one)
/// first puts a value into the tree — the default, or for an unset option the value it stands
/// for (the backbone's gait cycle, swing clearance and planner, the reference's compensation
/// constants).
fn insert_omitted_mpc_default(root: &mut toml::Value, set: &str) -> Result<(), String> {
    let key = set.split_once('=').map_or(set, |(k, _)| k).trim();
    let mut parts = key.split('.');
    let (Some(a), Some(b), c) = (parts.next(), parts.next(), parts.next()) else {
        return Ok(());
    };
    if !matches!((a, b), ("controller", "planner") | ("mpc_baseline", "mpc")) {
        return Ok(());
    }
    let e2s = |e: toml::ser::Error| e.to_string();
    // the current values (the tree of a whole file also holds `[train]`)
    let mut sim = root.clone();
    if let Some(t) = sim.as_table_mut() {
        t.remove("train");
    }
    let Ok(base) = sim.try_into::<SimConfig>() else {
        return Ok(());
    };
    if (a, b) == ("controller", "planner") {
        let full = full_planner_table(&base.controller.planner)?;
        if let Some(t) = root.get_mut("controller").and_then(|v| v.as_table_mut()) {
            t.insert("planner".to_string(), full);
        }
        return Ok(());
    }
    let Some(field) = c.filter(|_| (a, b) == ("mpc_baseline", "mpc")) else {
        return Ok(());
    };
    let m = &base.mpc_baseline.mpc;
    let value = match field {
        "gait_cycle" => toml::Value::Float(
            m.gait_cycle
                .unwrap_or(base.controller.gait.dt / base.controller.gait.nominal_phase_increment),
        ),
        "solve_on_contact_switch" => toml::Value::Boolean(m.solve_on_contact_switch),
        "integrate_position_reference" => toml::Value::Boolean(m.integrate_position_reference),
        "rpy_compensation" => {
            toml::Value::try_from(m.rpy_compensation.unwrap_or_default()).map_err(e2s)?
        }
        "swing_clearance" => {
            toml::Value::Float(m.swing_clearance.unwrap_or(base.controller.swing.clearance))
        }
        "planner" => full_planner_table(m.planner.as_ref().unwrap_or(&base.controller.planner))?,
        _ => return Ok(()),
    };
    if let Some(t) = root
        .get_mut("mpc_baseline")
        .and_then(|v| v.get_mut("mpc"))
        .and_then(|v| v.as_table_mut())
    {
        t.insert(field.to_string(), value);
    }
    Ok(())
}

/// `cfg` as TOML text with the `key.path=value` overrides `sets` applied (see
/// [`apply_override`]), to be parsed and validated again by the configuration's own parser.
pub fn overridden_toml<T: Serialize>(
    cfg: &T,
    sets: &[String],
    special: &dyn Fn(&str, &toml::Value, &mut toml::Table) -> Result<bool, String>,
) -> Result<String, String> {
    let mut root = toml::Value::try_from(cfg).map_err(|e| e.to_string())?;
    for set in sets {
        insert_omitted_env_default(&mut root, set)?;
        insert_omitted_mpc_default(&mut root, set)?;
        apply_override(&mut root, set, special)?;
    }
    toml::to_string(&root).map_err(|e| e.to_string())
}

/// Reads a configuration file and parses it with `parse`, naming the file in errors.
pub fn load_with<T>(
    path: &Path,
    parse: impl FnOnce(&str) -> Result<T, String>,
) -> Result<T, String> {
    let text =
        locoref_io::read_text_limited(path, "configuration", locoref_io::MAX_TEXT_FILE_BYTES)
            .map_err(|e| format!("cannot read config {}: {}", path.display(), e.reason()))?;
    parse(&text).map_err(|e| format!("invalid config {}: {e}", path.display()))
}

impl SimConfig {
    /// The configuration from a parsed TOML table (without `[train]`), validated; unknown keys
    /// are errors that name the key.
    pub fn from_table(root: toml::Table) -> Result<Self, String> {
        let cfg: Self = root
            .try_into()
            .map_err(|e: toml::de::Error| e.to_string())?;
        cfg.controller.gait.validate()?;
        cfg.controller.ground.validate()?;
        cfg.env.validate()?;
        cfg.mpc_baseline.mpc.validate()?;
        cfg.physics.validate()?;
        cfg.terrain.validate()?;
        Ok(cfg)
    }

    /// Parses a TOML configuration; its `[train]` table (the training recipe, read by
    /// `locoref_rl::SimConfig`) is passed over.
    pub fn from_toml_str(text: &str) -> Result<Self, String> {
        let mut root: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        root.remove("train");
        Self::from_table(root)
    }

    /// Applies `key.path=value` overrides of these sections, e.g. `env.ablations=["force"]`,
    /// and re-validates. Errors name the key.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Self, String> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let text = overridden_toml(self, sets, &|_, _, _| Ok(false))?;
        Self::from_toml_str(&text).map_err(|e| format!("after overrides {sets:?}: {e}"))
    }

    /// The joint-space RL baseline's sections (`configs/jointspace.toml`, built in).
    pub fn jointspace_recipe() -> Self {
        Self::from_toml_str(include_str!("../../../configs/jointspace.toml"))
            .expect("configs/jointspace.toml is valid")
    }

    /// Loads a TOML configuration file (its `[train]` table passed over).
    pub fn load(path: &Path) -> Result<Self, String> {
        load_with(path, Self::from_toml_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mpc_fidelity_keys_can_be_overridden_although_omitted_at_their_defaults() {
        let base = SimConfig::default();
        let text = toml::to_string(&base).unwrap();
        assert!(!text.contains("gait_cycle") && !text.contains("lateral_velocity_gain"));
        let c = base
            .with_overrides(&[
                "mpc_baseline.mpc.gait_cycle=0.26".into(),
                "mpc_baseline.mpc.solve_on_contact_switch=true".into(),
                "mpc_baseline.mpc.rpy_compensation.min_speed_x=0.3".into(),
                "mpc_baseline.mpc.planner.lateral_velocity_gain=0.013".into(),
                "mpc_baseline.mpc.swing_clearance=0.06".into(),
            ])
            .unwrap();
        let m = &c.mpc_baseline.mpc;
        assert_eq!(m.gait_cycle, Some(0.26));
        assert!(m.solve_on_contact_switch);
        let rpy = m.rpy_compensation.unwrap();
        assert_eq!(
            (rpy.min_speed_x, rpy.min_speed_y, rpy.integral_limit),
            (0.3, 0.1, 0.25)
        );
        let p = m.planner.as_ref().unwrap();
        assert_eq!(p.lateral_velocity_gain, 0.013);
        assert_eq!(p.k_v, base.controller.planner.k_v);
        assert_eq!(p.interleave_y, [0.0; 4]);
        assert_eq!(m.swing_clearance, Some(0.06));
        // the backbone is untouched, and the backbone's planner keys work the same way
        assert_eq!(c.controller, base.controller);
        let c = base
            .with_overrides(&["controller.planner.interleave_y=[0.01, 0.0, 0.0, 0.0]".into()])
            .unwrap();
        assert_eq!(c.controller.planner.interleave_y, [0.01, 0.0, 0.0, 0.0]);
        let e = base
            .with_overrides(&["mpc_baseline.mpc.planner.lateral_gain=1".into()])
            .unwrap_err();
        assert!(e.contains("lateral_gain"), "{e}");
        // configs/mpc-faithful.toml changes only the MPC baseline
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/mpc-faithful.toml");
        let f = SimConfig::load(&path).unwrap();
        assert_eq!(f.controller, base.controller);
        assert_eq!(f.env, base.env);
        assert_eq!(
            f.mpc_baseline.w_floating_base,
            base.mpc_baseline.w_floating_base
        );
        assert_eq!(f.mpc_baseline.mpc.gait_cycle, Some(0.26));
        assert!(!f.mpc_baseline.mpc.regularize_about_weight);
    }

    #[test]
    fn paper_toml_equals_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper.toml");
        let cfg = SimConfig::load(&path).unwrap();
        assert_eq!(cfg, SimConfig::default());
        assert_eq!(cfg.controller.planner.p_max, 0.30);
        assert_eq!(cfg.controller.wbic.mu, 0.45);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let e = SimConfig::from_toml_str("[controller.wbic]\nmuu = 0.4\n").unwrap_err();
        assert!(e.contains("muu"), "{e}");
        let e = SimConfig::from_toml_str("[controller.gait]\nduty = 1.5\n").unwrap_err();
        assert!(e.contains("duty"), "{e}");
        let e = SimConfig::from_toml_str("[controller.gait]\ndt = \"fast\"\n").unwrap_err();
        assert!(e.contains("dt"), "{e}");
        let partial =
            SimConfig::from_toml_str("[controller.body]\nnominal_height = 0.3\n").unwrap();
        assert_eq!(partial.controller.body.nominal_height, 0.3);
        assert_eq!(partial.controller.body.max_position_error, 0.1);
    }

    #[test]
    fn evaluation_keeps_fixed_conditions_and_drops_ranges() {
        let base = SimConfig::default();
        assert_eq!(base.env.for_evaluation().friction_range, None);
        let c = base
            .with_overrides(&[
                "env.friction_range=[0.3, 0.3]".into(),
                "env.domain.added_mass=[3.0, 3.0]".into(),
                "env.domain.latency_ticks=[0, 10]".into(),
                "env.disturbance.repeat_after=0.8".into(),
                "env.disturbance.repeat_sign=-1.0".into(),
            ])
            .unwrap();
        let e = c.env.for_evaluation();
        assert_eq!(e.friction_range, Some([0.3, 0.3]));
        assert_eq!(e.domain.added_mass, [3.0, 3.0]);
        assert_eq!(e.domain.latency_ticks, [0, 0]);
        assert_eq!(
            (e.disturbance.repeat_after, e.disturbance.repeat_sign),
            (0.8, -1.0)
        );
        assert!(!e.disturbance.enabled);
        // the paper's configuration still writes none of the new keys
        let text = toml::to_string(&SimConfig::default()).unwrap();
        for key in [
            "domain",
            "repeat_after",
            "interval_range",
            "directions",
            "axis_weights",
            "foot_force",
        ] {
            assert!(!text.contains(key), "{key} in\n{text}");
        }
        // the axes' weights through --set, written once set
        let w = base
            .with_overrides(&["env.disturbance.axis_weights=[1.0, 1.0, 1.0, 1.0, 1.0, 3.0]".into()])
            .unwrap();
        assert_eq!(
            w.env.disturbance.axis_weights,
            [1.0, 1.0, 1.0, 1.0, 1.0, 3.0]
        );
        assert!(toml::to_string(&w).unwrap().contains("axis_weights"));
        let e = base
            .with_overrides(&["env.disturbance.axis_weights=[1.0, 2.0]".into()])
            .unwrap_err();
        assert!(e.contains("axis_weights"), "{e}");
        let e = base
            .with_overrides(&["env.disturbance.repeat_sign=0.5".into()])
            .unwrap_err();
        assert!(e.contains("repeat_sign"), "{e}");
    }

    #[test]
    fn overrides_set_values_and_name_bad_keys() {
        let base = SimConfig::default();
        let c = base
            .with_overrides(&[
                "env.ablations=[\"force\"]".into(),
                "env.time_limit = 10.0".into(),
            ])
            .unwrap();
        assert_eq!(c.env.ablations, vec![ActionGroup::Force]);
        assert_eq!(c.env.time_limit, 10.0);
        let e = base
            .with_overrides(&["env.time_limt=3".into()])
            .unwrap_err();
        assert!(e.contains("time_limt"), "{e}");
        let e = base.with_overrides(&["train.envs=64".into()]).unwrap_err();
        assert!(e.contains("train"), "{e}");
        let e = base.with_overrides(&["nonsense".into()]).unwrap_err();
        assert!(e.contains("key.path=value"), "{e}");
    }
}
