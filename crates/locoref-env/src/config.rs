//! The typed configuration (`configs/paper.toml` holds the paper's values).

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
}

/// The training disturbance schedule and curriculum (paper Sec. III-B).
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
        }
    }
}

impl DisturbanceConfig {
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
        }
    }
}

impl EnvConfig {
    /// The evaluation variant: friction randomization, training disturbances (the joint-space
    /// recipe's pushes too) and the training randomization of initial phase and episode time
    /// off.
    pub fn for_evaluation(&self) -> Self {
        Self {
            joint: JointConfig {
                push_interval: 0.0,
                ..self.joint.clone()
            },
            friction_range: None,
            random_initial_phase: false,
            random_initial_time: false,
            disturbance: DisturbanceConfig {
                enabled: false,
                ..self.disturbance.clone()
            },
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
        if !(d.interval > 0.0 && d.pulse_duration > 0.0) {
            return Err("env.disturbance.interval and pulse_duration must be > 0".into());
        }
        self.joint.validate()
    }
}

/// Which PPO implementation's reading of the paper's recipe a run follows (Sec. III-B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Recipe {
    /// Stable-Baselines3's PPO (+ `VecNormalize`): fixed rate, `target_kl` as an early stop of
    /// the epochs, per-minibatch advantage normalization, value loss on the clipped
    /// prediction with weight 0.5, normalized rewards, orthogonal initialization, Adam ε 1e-5.
    Sb3,
    /// rsl_rl's PPO: the KL-adaptive rate, whole-rollout advantage normalization, the
    /// max(clipped, unclipped) value loss with weight 1, raw rewards, Adam ε 1e-8.
    RslRl,
}

/// How the learning rate evolves during training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// The rate stays at `learning_rate` (SB3).
    Fixed,
    /// rsl_rl's rule per minibatch: ÷`kl_factor` above 2·`kl_target`, ×`kl_factor` below
    /// `kl_target`/2, bounded to `lr_bounds`.
    Adaptive,
}

/// Over which samples advantages are normalized to zero mean and unit std.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdvantageNormalization {
    /// Each minibatch separately, sample std (SB3).
    Minibatch,
    /// The whole rollout once, population std (rsl_rl).
    Rollout,
}

/// The form of the clipped value loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueLoss {
    /// `(v_old + clip(v − v_old, ±value_clip) − R)²` (SB3's `clip_range_vf`).
    ClippedPrediction,
    /// `max((v − R)², (v_clip − R)²)` (rsl_rl, PPO2).
    MaxClipped,
}

/// The hidden-layer nonlinearity of actor and critic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HiddenActivation {
    /// tanh (the paper's networks).
    Tanh,
    /// ELU (rsl_rl's default; the joint-space recipe).
    Elu,
}

/// A change of configuration from a given training iteration on (e.g. the joint-space
/// recipe's height objective after 1500 iterations).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainStage {
    /// The first iteration (0-based count of updates done) the overrides apply to.
    pub from_iteration: u64,
    /// `key.path=value` overrides of `env.*` keys (the environment is not rebuilt, so only
    /// per-step parameters such as reward weights may change; `env.driver` may not).
    pub set: Vec<String>,
}

/// Initialization of the actor and critic weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitScheme {
    /// Orthogonal matrices with gain √2 on hidden layers, 0.01 on the policy head and 1 on the
    /// value head, zero biases (SB3).
    Orthogonal,
    /// U(±1/√fan_in) weights and biases, the actor head scaled by `actor_output_scale`.
    Uniform,
}

