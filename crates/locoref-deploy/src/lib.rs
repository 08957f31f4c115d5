//! The deployable controller: what runs on a robot. Every 2 ms it takes the IMU and joint
//! encoder readings and the operator's command and returns one joint command per motor
//! (feed-forward torque, position and velocity targets, PD gains: the fields of the Go2's
//! low-level motor command). Inside: the base state estimator, the gait scheduler, footstep
//! planner, swing trajectories and WBIC of the backbone, and (optionally) the learned
//! supervisor, which runs every fifth tick (100 Hz) on the 54-D observation built from the
//! estimate.
//!
//! MuJoCo is used only as a dynamics library (M, h, J, J̇q̇ at the estimated state) on a
//! scratch data of its own; nothing of a simulated world is read. See docs/deploy.md.

use locoref_control::types::{DynamicsSnapshot, RobotState, SensorReadings, NJ};
use locoref_control::{Command, LocomotionController, References};
use locoref_env::action::{decode, sanitize, ACTION_DIM};
use locoref_env::config::Driver;
use locoref_env::env::{write_structured_observation, OBS_DIM};
use locoref_env::estimation::{EstimatorFrontEnd, StartAt};
use locoref_env::SimConfig;
use locoref_model::{DynamicsEvaluator, Go2Model};
use locoref_rl::Policy;

/// One tick's command for the twelve motors (paper joint order FR, FL, HR, HL ×
/// abduction, hip, knee); the motor applies τ = τ_ff + k_p (q_des − q) + k_d (q̇_des − q̇).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointCommand {
    /// Feed-forward torque τ_ff (N·m).
    pub tau_ff: [f64; NJ],
    /// Position target q_des (rad).
    pub q_des: [f64; NJ],
    /// Velocity target q̇_des (rad/s).
    pub qd_des: [f64; NJ],
    /// Position gain k_p (N·m/rad).
    pub kp: [f64; NJ],
    /// Velocity gain k_d (N·m·s/rad).
    pub kd: [f64; NJ],
}

impl JointCommand {
    /// The safe output for readings the stack cannot use: no torque, no position gain, a
    /// velocity gain of `kd` towards zero velocity (the motors damp the joints; the robot
    /// sinks down slowly instead of kicking).
    pub fn damping(kd: f64) -> Self {
        Self {
            kd: [kd; NJ],
            ..Self::default()
        }
    }

    /// The torques the motors apply at joint positions `q` and velocities `qd`.
    pub fn torques(&self, q: &[f64; NJ], qd: &[f64; NJ]) -> [f64; NJ] {
        std::array::from_fn(|j| {
            self.tau_ff[j]
                + self.kp[j] * (self.q_des[j] - q[j])
                + self.kd[j] * (self.qd_des[j] - qd[j])
        })
    }
}

/// What the last [`DeployStack::step`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepStatus {
    /// The controller ran.
    Controlled,
    /// The readings had a non-finite entry: the damping command was returned and the
    /// estimator and controller were left as they were.
    RejectedReadings,
}

/// Joint damping of the safe output (N·m·s/rad).
pub const SAFE_DAMPING: f64 = 1.0;

/// The 500 Hz controller from sensors to joint commands (see the crate docs).
pub struct DeployStack {
    cfg: SimConfig,
    controller: LocomotionController,
    dynamics: DynamicsEvaluator,
    front: EstimatorFrontEnd,
    policy: Option<Policy>,
    snapshot: DynamicsSnapshot,
    state: RobotState,
    obs: Vec<f32>,
    raw_action: Vec<f32>,
    action: [f64; ACTION_DIM],
    refs: References,
    ticks: u64,
    out: JointCommand,
    status: StepStatus,
    rejected: u64,
}

impl DeployStack {
    /// A stack for the Go2 `model` with the backbone, estimator and policy rate of `cfg`,
    /// supervised by `policy` (a structured-action policy, 54 → 25) or, without one, with the
    /// backbone's neutral references.
    pub fn new(model: &Go2Model, cfg: &SimConfig, policy: Option<Policy>) -> Result<Self, String> {
        cfg.env.validate()?;
        if cfg.env.driver != Driver::Structured {
            return Err(format!(
                "the deployable stack runs the backbone with structured references, not \
                 env.driver = {:?}",
                cfg.env.driver
            ));
        }
        if let Some(p) = &policy {
            if (p.obs_dim(), p.act_dim()) != (OBS_DIM, ACTION_DIM) {
                return Err(format!(
                    "the policy maps {} observations to {} actions; the stack needs a \
                     structured-action policy ({OBS_DIM} → {ACTION_DIM})",
                    p.obs_dim(),
                    p.act_dim()
                ));
            }
        }
        let mut stack = Self {
            cfg: cfg.clone(),
            controller: LocomotionController::new(cfg.controller.clone()),
            dynamics: DynamicsEvaluator::new(model),
            front: EstimatorFrontEnd::new(&cfg.env.estimator),
            policy,
            snapshot: DynamicsSnapshot::default(),
            state: RobotState::default(),
            obs: vec![0.0; OBS_DIM],
            raw_action: vec![0.0; ACTION_DIM],
            action: [0.0; ACTION_DIM],
            refs: decode(&[0.0; ACTION_DIM]),
            ticks: 0,
            out: JointCommand::damping(SAFE_DAMPING),
            status: StepStatus::Controlled,
            rejected: 0,
        };
        stack.reset();
        Ok(stack)
    }

