//! [`MpcController`]: the MPC+WBIC baseline, the backbone with its stance forces from
//! [`ConvexMpc`].

use super::{ConvexMpc, MpcConfig, MpcReference, MpcState};
use crate::controller::{ControllerConfig, LocomotionController};
use crate::planner::plan_foothold;
use crate::types::{Command, DynamicsSnapshot, References, RobotState, NLEGS};
use crate::wbic::WbicOutput;
use nalgebra::{Rotation3, Vector2, Vector3};

/// The backbone configuration of the MPC baseline: `controller` with the MPC configuration's
/// own gait cycle, swing apex and footstep planner where it sets them.
pub fn baseline_controller_config(
    controller: &ControllerConfig,
    mpc: &MpcConfig,
) -> ControllerConfig {
    let mut c = controller.clone();
    if let Some(cycle) = mpc.gait_cycle {
        c.gait.nominal_phase_increment = c.gait.dt / cycle;
    }
    if let Some(h) = mpc.swing_clearance {
        c.swing.clearance = h;
    }
    if let Some(p) = &mpc.planner {
        c.planner = p.clone();
    }
    c
}

/// Wraps into [0, 1) exactly as the gait scheduler does (a rounded-up 1.0 and non-finite → 0).
fn wrap_unit(x: f64) -> f64 {
    if !x.is_finite() {
        return 0.0;
    }
    let r = x.rem_euclid(1.0);
    if r >= 1.0 {
        0.0
    } else {
        r
    }
}

/// The MPC+WBIC baseline of one robot: the backbone's gait scheduler, Raibert planner, swing
/// trajectories and WBIC, with the stance forces from [`ConvexMpc`] instead of the policy.
#[derive(Debug, Clone)]
pub struct MpcController {
    cfg: MpcConfig,
    inner: LocomotionController,
    mpc: ConvexMpc,
    contacts: Vec<[bool; NLEGS]>,
    feet_w: Vec<[Vector3<f64>; NLEGS]>,
    forces_w: [Vector3<f64>; NLEGS],
    /// Ticks left until the next MPC solve (0: solve in this tick).
    ticks_to_solve: usize,
    /// The reference's integrated desired CoM position, world xy (`integrate_position_reference`).
    pos_des_xy_w: Vector2<f64>,
    /// Whether `pos_des_xy_w` has been set from a measurement since the last reset.
    pos_des_set: bool,
    /// The pitch/roll compensation's integrals (roll, pitch).
    rpy_int: Vector2<f64>,
}

impl MpcController {
    /// Creates the controller; the MPC step is `iterations_between_mpc` gait ticks.
    ///
    /// # Panics
    /// If `mpc` fails [`MpcConfig::validate`] or the gait configuration is invalid.
    ///
    /// The backbone runs with [`baseline_controller_config`] (the MPC configuration's gait
    /// cycle, swing apex and planner where it sets them).
    pub fn new(controller: ControllerConfig, mpc: MpcConfig) -> Self {
        let controller = baseline_controller_config(&controller, &mpc);
        let dt = mpc.iterations_between_mpc as f64 * controller.gait.dt;
        let n = mpc.horizon;
        Self {
            mpc: ConvexMpc::new(mpc.clone(), dt),
            inner: LocomotionController::new(controller),
            contacts: vec![[false; NLEGS]; n],
            feet_w: vec![[Vector3::zeros(); NLEGS]; n],
            forces_w: [Vector3::zeros(); NLEGS],
            ticks_to_solve: 0,
            pos_des_xy_w: Vector2::zeros(),
            pos_des_set: false,
            rpy_int: Vector2::zeros(),
            cfg: mpc,
        }
    }