/// The PPO recipe (paper Sec. III-B "Training"). `recipe` picks the defaults of every part
/// (see [`TrainConfig::preset`]); each part is also a key of its own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Which implementation's reading of the recipe supplies the defaults of the parts below.
    pub recipe: Recipe,
    /// Parallel environments (paper: 256).
    pub envs: usize,
    /// Rollout length per environment and iteration (paper: 512 steps).
    pub rollout_steps: usize,
    /// PPO epochs per update (paper: 10).
    pub epochs: usize,
    /// Minibatch size (paper: 1024).
    pub minibatch: usize,
    /// Training horizon in environment transitions (paper: 85 M).
    pub total_transitions: u64,
    /// Hidden widths of the actor (paper: [256, 128], tanh).
    pub actor_hidden: Vec<usize>,
    /// Hidden widths of the critic (paper: [256, 128], tanh).
    pub critic_hidden: Vec<usize>,
    /// Learning rate (paper: 1e-5); the adaptive schedule's starting value.
    pub learning_rate: f64,
    /// Fixed or KL-adaptive learning rate.
    pub lr_schedule: LrSchedule,
    /// Target KL (paper: 0.01): the adaptive rate's target, or the early-stop threshold's base.
    pub kl_target: f64,
    /// SB3's `target_kl`: stop the update's remaining epochs once a minibatch's approximate KL
    /// exceeds `kl_early_stop_factor`·`kl_target` (SB3: 1.5); 0 disables the early stop.
    pub kl_early_stop_factor: f64,
    /// Adaptive learning rate: multiplicative step (rsl_rl: 1.5).
    pub kl_factor: f64,
    /// Adaptive learning rate bounds [min, max] (rsl_rl: 1e-5 … 1e-2).
    pub lr_bounds: [f64; 2],
    /// Adam's denominator ε (SB3 1e-5, PyTorch/rsl_rl 1e-8).
    pub adam_eps: f64,
    /// Entropy coefficient (paper: 0.05).
    pub entropy_coef: f64,
    /// Discount γ (paper: 0.995).
    pub gamma: f64,
    /// GAE λ (paper: 0.97).
    pub lambda: f64,
    /// Policy ratio clip ε (paper: 0.1).
    pub clip: f64,
    /// Value clip (paper: 0.2).
    pub value_clip: f64,
    /// Form of the clipped value loss.
    pub value_loss: ValueLoss,
    /// Value-loss weight (SB3 0.5, rsl_rl 1.0).
    pub value_coef: f64,
    /// Advantage normalization per minibatch or per rollout.
    pub advantage_normalization: AdvantageNormalization,
    /// Rewards divided by the running std of the discounted return (SB3 `VecNormalize`).
    pub reward_normalization: bool,
    /// Normalized rewards are clipped to ± this (SB3: 10).
    pub reward_clip: f64,
    /// Global gradient-norm limit (paper: 0.1).
    pub max_grad_norm: f64,
    /// Initial policy std, clamped into `std_bounds` when `bound_std` is on (ours: 0.30).
    pub init_std: f64,
    /// Normalized observations are clipped to ± this (SB3 10; ours before: 5).
    pub obs_clip: f64,
    /// Weight initialization of actor and critic.
    pub init: InitScheme,
    /// With `init = "uniform"`: scale of the actor's output layer (0.01, so the untrained
    /// policy's mean is near the neutral action, i.e. the backbone).
    pub actor_output_scale: f64,
    /// Hidden-layer nonlinearity of actor and critic.
    pub activation: HiddenActivation,
    /// Hold the policy std in `std_bounds` (the paper's [0.05, 0.30]); off: unbounded.
    pub bound_std: bool,
    /// The std band [min, max] when `bound_std` is on.
    pub std_bounds: [f64; 2],
    /// Normalize observations by running statistics (off: the environment's own scales only,
    /// as legged_gym does; `obs_clip` still applies).
    pub obs_normalization: bool,
    /// rsl_rl's `num_mini_batches`: when > 0, each epoch is split into this many minibatches
    /// (size batch / n) and `minibatch` is ignored.
    pub num_minibatches: usize,
    /// Configuration changes from given iterations on, applied in order.
    pub stages: Vec<TrainStage>,
    /// Write a checkpoint every this many iterations (and always at the end).
    pub checkpoint_every: usize,
    /// Keep only the newest this many `checkpoints/iter_*` files (0: keep all).
    pub keep_checkpoints: usize,
    /// Worker threads for the pool and the update (0: all cores).
    pub threads: usize,
}

impl Default for TrainConfig {
    /// The recipe `configs/paper.toml` holds (see its `[train]` comment for why).
    fn default() -> Self {
        Self::preset(Recipe::Sb3)
    }
}

