//! The locomotion controller of one robot: gait scheduler → footstep planner → swing
//! trajectories → body references → WBIC, one 2 ms tick at a time (paper Fig. 1).

use crate::gait::{GaitConfig, GaitScheduler};
use crate::ground::{GroundConfig, LocalGround};
use crate::planner::{plan_foothold, PlannerConfig};
use crate::swing::{SwingConfig, SwingTrajectory};
use crate::types::{Command, DynamicsSnapshot, References, RobotState, NLEGS};
use crate::wbic::{Wbic, WbicConfig, WbicOutput, WbicTargets};
use nalgebra::{Rotation3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Body-reference parameters (paper Sec. II-B).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BodyConfig {
    /// Nominal stance height z_ref of the base origin (m).
    pub nominal_height: f64,
    /// Limit on each horizontal component of the desired-minus-measured body position (m).
    pub max_position_error: f64,
}

impl Default for BodyConfig {
    fn default() -> Self {
        Self {
            nominal_height: 0.32,
            max_position_error: 0.1,
        }
    }
}

/// Geometry the planner needs (from `locoref-model`'s constants; paper leg order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LegGeometry {
    /// Nominal foot position under each shoulder, body frame: the hip offset p_hip,ℓ^b of eq. 4 (m).
    pub hip_offset_b: [[f64; 3]; NLEGS],
    /// Foot sphere radius: the tracked foot point is the sphere centre, this far above the
    /// contact point whose touchdown height the planner sets (m).
    pub foot_radius: f64,
}

impl Default for LegGeometry {
    fn default() -> Self {
        // Go2: hip (abduction) joint at (±0.1934, ±0.0465) plus the 0.0955 thigh offset outward.
        let (x, y) = (0.1934, 0.142);
        Self {
            hip_offset_b: [[x, -y, 0.0], [x, y, 0.0], [-x, -y, 0.0], [-x, y, 0.0]],
            foot_radius: 0.022,
        }
    }
}

/// Everything that parameterizes the backbone.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Gait scheduler (eq. 3).
    pub gait: GaitConfig,
    /// Footstep planner (eq. 4–6).
    pub planner: PlannerConfig,
    /// Swing trajectories.
    pub swing: SwingConfig,
    /// Body references.
    pub body: BodyConfig,
    /// Leg geometry.
    pub legs: LegGeometry,
    /// Whole-body impulse control (eq. 7–9).
    pub wbic: WbicConfig,
    /// Which references follow the local ground from the stance feet (`crate::ground`); not
    /// written at its default (the paper's flat floor).
    #[serde(skip_serializing_if = "GroundConfig::is_default")]
    pub ground: GroundConfig,
}

/// Diagnostics of the last tick, for logging and tests.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TickInfo {
    /// Scheduled contacts used in this tick.
    pub contact: [bool; NLEGS],
    /// Current touchdown targets (foot centre), world frame.
    pub foothold_w: [Vector3<f64>; NLEGS],
    /// Desired base position, world frame.
    pub body_pos_des_w: Vector3<f64>,
    /// Desired yaw (rad).
    pub yaw_des: f64,
}

/// One robot's model-based backbone: takes the measured state and [`References`] and returns
/// joint torques for one 2 ms tick, allocation-free.
#[derive(Debug, Clone)]
pub struct LocomotionController {
    cfg: ControllerConfig,
    gait: GaitScheduler,
    swing: [SwingTrajectory; NLEGS],
    prev_contact: [bool; NLEGS],
    body_pos_des_w: Vector3<f64>,
    yaw_des: f64,
    wbic: Wbic,
    targets: WbicTargets,
    info: TickInfo,
    initialized: bool,
    /// The local ground from the stance feet (`cfg.ground`).
    ground: LocalGround,
}