    /// The MPC configuration.
    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }

    /// The force planner (last solve's statistics, condensed matrices).
    pub fn mpc(&self) -> &ConvexMpc {
        &self.mpc
    }

    /// The inner backbone (gait, planner, swing, WBIC).
    pub fn controller(&self) -> &LocomotionController {
        &self.inner
    }

    /// The first-step forces held since the last solve, world frame.
    pub fn forces_w(&self) -> &[Vector3<f64>; NLEGS] {
        &self.forces_w
    }

    /// The contact schedule over the horizon of the last solve.
    pub fn horizon_contacts(&self) -> &[[bool; NLEGS]] {
        &self.contacts
    }

    /// The contact points over the horizon of the last solve (stance entries only meaningful).
    pub fn horizon_feet_w(&self) -> &[[Vector3<f64>; NLEGS]] {
        &self.feet_w
    }

    /// Starts an episode at gait phase `theta0`; the next tick solves the MPC.
    pub fn reset(&mut self, theta0: f64) {
        self.inner.reset(theta0);
        self.ticks_to_solve = 0;
        self.forces_w = [Vector3::zeros(); NLEGS];
        self.pos_des_xy_w = Vector2::zeros();
        self.pos_des_set = false;
        self.rpy_int = Vector2::zeros();
    }

    /// One 2 ms tick: solves the MPC every `iterations_between_mpc` ticks (the first included)
    /// and, with [`MpcConfig::solve_on_contact_switch`], at every tick whose contacts differ from
    /// the last solve's (the count restarting there), then runs the backbone with the held
    /// forces as its stance-force references.
    pub fn tick(
        &mut self,
        state: &RobotState,
        snap: &DynamicsSnapshot,
        cmd: &Command,
    ) -> &WbicOutput {
        let x0 = MpcState::from_robot(state, &self.cfg.com_offset_b());
        let mut reference = self.reference(state, cmd);
        self.update_reference_integrals(state, &x0, &reference);
        let switch = self.cfg.solve_on_contact_switch
            && self.ticks_to_solve != 0
            && self.tick_contacts() != self.contacts[0];
        if self.ticks_to_solve == 0 || switch {
            self.ticks_to_solve = self.cfg.iterations_between_mpc;
            self.plan(state, snap, cmd);
            if self.cfg.integrate_position_reference {
                let lim = self.inner.config().body.max_position_error;
                let p = x0.com_w.xy();
                for i in 0..2 {
                    self.pos_des_xy_w[i] = p[i] + (self.pos_des_xy_w[i] - p[i]).clamp(-lim, lim);
                }
                reference.start_xy_w = Some(self.pos_des_xy_w);
            }
            if self.cfg.rpy_compensation.is_some() {
                let v_h = self.heading_velocity(state);
                reference.roll = v_h.y * self.rpy_int.x;
                reference.pitch = v_h.x * self.rpy_int.y;
            }
            self.forces_w = *self
                .mpc
                .solve(&x0, &reference, &self.contacts, &self.feet_w);
        }
        self.ticks_to_solve -= 1;
        let (_, _, yaw) = state.quat_wb.euler_angles();
        let to_heading = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).inverse();
        let gait = &self.inner.config().gait;
        let mut refs = References::neutral(0.0, gait.nominal_phase_increment);
        for leg in 0..NLEGS {
            refs.stance_force_h[leg] = to_heading * self.forces_w[leg];
        }
        self.inner.tick(state, snap, cmd, &refs)
    }

    /// The MPC reference for the current command and measured yaw (position from the measured
    /// CoM, zero roll and pitch; [`tick`](Self::tick) fills in the reference's integrated
    /// position and pitch/roll compensation where configured).
    fn reference(&self, state: &RobotState, cmd: &Command) -> MpcReference {
        let (_, _, yaw) = state.quat_wb.euler_angles();
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let ccfg = self.inner.config();
        let mut com_height = ccfg.body.nominal_height + self.cfg.com_offset_b[2];
        if ccfg.ground.body_height {
            // the backbone's local ground plane under the CoM (`[controller.ground]`)
            com_height += self.inner.ground().height_at(state.pos_w.x, state.pos_w.y);
        }
        MpcReference {
            vel_w: r * Vector3::new(cmd.vx, cmd.vy, 0.0),
            yaw_rate: cmd.yaw_rate,
            com_height,
            start_xy_w: None,
            roll: 0.0,
            pitch: 0.0,
        }
    }

    /// The measured base velocity in the heading frame (world rotated by the measured yaw).
    fn heading_velocity(&self, state: &RobotState) -> Vector3<f64> {
        let (_, _, yaw) = state.quat_wb.euler_angles();
        Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).inverse() * state.vel_w
    }

    /// Per-tick updates of the reference's integrated quantities (as Cheetah-Software's
    /// `ConvexMPCLocomotion::run` does every control tick): the desired position advances by
    /// `dt v_cmd,w` (set to the measured CoM on the first tick after a reset), and the
    /// pitch/roll integrals by `dt (0 − θ) / v`.
    fn update_reference_integrals(&mut self, state: &RobotState, x0: &MpcState, r: &MpcReference) {
        let dt = self.inner.config().gait.dt;
        if self.cfg.integrate_position_reference {
            if self.pos_des_set {
                self.pos_des_xy_w += dt * r.vel_w.xy();
            } else {
                self.pos_des_xy_w = x0.com_w.xy();
                self.pos_des_set = true;
            }
        }
        if let Some(c) = self.cfg.rpy_compensation {
            let v_h = self.heading_velocity(state);
            if v_h.x.abs() > c.min_speed_x {
                self.rpy_int.y += dt * (0.0 - x0.rpy.y) / v_h.x;
            }
            if v_h.y.abs() > c.min_speed_y {
                self.rpy_int.x += dt * (0.0 - x0.rpy.x) / v_h.y;
            }
            let l = c.integral_limit;
            self.rpy_int = self.rpy_int.map(|v| v.clamp(-l, l));
        }
    }

    /// This tick's scheduled contacts, as the backbone will compute them (θ advanced by the
    /// nominal increment): step 0 of a plan made now.
    fn tick_contacts(&self) -> [bool; NLEGS] {
        let gcfg = &self.inner.config().gait;
        let dtheta = gcfg
            .nominal_phase_increment
            .clamp(0.0, gcfg.max_phase_increment());
        let theta1 = wrap_unit(self.inner.gait().phase() + dtheta);
        std::array::from_fn(|leg| wrap_unit(theta1 - wrap_unit(gcfg.offsets[leg])) < gcfg.duty)
    }

    /// Fills the horizon's contact schedule and contact points.
    ///
    /// Phase: step k starts `1 + k · iterations_between_mpc` ticks ahead of the scheduler's
    /// current θ at the nominal increment (the backbone advances θ before it computes contacts,
    /// so step 0 has exactly the contacts of this tick). Contact points: a leg in its current
    /// stance uses its measured foot centre lowered by the foot radius; a leg that lands within
    /// the horizon (it is swinging, or lifts off and lands again) uses the Raibert planner's
    /// foothold for its next touchdown, evaluated on the measured state with t_rem the time
    /// left to that touchdown (for a swinging leg this is exactly the backbone's swing target).
    fn plan(&mut self, state: &RobotState, snap: &DynamicsSnapshot, cmd: &Command) {
        let ccfg = self.inner.config();
        let gcfg = &ccfg.gait;
        let dtheta = gcfg
            .nominal_phase_increment
            .clamp(0.0, gcfg.max_phase_increment());
        let step_dtheta = self.cfg.iterations_between_mpc as f64 * dtheta;
        let theta1 = wrap_unit(self.inner.gait().phase() + dtheta);
        let leg_phase: [f64; NLEGS] =
            std::array::from_fn(|leg| wrap_unit(theta1 - wrap_unit(gcfg.offsets[leg])));
        // With solves at the contact switches, steps k >= 1 start on segment boundaries where a
        // switch may fall exactly; their contacts are read half a tick in, so that the rounding
        // of the accumulated phase cannot move a switch by a whole step.
        let margin = if self.cfg.solve_on_contact_switch {
            0.5 * dtheta
        } else {
            0.0
        };
        for (k, c) in self.contacts.iter_mut().enumerate() {
            for leg in 0..NLEGS {
                let th = if k == 0 {
                    leg_phase[leg]
                } else {
                    wrap_unit(leg_phase[leg] + k as f64 * step_dtheta + margin)
                };
                c[leg] = th < gcfg.duty;
            }
        }

        let r_wb = state.quat_wb.to_rotation_matrix().into_inner();
        let t_st = self.inner.gait().stance_duration();
        let radius = Vector3::new(0.0, 0.0, ccfg.legs.foot_radius);
        let v_cmd_b = Vector3::new(cmd.vx, cmd.vy, 0.0);
        for leg in 0..NLEGS {
            let in_stance = leg_phase[leg] < gcfg.duty;
            let to_touchdown = 1.0 - leg_phase[leg]; // phase left until the next touchdown
            let mut touchdown: Option<Vector3<f64>> = None;
            for k in 0..self.contacts.len() {
                if !self.contacts[k][leg] {
                    continue;
                }
                self.feet_w[k][leg] = if in_stance
                    && (k as f64 * step_dtheta + if k == 0 { 0.0 } else { margin }) < to_touchdown
                {
                    snap.foot_pos_w[leg] - radius
                } else {
                    let mut p = *touchdown.get_or_insert_with(|| {
                        let t_rem = if dtheta > 0.0 {
                            to_touchdown * gcfg.dt / dtheta
                        } else {
                            gcfg.max_phase_duration
                        };
                        plan_foothold(
                            &ccfg.planner,
                            &state.pos_w,
                            &r_wb,
                            &ccfg.planner.foothold_offset_b(
                                leg,
                                &Vector3::from(ccfg.legs.hip_offset_b[leg]),
                                &v_cmd_b,
                            ),
                            &v_cmd_b,
                            cmd.yaw_rate,
                            &state.vel_w,
                            state.pos_w.z,
                            t_st,
                            t_rem,
                            &Vector2::zeros(),
                        )
                    });
                    if ccfg.ground.footholds {
                        // the backbone lands it on the local ground plane (`[controller.ground]`)
                        p.z += self.inner.ground().height_at(p.x, p.y);
                    }
                    p
                };
            }
        }
    }
}