impl TrainConfig {
    /// The paper's numbers read through one implementation: sizes, γ, λ, clips, entropy,
    /// grad-norm limit and std bound are the paper's in both; the rest is the library's.
    pub fn preset(recipe: Recipe) -> Self {
        let sb3 = recipe == Recipe::Sb3;
        Self {
            recipe,
            envs: 256,
            rollout_steps: 512,
            epochs: 10,
            minibatch: 1024,
            total_transitions: 85_000_000,
            actor_hidden: vec![256, 128],
            critic_hidden: vec![256, 128],
            learning_rate: 1e-5,
            lr_schedule: if sb3 {
                LrSchedule::Fixed
            } else {
                LrSchedule::Adaptive
            },
            kl_target: 0.01,
            kl_early_stop_factor: if sb3 { 1.5 } else { 0.0 },
            kl_factor: 1.5,
            lr_bounds: [1e-5, 1e-2],
            adam_eps: if sb3 { 1e-5 } else { 1e-8 },
            entropy_coef: 0.05,
            gamma: 0.995,
            lambda: 0.97,
            clip: 0.1,
            value_clip: 0.2,
            value_loss: if sb3 {
                ValueLoss::ClippedPrediction
            } else {
                ValueLoss::MaxClipped
            },
            value_coef: if sb3 { 0.5 } else { 1.0 },
            advantage_normalization: if sb3 {
                AdvantageNormalization::Minibatch
            } else {
                AdvantageNormalization::Rollout
            },
            reward_normalization: sb3,
            reward_clip: 10.0,
            max_grad_norm: 0.1,
            init_std: 0.3,
            obs_clip: if sb3 { 10.0 } else { 5.0 },
            init: if sb3 {
                InitScheme::Orthogonal
            } else {
                InitScheme::Uniform
            },
            actor_output_scale: 0.01,
            activation: HiddenActivation::Tanh,
            bound_std: true,
            std_bounds: [0.05, 0.30],
            obs_normalization: true,
            num_minibatches: 0,
            stages: Vec::new(),
            checkpoint_every: 10,
            keep_checkpoints: 0,
            threads: 0,
        }
    }

    /// Transitions per iteration (envs × rollout steps).
    pub fn batch_transitions(&self) -> usize {
        self.envs * self.rollout_steps
    }

    /// The minibatch size in effect (`batch / num_minibatches` when that is set).
    pub fn minibatch_size(&self) -> usize {
        self.batch_transitions()
            .checked_div(self.num_minibatches)
            .map_or(self.minibatch, |m| m.max(1))
    }

    /// The `env.*` overrides in force at `iteration` (stages whose start has been reached, in
    /// order).
    pub fn stage_overrides(&self, iteration: u64) -> Vec<String> {
        self.stages
            .iter()
            .filter(|s| iteration >= s.from_iteration)
            .flat_map(|s| s.set.iter().cloned())
            .collect()
    }

    /// Number of iterations to reach `total_transitions` (rounded up).
    pub fn iterations(&self) -> u64 {
        self.total_transitions
            .div_ceil(self.batch_transitions().max(1) as u64)
    }

