//! The joint-space baseline's interface (paper Sec. III-C): 12 clipped joint-position offsets
//! held for the step's ticks of joint PD, the recipe's command resampling, heading command and
//! planar pushes after the physics, its 48-D observation and reward (the formulas are in
//! [`crate::joint`]).

use super::{ActionInterface, InterfaceDims, MeteredTorques, RefusedAction};
use crate::episode::FallReason;
use crate::joint::{self, AirTime, JOINT_ACTION_DIM, JOINT_N_TERMS, JOINT_OBS_DIM};
use crate::world::World;
use locoref_control::types::NJ;
use locoref_model::constants::{JOINT_KINDS, PAPER_LEGS};
use locoref_model::{Go2Model, LegContacts};
use rand::Rng;

/// Per-environment state of the joint-space recipe.
#[derive(Clone, Debug)]
pub struct JointSpace {
    default_q: [f64; NJ],
    soft_limits: [[f64; 2]; NJ],
    actions: [f64; NJ],
    last_actions: [f64; NJ],
    last_qd: [f64; NJ],
    air: AirTime,
    contacts: LegContacts,
    /// (v_x, v_y, ω_z) commands as the policy sees them.
    commands: [f64; 3],
    /// The sampled absolute heading target; `None`: follow the integrated command heading.
    heading_target: Option<f64>,
    /// Whether commands are the recipe's samples (resampled) or fixed by the episode.
    sampled: bool,
    /// Policy steps since construction (the push clock).
    push_counter: u64,
}

impl JointSpace {
    /// Sizes of the joint-space policy's input and output and its reward terms.
    pub const DIMS: InterfaceDims = InterfaceDims {
        obs: JOINT_OBS_DIM,
        action: JOINT_ACTION_DIM,
        reward_terms: &joint::JOINT_TERM_NAMES,
    };

    /// The recipe's default stance and soft limits (over `model`'s joint ranges) from
    /// `cfg.env.joint`; [`ActionInterface::reset`] starts an episode.
    pub fn new(model: &Go2Model, cfg: &crate::SimConfig) -> Self {
        let j = &cfg.env.joint;
        Self {
            default_q: j.default_q(),
            soft_limits: j.soft_limits(&model.joint_range),
            actions: [0.0; NJ],
            last_actions: [0.0; NJ],
            last_qd: [0.0; NJ],
            air: AirTime::default(),
            contacts: LegContacts::default(),
            commands: [0.0; 3],
            heading_target: None,
            sampled: false,
            push_counter: 0,
        }
    }

    /// The policy's current (v_x, v_y, ω_z) command.
    pub fn commands(&self) -> [f64; 3] {
        self.commands
    }

    /// Draws the recipe's commands (v_x, v_y, heading or ω_z); small planar commands are zeroed.
    fn resample_commands(&mut self, world: &mut World) {
        let c = &world.cfg.env.joint.commands;
        let rng = &mut world.rng;
        let mut draw = |r: [f64; 2]| {
            if r[0] < r[1] {
                rng.random_range(r[0]..=r[1])
            } else {
                r[0]
            }
        };
        let (vx, vy) = (draw(c.lin_vel_x), draw(c.lin_vel_y));
        let (heading, yaw) = if c.heading_command {
            (Some(draw(c.heading)), 0.0)
        } else {
            (None, draw(c.ang_vel_yaw))
        };
        let keep = (vx * vx + vy * vy).sqrt() > c.zero_below;
        self.commands = if keep { [vx, vy, yaw] } else { [0.0, 0.0, yaw] };
        self.heading_target = heading;
    }

    /// Heading mode: ω_z command = clip(0.5 · wrap(ψ_target − ψ), ±1), with ψ_target the
    /// sampled heading (training) or the episode command's integrated heading (evaluation).
    fn update_yaw_command(&mut self, world: &World) {
        if !world.cfg.env.joint.commands.heading_command {
            return;
        }
        let yaw = world.plant.sim.state().rpy().z;
        let target = self.heading_target.unwrap_or(world.heading_cmd);
        self.commands[2] = (0.5 * joint::wrap_to_pi(target - yaw)).clamp(-1.0, 1.0);
    }