impl LocomotionController {
    /// Creates a controller; call [`reset`](Self::reset) before the first tick of an episode.
    pub fn new(cfg: ControllerConfig) -> Self {
        let z = Vector3::zeros();
        Self {
            gait: GaitScheduler::new(cfg.gait.clone()),
            swing: std::array::from_fn(|_| SwingTrajectory::new(z, z, cfg.swing.clearance)),
            prev_contact: [true; NLEGS],
            body_pos_des_w: z,
            yaw_des: 0.0,
            wbic: Wbic::new(cfg.wbic.clone()),
            targets: WbicTargets::default(),
            info: TickInfo::default(),
            initialized: false,
            ground: LocalGround::default(),
            cfg,
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// The gait scheduler (phase, contacts, swing progress).
    pub fn gait(&self) -> &GaitScheduler {
        &self.gait
    }

    /// Diagnostics of the last tick.
    pub fn info(&self) -> &TickInfo {
        &self.info
    }

    /// The WBIC targets of the last tick: body references and the swing feet's reference
    /// positions, velocities and accelerations (world frame).
    pub fn targets(&self) -> &WbicTargets {
        &self.targets
    }

    /// The local ground from the stance feet (updated only with `[controller.ground]` on).
    pub fn ground(&self) -> &LocalGround {
        &self.ground
    }

    /// The last WBIC output.
    pub fn wbic_output(&self) -> &WbicOutput {
        self.wbic.output()
    }

    /// Starts an episode at gait phase `theta0`; the body references are anchored at the first
    /// tick's measured state.
    pub fn reset(&mut self, theta0: f64) {
        self.gait.reset(theta0);
        self.prev_contact = [true; NLEGS];
        self.initialized = false;
    }

    /// First tick: the body and yaw references start at the measured pose, each swing at its
    /// foot, the local ground plane under the feet.
    fn initialize(&mut self, state: &RobotState, snap: &DynamicsSnapshot, yaw: f64) {
        self.body_pos_des_w = state.pos_w;
        self.yaw_des = yaw;
        for leg in 0..NLEGS {
            self.swing[leg] = SwingTrajectory::new(
                snap.foot_pos_w[leg],
                snap.foot_pos_w[leg],
                self.cfg.swing.clearance,
            );
        }
        if self.cfg.ground.enabled() {
            self.ground.reset(&self.cfg.ground, &snap.foot_pos_w);
        }
        self.initialized = true;
    }

    /// This tick's body references: the commanded body velocity v_cmd^b = command + residual;
    /// yaw integrates the yaw-rate command; the horizontal velocity is integrated in world
    /// coordinates with the position error limited; the height is nominal + residual (above
    /// the local ground when `[controller.ground] body_height`).
    fn body_reference(
        &mut self,
        state: &RobotState,
        cmd: &Command,
        refs: &References,
    ) -> BodyReference {
        let dt = self.cfg.gait.dt;
        let v_cmd_b = Vector3::new(
            cmd.vx + refs.vel_residual_b.x,
            cmd.vy + refs.vel_residual_b.y,
            0.0,
        );
        let yaw_rate_des = cmd.yaw_rate + refs.yaw_rate_residual;
        self.yaw_des += yaw_rate_des * dt;
        let r_yaw_des = Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_des);
        let v_des_w = r_yaw_des * v_cmd_b;
        let lim = self.cfg.body.max_position_error;
        let mut p_des = self.body_pos_des_w + v_des_w * dt;
        for k in 0..2 {
            p_des[k] = state.pos_w[k] + (p_des[k] - state.pos_w[k]).clamp(-lim, lim);
        }
        p_des.z = self.cfg.body.nominal_height + refs.height_residual;
        if self.cfg.ground.body_height {
            p_des.z += self.ground.height_at(p_des.x, p_des.y);
        }
        self.body_pos_des_w = p_des;
        BodyReference {
            v_cmd_b,
            yaw_rate_des,
            r_yaw_des,
            v_des_w,
            p_des,
        }
    }

    /// One 2 ms tick: advances the scheduler by the references' phase increment, plans
    /// footholds and swing targets, integrates the body references and runs WBIC.
    pub fn tick(
        &mut self,
        state: &RobotState,
        snap: &DynamicsSnapshot,
        cmd: &Command,
        refs: &References,
    ) -> &WbicOutput {
        let (_, _, yaw) = state.quat_wb.euler_angles();
        if !self.initialized {
            self.initialize(state, snap, yaw);
        }

        // Gait scheduler (eq. 3).
        self.gait.step(refs.phase_increment);
        let contact = self.gait.contacts();
        let t_st = self.gait.stance_duration();
        let t_sw = self.gait.swing_duration();
        if self.cfg.ground.enabled() {
            self.ground
                .update(&self.cfg.ground, &contact, &snap.foot_pos_w);
        }

        let BodyReference {
            v_cmd_b,
            yaw_rate_des,
            r_yaw_des,
            v_des_w,
            p_des,
        } = self.body_reference(state, cmd, refs);

        // Heading frame (measured yaw) for the policy's forces and foothold residuals.
        let r_heading = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let r_wb = state.quat_wb.to_rotation_matrix().into_inner();

        let t = &mut self.targets;
        t.contact = contact;
        for leg in 0..NLEGS {
            t.f_des_w[leg] = r_heading * refs.stance_force_h[leg];
            if !contact[leg] {
                if self.prev_contact[leg] {
                    // Lift-off: the swing starts where the foot is.
                    self.swing[leg] = SwingTrajectory::new(
                        snap.foot_pos_w[leg],
                        snap.foot_pos_w[leg],
                        self.cfg.swing.clearance,
                    );
                }
                let s = self.gait.swing_progress(leg);
                let t_rem = (1.0 - s) * t_sw;
                let residual_w = (r_heading
                    * Vector3::new(
                        refs.foothold_residual_h[leg].x,
                        refs.foothold_residual_h[leg].y,
                        0.0,
                    ))
                .xy();
                let hip = self.cfg.planner.foothold_offset_b(
                    leg,
                    &Vector3::from(self.cfg.legs.hip_offset_b[leg]),
                    &v_cmd_b,
                );
                let mut target = plan_foothold(
                    &self.cfg.planner,
                    &state.pos_w,
                    &r_wb,
                    &hip,
                    &v_cmd_b,
                    yaw_rate_des,
                    &state.vel_w,
                    state.pos_w.z,
                    t_st,
                    t_rem,
                    &Vector2::new(residual_w.x, residual_w.y),
                );
                if self.cfg.ground.footholds {
                    // the contact point's touchdown height above the local ground there
                    target.z += self.ground.height_at(target.x, target.y);
                }
                target.z += self.cfg.legs.foot_radius;
                self.swing[leg].set_target(target);
                self.info.foothold_w[leg] = target;
                let sample = self.swing[leg].evaluate(s, self.gait.swing_rate());
                t.swing_pos_w[leg] = sample.pos_w;
                t.swing_vel_w[leg] = sample.vel_w;
                t.swing_acc_w[leg] = sample.acc_w;
            } else {
                self.info.foothold_w[leg] = snap.foot_pos_w[leg];
            }
        }
        self.prev_contact = contact;

        t.body_pos_w = p_des;
        t.body_vel_w = v_des_w;
        t.body_acc_w = Vector3::zeros();
        t.body_rot_w = r_yaw_des;
        t.body_omega_w = Vector3::new(0.0, 0.0, yaw_rate_des);
        t.body_omegadot_w = Vector3::zeros();

        self.info.contact = contact;
        self.info.body_pos_des_w = p_des;
        self.info.yaw_des = self.yaw_des;
        self.wbic.update(state, snap, &self.targets)
    }
}

/// The body references of one tick (see `LocomotionController::body_reference`).
struct BodyReference {
    /// Commanded body velocity v_cmd^b (command + residual), body frame.
    v_cmd_b: Vector3<f64>,
    /// Commanded yaw rate (command + residual).
    yaw_rate_des: f64,
    /// Desired yaw as a rotation.
    r_yaw_des: Rotation3<f64>,
    /// Desired body velocity, world frame.
    v_des_w: Vector3<f64>,
    /// Desired body position, world frame.
    p_des: Vector3<f64>,
}