    /// Checks sizes and ranges.
    pub fn validate(&self) -> Result<(), String> {
        if self.envs == 0 || self.rollout_steps == 0 || self.epochs == 0 {
            return Err(
                "train.envs, train.rollout_steps and train.epochs must be at least 1".into(),
            );
        }
        if self.num_minibatches > self.batch_transitions() {
            return Err(format!(
                "train.num_minibatches must be at most {} (envs × rollout_steps), got {}",
                self.batch_transitions(),
                self.num_minibatches
            ));
        }
        let [lo, hi] = self.std_bounds;
        if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
            return Err(format!(
                "train.std_bounds must satisfy 0 < min <= max, got [{lo}, {hi}]"
            ));
        }
        for (k, st) in self.stages.iter().enumerate() {
            for set in &st.set {
                let key = set.split_once('=').map_or(set.as_str(), |(k, _)| k).trim();
                if !key.starts_with("env.") || key == "env.driver" {
                    return Err(format!(
                        "train.stages[{k}]: `{set}` must override an env.* key other than env.driver"
                    ));
                }
            }
        }
        if self.num_minibatches == 0
            && (self.minibatch == 0 || self.minibatch > self.batch_transitions())
        {
            return Err(format!(
                "train.minibatch must be in 1..={} (envs × rollout_steps), got {}",
                self.batch_transitions(),
                self.minibatch
            ));
        }
        if self.actor_hidden.contains(&0) || self.critic_hidden.contains(&0) {
            return Err("train.actor_hidden / critic_hidden widths must be > 0".into());
        }
        for (name, v) in [
            ("learning_rate", self.learning_rate),
            ("kl_factor", self.kl_factor),
            ("adam_eps", self.adam_eps),
            ("reward_clip", self.reward_clip),
            ("clip", self.clip),
            ("value_clip", self.value_clip),
            ("max_grad_norm", self.max_grad_norm),
            ("init_std", self.init_std),
            ("obs_clip", self.obs_clip),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("train.{name} must be finite and > 0, got {v}"));
            }
        }
        for (name, v) in [("gamma", self.gamma), ("lambda", self.lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("train.{name} must be in [0, 1], got {v}"));
            }
        }
        let [lo, hi] = self.lr_bounds;
        if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
            return Err(format!(
                "train.lr_bounds must satisfy 0 < min <= max, got [{lo}, {hi}]"
            ));
        }
        if !(self.kl_target >= 0.0 && self.entropy_coef >= 0.0 && self.value_coef >= 0.0) {
            return Err("train.kl_target, entropy_coef and value_coef must be >= 0".into());
        }
        if !(self.kl_early_stop_factor >= 0.0 && self.kl_early_stop_factor.is_finite()) {
            return Err(format!(
                "train.kl_early_stop_factor must be >= 0 (0: no early stop), got {}",
                self.kl_early_stop_factor
            ));
        }
        if self.lr_schedule == LrSchedule::Adaptive && self.kl_target <= 0.0 {
            return Err("train.lr_schedule = \"adaptive\" needs train.kl_target > 0".into());
        }
        if self.checkpoint_every == 0 {
            return Err("train.checkpoint_every must be at least 1".into());
        }
        Ok(())
    }
}

/// The whole locoref configuration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocorefConfig {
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
    /// The PPO training recipe.
    pub train: TrainConfig,
    /// The simulator's contact and solver options.
    pub physics: locoref_model::PhysicsConfig,
}

impl LocorefConfig {
    /// Parses a TOML configuration; unknown keys are errors that name the key.
    ///
    /// `[train] recipe = "..."` makes that recipe's preset the defaults of the other `[train]`
    /// keys (those given explicitly still win).
    pub fn from_toml_str(text: &str) -> Result<Self, String> {
        let mut root: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        if let Some(toml::Value::Table(train)) = root.get_mut("train") {
            if let Some(r) = train.get("recipe") {
                let recipe: Recipe = r
                    .clone()
                    .try_into()
                    .map_err(|e| format!("train.recipe: {e}"))?;
                let mut merged = match toml::Value::try_from(TrainConfig::preset(recipe)) {
                    Ok(toml::Value::Table(t)) => t,
                    _ => return Err("cannot serialize the train preset".into()),
                };
                merged.extend(std::mem::take(train));
                *train = merged;
            }
        }
        let cfg: Self = root
            .try_into()
            .map_err(|e: toml::de::Error| e.to_string())?;
        cfg.controller.gait.validate()?;
        cfg.env.validate()?;
        cfg.mpc_baseline.mpc.validate()?;
        cfg.train.validate()?;
        cfg.physics.validate()?;
        if !cfg.train.stages.is_empty() {
            // every stage's overrides must name real keys and give valid values
            let mut plain = cfg.clone();
            plain.train.stages.clear();
            plain
                .with_overrides(&cfg.train.stage_overrides(u64::MAX))
                .map_err(|e| format!("train.stages: {e}"))?;
        }
        Ok(cfg)
    }