    /// The recipe's push: every `push_interval` a random planar base velocity (not after a
    /// fall); the world records the body-frame velocity change.
    fn maybe_push(&mut self, world: &mut World, fall: Option<FallReason>, policy_dt: f64) {
        self.push_counter += 1;
        let jc = &world.cfg.env.joint;
        let pushing = jc.push_interval > 0.0 && fall.is_none();
        if !pushing {
            return;
        }
        let every = (jc.push_interval / policy_dt).ceil().max(1.0) as u64;
        if !self.push_counter.is_multiple_of(every) {
            return;
        }
        let m = jc.max_push_vel_xy;
        let (vx, vy) = (
            world.rng.random_range(-m..=m),
            world.rng.random_range(-m..=m),
        );
        let before_w = world.plant.sim.state().vel_w;
        world.plant.sim.set_base_velocity_xy_w(vx, vy);
        world.plant.sim.read_state(&mut world.plant.state);
        let dv_w = world.plant.state.vel_w - before_w;
        world.step_dv_b = Some(world.plant.state.quat_wb.inverse() * dv_w);
    }
}

impl ActionInterface for JointSpace {
    fn dims(&self) -> InterfaceDims {
        Self::DIMS
    }

    fn uses_dynamics_snapshot(&self) -> bool {
        // no model-based controller in the loop
        false
    }

    /// Resets the recipe's episode state; with `command_sampled` the recipe's commands are
    /// drawn (training), else the episode's fixed command is used with the integrated heading.
    fn reset(&mut self, world: &mut World, command_sampled: bool) {
        self.actions = [0.0; NJ];
        self.last_actions = [0.0; NJ];
        self.last_qd = [0.0; NJ];
        self.air = AirTime::default();
        self.sampled = command_sampled;
        let c = world.command;
        self.commands = [c.vx, c.vy, c.yaw_rate];
        self.heading_target = None;
        if command_sampled {
            self.resample_commands(world);
        }
        self.update_yaw_command(world);
    }

    fn decode(&mut self, raw: &[f32], world: &World) -> Result<(), RefusedAction> {
        let mut actions = [0.0; NJ];
        joint::clip_actions(raw, world.cfg.env.joint.clip_actions, &mut actions).map_err(
            |(channel, value)| RefusedAction {
                channel,
                value,
                name: format!(
                    "{} {} offset",
                    PAPER_LEGS[channel / 3],
                    JOINT_KINDS[channel % 3]
                ),
            },
        )?;
        self.last_actions = self.actions;
        self.actions = actions;
        Ok(())
    }

    #[inline]
    fn torques(&mut self, world: &mut World) -> [f64; NJ] {
        let n = &world.cfg.env.noise;
        let fb = if n.enabled && n.on_controller_feedback {
            &world.measured
        } else {
            &world.plant.state
        };
        joint::pd_torques(
            &world.cfg.env.joint,
            &self.default_q,
            &self.actions,
            &fb.q,
            &fb.qd,
        )
    }

    /// The recipe's post-step order: command resampling and heading, push, then the reward
    /// on the true state after the step (the termination term at a fall).
    fn finish_step(
        &mut self,
        world: &mut World,
        fall: Option<FallReason>,
        terms: &mut [f32],
    ) -> f32 {
        let policy_dt = world.cfg.controller.gait.dt * world.cfg.env.ticks_per_step as f64;
        let resample_every = (world.cfg.env.joint.commands.resampling_time / policy_dt)
            .round()
            .max(1.0) as u32;
        if self.sampled && world.steps.is_multiple_of(resample_every) {
            self.resample_commands(world);
        }
        self.update_yaw_command(world);
        self.maybe_push(world, fall, policy_dt);
        world.plant.sim.read_state(&mut world.plant.state);
        world.plant.sim.leg_contacts(&mut self.contacts);
        let inputs = joint::JointRewardInputs {
            state: &world.plant.state,
            commands: self.commands,
            tau: world.last_tau,
            last_qd: self.last_qd,
            actions: self.actions,
            last_actions: self.last_actions,
            dt: policy_dt,
            contacts: &self.contacts,
            soft_limits: &self.soft_limits,
            default_q: &self.default_q,
        };
        let (mut r, weighted) = joint::reward(&world.cfg.env.joint, &inputs, &mut self.air);
        self.last_qd = world.plant.state.qd;
        for (o, &t) in terms.iter_mut().zip(weighted.iter()) {
            *o = t as f32;
        }
        if fall.is_some() {
            let t = world.cfg.env.joint.reward.termination * policy_dt;
            r += t;
            terms[JOINT_N_TERMS - 1] = t as f32;
        }
        r as f32
    }

    fn observe(&self, world: &World, obs: &mut [f32]) {
        joint::write_observation(
            &world.cfg.env.joint,
            &self.default_q,
            &world.measured,
            &self.commands,
            &self.actions,
            obs,
        );
    }

    fn metered_torques<'w>(&self, world: &'w World) -> MeteredTorques<'w> {
        MeteredTorques {
            tau: &world.last_tau,
            qp_solved: true,
        }
    }
}
