//! The paper's structured action (Table I): a 100 Hz policy's 25-D residuals and feedforward
//! terms supervise the backbone (scheduler + Raibert planner + WBIC) at every 2 ms tick; the
//! 54-D observation of Table II and the reward of Table III.

use super::{ActionInterface, InterfaceDims, MeteredTorques, RefusedAction};
use crate::action::{channel_name, decode, sanitize, ACTION_DIM};
use crate::episode::FallReason;
use crate::reward::{self, RewardInputs, N_TERMS};
use crate::world::World;
use locoref_control::types::{RobotState, NJ};
use locoref_control::References;
use nalgebra::Vector3;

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

/// Per-environment state of the structured action: the held and the previous action, their
/// decoded references, and the body velocity of the previous step (the acceleration term).
#[derive(Clone, Debug)]
pub struct Structured {
    action: [f64; ACTION_DIM],
    prev_action: [f64; ACTION_DIM],
    refs: References,
    prev_vel_w: Vector3<f64>,
}

impl Default for Structured {
    fn default() -> Self {
        Self::new()
    }
}

impl Structured {
    /// Sizes of the structured policy's input and output and its reward terms.
    pub const DIMS: InterfaceDims = InterfaceDims {
        obs: OBS_DIM,
        action: ACTION_DIM,
        reward_terms: &reward::TERM_NAMES,
    };

    /// A zero action held (the backbone alone); [`ActionInterface::reset`] starts an episode.
    pub fn new() -> Self {
        Self {
            action: [0.0; ACTION_DIM],
            prev_action: [0.0; ACTION_DIM],
            refs: References::default(),
            prev_vel_w: Vector3::zeros(),
        }
    }

    /// The references the held action decodes to.
    pub fn references(&self) -> &References {
        &self.refs
    }
}

impl ActionInterface for Structured {
    fn dims(&self) -> InterfaceDims {
        Self::DIMS
    }

    fn uses_dynamics_snapshot(&self) -> bool {
        true
    }

    fn reset(&mut self, world: &mut World, _command_sampled: bool) {
        self.action = [0.0; ACTION_DIM];
        self.prev_action = [0.0; ACTION_DIM];
        self.refs = decode(&self.action);
        self.prev_vel_w = world.plant.sim.state().vel_w;
    }

    fn decode(&mut self, raw: &[f32], world: &World) -> Result<(), RefusedAction> {
        let mut action = [0.0; ACTION_DIM];
        sanitize(raw, &world.cfg.env.ablations, &mut action).map_err(|e| RefusedAction {
            channel: e.channel,
            value: e.value,
            name: channel_name(e.channel),
        })?;
        self.prev_action = self.action;
        self.action = action;
        self.refs = decode(&action);
        Ok(())
    }

    #[inline]
    fn torques(&mut self, world: &mut World) -> [f64; NJ] {
        world
            .plant
            .control(&world.measured, &world.command, &self.refs)
    }

    fn finish_step(
        &mut self,
        world: &mut World,
        fall: Option<FallReason>,
        terms: &mut [f32],
    ) -> f32 {
        let cfg = &world.cfg;
        let truth = &world.plant.state;
        let r = if fall.is_some() {
            terms.fill(0.0);
            cfg.env.fall_reward as f32
        } else {
            let (ch, sh) = (world.heading_cmd.cos(), world.heading_cmd.sin());
            let d = truth.pos_w.xy() - world.path_w;
            let inputs = RewardInputs {
                vel_w: truth.vel_w,
                prev_vel_w: self.prev_vel_w,
                dt: cfg.controller.gait.dt * cfg.env.ticks_per_step as f64,
                omega_w: truth.quat_wb * truth.omega_b,
                quat_wb: truth.quat_wb,
                z: truth.pos_w.z,
                z_ref: cfg.controller.body.nominal_height,
                heading_cmd: world.heading_cmd,
                path_offset_y: -sh * d.x + ch * d.y,
                cmd: [world.command.vx, world.command.vy, world.command.yaw_rate],
                action: self.action,
                prev_action: self.prev_action,
            };
            let (r, weighted) = reward::reward(&inputs);
            for i in 0..N_TERMS {
                terms[i] = weighted[i] as f32;
            }
            r as f32
        };
        self.prev_vel_w = truth.vel_w;
        r
    }

    fn observe(&self, world: &World, obs: &mut [f32]) {
        let height = if world.reads_estimate() {
            world.measured.pos_w.z
        } else {
            world.plant.state.pos_w.z
        };
        write_structured_observation(
            world.command.vx,
            &world.measured,
            height,
            world.plant.backbone().gait(),
            &world.plant.snapshot,
            world.cfg.controller.body.nominal_height,
            obs,
        );
    }

    fn metered_torques<'w>(&self, world: &'w World) -> MeteredTorques<'w> {
        let w = world.plant.backbone().wbic_output();
        MeteredTorques {
            tau: &w.tau,
            qp_solved: w.qp_ok,
        }
    }
}

/// The structured policy's 54-D observation (Table II) from the state the controller reads:
/// command, body velocities, attitude, joints, scheduled contacts, feet relative to the base in
/// the body frame (from `snapshot`), mean swing phase, `height` and the nominal height.
pub fn write_structured_observation(
    command_vx: f64,
    s: &RobotState,
    height: f64,
    gait: &locoref_control::gait::GaitScheduler,
    snapshot: &locoref_control::DynamicsSnapshot,
    nominal_height: f64,
    o: &mut [f32],
) {
    assert_eq!(o.len(), OBS_DIM, "observation buffer length");
    let q_bw = s.quat_wb.inverse();
    let v_b = q_bw * s.vel_w;
    let rpy = s.rpy();
    o[0] = command_vx as f32;
    for k in 0..3 {
        o[1 + k] = v_b[k] as f32;
        o[4 + k] = s.omega_b[k] as f32;
        o[7 + k] = rpy[k] as f32;
    }
    for j in 0..NJ {
        o[10 + j] = s.q[j] as f32;
        o[22 + j] = s.qd[j] as f32;
    }
    for leg in 0..4 {
        o[34 + leg] = if gait.contact(leg) { 1.0 } else { 0.0 };
        let p_b = q_bw * (snapshot.foot_pos_w[leg] - s.pos_w);
        for k in 0..3 {
            o[38 + 3 * leg + k] = p_b[k] as f32;
        }
    }
    let sbar = gait.mean_swing_phase();
    let ang = 2.0 * std::f64::consts::PI * sbar;
    o[50] = ang.sin() as f32;
    o[51] = ang.cos() as f32;
    o[52] = height as f32;
    o[53] = nominal_height as f32;
}