    /// Applies `key.path=value` overrides (TOML values; a bare word is read as a string),
    /// e.g. `train.envs=64` or `env.ablations=["force"]`, and re-validates. Errors name the key.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Self, String> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let mut root = toml::Value::try_from(self).map_err(|e| e.to_string())?;
        for set in sets {
            let (key, raw) = set
                .split_once('=')
                .ok_or_else(|| format!("override `{set}` must look like key.path=value"))?;
            let key = key.trim();
            let raw = raw.trim();
            let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .unwrap_or_else(|| toml::Value::String(raw.to_string()));
            let mut node = &mut root;
            let parts: Vec<&str> = key.split('.').collect();
            for (k, part) in parts.iter().enumerate() {
                let table = node
                    .as_table_mut()
                    .ok_or_else(|| format!("override `{key}`: `{part}` is not inside a table"))?;
                if k + 1 == parts.len() {
                    if !table.contains_key(*part) {
                        return Err(format!("override `{key}`: unknown key `{part}`"));
                    }
                    if key == "train.recipe" {
                        // a recipe switch resets every part to that recipe's preset (keeping
                        // sizes, horizon, threads and checkpointing); later --set values win
                        let recipe: Recipe = value
                            .clone()
                            .try_into()
                            .map_err(|e| format!("override `{key}`: {e}"))?;
                        let mut preset = TrainConfig::preset(recipe);
                        if let Some(Ok(cur)) = table
                            .get("envs")
                            .map(|_| toml::Value::Table(table.clone()).try_into::<TrainConfig>())
                        {
                            preset.envs = cur.envs;
                            preset.rollout_steps = cur.rollout_steps;
                            preset.epochs = cur.epochs;
                            preset.minibatch = cur.minibatch;
                            preset.total_transitions = cur.total_transitions;
                            preset.checkpoint_every = cur.checkpoint_every;
                            preset.keep_checkpoints = cur.keep_checkpoints;
                            preset.threads = cur.threads;
                        }
                        if let Ok(toml::Value::Table(t)) = toml::Value::try_from(preset) {
                            *table = t;
                        }
                        break;
                    }
                    table.insert(part.to_string(), value.clone());
                    break;
                }
                node = table
                    .get_mut(*part)
                    .ok_or_else(|| format!("override `{key}`: unknown section `{part}`"))?;
            }
        }
        let text = toml::to_string(&root).map_err(|e| e.to_string())?;
        Self::from_toml_str(&text).map_err(|e| format!("after overrides {sets:?}: {e}"))
    }

    /// The joint-space RL baseline's recipe (`configs/jointspace.toml`, built in).
    pub fn jointspace_recipe() -> Self {
        Self::from_toml_str(include_str!("../../../configs/jointspace.toml"))
            .expect("configs/jointspace.toml is valid")
    }

    /// Loads a TOML configuration file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read config {}: {e}", path.display()))?;
        Self::from_toml_str(&text).map_err(|e| format!("invalid config {}: {e}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_toml_equals_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper.toml");
        let cfg = LocorefConfig::load(&path).unwrap();
        assert_eq!(cfg, LocorefConfig::default());
        assert_eq!(cfg.controller.planner.p_max, 0.30);
        assert_eq!(cfg.controller.wbic.mu, 0.45);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let e = LocorefConfig::from_toml_str("[controller.wbic]\nmuu = 0.4\n").unwrap_err();
        assert!(e.contains("muu"), "{e}");
        let e = LocorefConfig::from_toml_str("[controller.gait]\nduty = 1.5\n").unwrap_err();
        assert!(e.contains("duty"), "{e}");
        let e = LocorefConfig::from_toml_str("[controller.gait]\ndt = \"fast\"\n").unwrap_err();
        assert!(e.contains("dt"), "{e}");
        let partial =
            LocorefConfig::from_toml_str("[controller.body]\nnominal_height = 0.3\n").unwrap();
        assert_eq!(partial.controller.body.nominal_height, 0.3);
        assert_eq!(partial.controller.body.max_position_error, 0.1);
    }

    #[test]
    fn overrides_set_values_and_name_bad_keys() {
        let base = LocorefConfig::default();
        let c = base
            .with_overrides(&[
                "train.envs=64".into(),
                "train.learning_rate = 3e-4".into(),
                "env.ablations=[\"force\"]".into(),
            ])
            .unwrap();
        assert_eq!(c.train.envs, 64);
        assert_eq!(c.train.learning_rate, 3e-4);
        assert_eq!(c.env.ablations, vec![ActionGroup::Force]);
        let e = base.with_overrides(&["train.envz=3".into()]).unwrap_err();
        assert!(e.contains("envz"), "{e}");
        let e = base.with_overrides(&["train.envs=0".into()]).unwrap_err();
        assert!(e.contains("train.envs"), "{e}");
        let e = base.with_overrides(&["nonsense".into()]).unwrap_err();
        assert!(e.contains("key.path=value"), "{e}");
        assert_eq!(base.train.iterations(), 649);
    }
}