    /// The configuration it runs with (backbone, estimator, policy rate).
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Starts over: gait phase 0, neutral references, the estimator re-initialized from the
    /// next readings (standing on the ground, at rest).
    pub fn reset(&mut self) {
        self.controller.reset(0.0);
        self.front.restart();
        self.action = [0.0; ACTION_DIM];
        self.refs = decode(&self.action);
        self.ticks = 0;
    }

    /// One 2 ms tick: estimate, every `env.ticks_per_step`-th tick the policy's references,
    /// then scheduler, planner and WBIC; returns the joint command. Readings with a
    /// non-finite entry give [`JointCommand::damping`] and [`StepStatus::RejectedReadings`].
    pub fn step(&mut self, readings: &SensorReadings, command: &Command) -> &JointCommand {
        if !readings.is_finite()
            || ![command.vx, command.vy, command.yaw_rate]
                .iter()
                .all(|v| v.is_finite())
        {
            self.out = JointCommand::damping(SAFE_DAMPING);
            self.status = StepStatus::RejectedReadings;
            self.rejected += 1;
            return &self.out;
        }
        let dynamics = &mut self.dynamics;
        self.front.measure(
            readings,
            StartAt::Standing,
            self.controller.gait(),
            self.cfg.controller.gait.dt,
            |s, snap| dynamics.evaluate(s, snap),
            &mut self.snapshot,
            &mut self.state,
        );
        if self.ticks % self.cfg.env.ticks_per_step as u64 == 0 {
            self.update_references(command);
        }
        self.controller
            .tick(&self.state, &self.snapshot, command, &self.refs);
        let w = self.controller.wbic_output();
        let contact = self.controller.info().contact;
        let c = &self.cfg.controller.wbic;
        for j in 0..NJ {
            let (leg, kind) = (j / 3, j % 3);
            let (kp, kd) = if contact[leg] {
                (c.kp_joint_stance[kind], c.kd_joint_stance[kind])
            } else {
                (c.kp_joint_swing[kind], c.kd_joint_swing[kind])
            };
            self.out.tau_ff[j] = w.tau_ff[j];
            self.out.q_des[j] = w.q_des[j];
            self.out.qd_des[j] = w.qd_des[j];
            self.out.kp[j] = kp;
            self.out.kd[j] = kd;
        }
        self.ticks += 1;
        self.status = StepStatus::Controlled;
        &self.out
    }

    fn update_references(&mut self, command: &Command) {
        let Some(policy) = self.policy.as_mut() else {
            return;
        };
        write_structured_observation(
            command.vx,
            &self.state,
            self.state.pos_w.z,
            self.controller.gait(),
            &self.snapshot,
            self.cfg.controller.body.nominal_height,
            &mut self.obs,
        );
        policy.act_one(&self.obs, &mut self.raw_action);
        // A non-finite action (never expected of a trained policy) keeps the neutral one.
        if sanitize(&self.raw_action, &self.cfg.env.ablations, &mut self.action).is_err() {
            self.action = [0.0; ACTION_DIM];
        }
        self.refs = decode(&self.action);
    }

    /// What the last step did.
    pub fn status(&self) -> StepStatus {
        self.status
    }

    /// Steps whose readings were rejected since construction.
    pub fn rejected_steps(&self) -> u64 {
        self.rejected
    }

    /// The estimated state the controller and the policy read.
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// The last observation given to the policy.
    pub fn observation(&self) -> &[f32] {
        &self.obs
    }

    /// The references in use (decoded from the policy's last action).
    pub fn references(&self) -> &References {
        &self.refs
    }

    /// Ticks since the last reset.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Whether a learned policy supervises the backbone.
    pub fn has_policy(&self) -> bool {
        self.policy.is_some()
    }
}
