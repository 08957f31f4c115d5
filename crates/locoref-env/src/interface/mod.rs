//! The policy's action interface: what a policy action means to the plant, what the policy
//! observes, and what it is rewarded for — the paper's subject. Two implementations share one
//! [`World`]: the paper's 25-D [`Structured`] action supervising the model-based backbone, and
//! the [`JointSpace`] baseline's 12 joint-position offsets under joint PD.
//!
//! Adding a third interface: a module with a type implementing [`ActionInterface`], a variant
//! of [`Interface`] (and its arm in `delegate!` and [`Interface::new`]), and the [`Driver`]
//! that selects it in [`InterfaceDims::of`]; the two implementations here stay untouched.

pub mod joint_space;
pub mod structured;

pub use joint_space::JointSpace;
pub use structured::Structured;

use crate::config::Driver;
use crate::episode::FallReason;
use crate::world::World;
use locoref_control::types::NJ;
use locoref_model::Go2Model;

/// The sizes of an interface's policy input and output and the names of its reward terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InterfaceDims {
    /// Observation dimension.
    pub obs: usize,
    /// Action dimension.
    pub action: usize,
    /// Names of the weighted reward terms, in the order a step reports them.
    pub reward_terms: &'static [&'static str],
}

impl InterfaceDims {
    /// The dimensions of the interface `driver` runs through (the MPC baseline reports the
    /// structured action's; its action is ignored).
    pub fn of(driver: Driver) -> Self {
        match driver {
            Driver::Joint => JointSpace::DIMS,
            Driver::Structured | Driver::Mpc => Structured::DIMS,
        }
    }
}

/// A refused policy action: its first non-finite entry.
#[derive(Debug, Clone, PartialEq)]
pub struct RefusedAction {
    /// Action channel.
    pub channel: usize,
    /// The value.
    pub value: f32,
    /// The channel's name in the interface's action.
    pub name: String,
}

/// The torques an episode meter records for the last tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeteredTorques<'a> {
    /// Joint torques (N·m, paper joint order).
    pub tau: &'a [f64; NJ],
    /// Whether they came from a solved whole-body QP (always true without one in the loop).
    pub qp_solved: bool,
}

/// One action interface: decodes a policy action into per-tick joint torques, observes and
/// rewards, with its own per-episode state. The [`World`] (plant, clock, command,
/// disturbances, noise, termination) is shared; every method runs allocation-free except
/// [`decode`](Self::decode)'s refusal.
pub trait ActionInterface: Clone {
    /// Observation and action sizes and reward-term names.
    fn dims(&self) -> InterfaceDims;

    /// Whether the controller in the loop reads the dynamics snapshot (the world then
    /// evaluates it at every measurement).
    fn uses_dynamics_snapshot(&self) -> bool;

    /// Starts an episode on a world that has just reset (pose, command, clock, disturbance
    /// schedule); `command_sampled`: the world's command was sampled (training), not fixed by
    /// the episode.
    fn reset(&mut self, world: &mut World, command_sampled: bool);

    /// Decodes a raw policy action, held for the step's ticks; a non-finite entry refuses it.
    fn decode(&mut self, raw: &[f32], world: &World) -> Result<(), RefusedAction>;

    /// Joint torques of one 2 ms tick (before the world's actuator clamp).
    fn torques(&mut self, world: &mut World) -> [f64; NJ];

    /// After the step's ticks (the world's step counter already advanced): the interface's
    /// post-step bookkeeping and the step's reward; `fall` ended the episode. Writes the
    /// weighted terms into `terms` ([`InterfaceDims::reward_terms`] order).
    fn finish_step(
        &mut self,
        world: &mut World,
        fall: Option<FallReason>,
        terms: &mut [f32],
    ) -> f32;

    /// Writes the policy's observation of the world into `obs` ([`InterfaceDims::obs`] long).
    fn observe(&self, world: &World, obs: &mut [f32]);

    /// The torques an episode meter records for the last tick.
    fn metered_torques<'w>(&self, world: &'w World) -> MeteredTorques<'w>;
}

/// The interface an environment runs: one of the implementations, chosen by `env.driver`.
#[derive(Clone, Debug)]
pub enum Interface {
    /// The paper's 25-D structured action (also the MPC baseline's, whose action is ignored).
    Structured(Structured),
    /// The joint-space baseline's 12 joint-position offsets.
    JointSpace(JointSpace),
}

/// Forwards a method call to the implementation an [`Interface`] holds.
macro_rules! delegate {
    ($self:expr, $i:ident => $call:expr) => {
        match $self {
            Interface::Structured($i) => $call,
            Interface::JointSpace($i) => $call,
        }
    };
}

impl Interface {
    /// The interface `cfg.env.driver` selects, with its per-environment constants.
    pub fn new(model: &Go2Model, cfg: &crate::SimConfig) -> Self {
        match cfg.env.driver {
            Driver::Joint => Interface::JointSpace(JointSpace::new(model, cfg)),
            Driver::Structured | Driver::Mpc => Interface::Structured(Structured::new()),
        }
    }

    /// The joint-space interface, when it is the one running.
    pub fn as_joint_space(&self) -> Option<&JointSpace> {
        match self {
            Interface::JointSpace(j) => Some(j),
            _ => None,
        }
    }
}

impl ActionInterface for Interface {
    fn dims(&self) -> InterfaceDims {
        delegate!(self, i => i.dims())
    }

    fn uses_dynamics_snapshot(&self) -> bool {
        delegate!(self, i => i.uses_dynamics_snapshot())
    }

    fn reset(&mut self, world: &mut World, command_sampled: bool) {
        delegate!(self, i => i.reset(world, command_sampled))
    }

    fn decode(&mut self, raw: &[f32], world: &World) -> Result<(), RefusedAction> {
        delegate!(self, i => i.decode(raw, world))
    }

    #[inline]
    fn torques(&mut self, world: &mut World) -> [f64; NJ] {
        delegate!(self, i => i.torques(world))
    }

    fn finish_step(
        &mut self,
        world: &mut World,
        fall: Option<FallReason>,
        terms: &mut [f32],
    ) -> f32 {
        delegate!(self, i => i.finish_step(world, fall, terms))
    }

    fn observe(&self, world: &World, obs: &mut [f32]) {
        delegate!(self, i => i.observe(world, obs))
    }

    fn metered_torques<'w>(&self, world: &'w World) -> MeteredTorques<'w> {
        delegate!(self, i => i.metered_torques(world))
    }
}

/// Observation dimension of a driver's policy (54 structured, 48 joint-space; the MPC
/// baseline reports the structured observation).
pub fn obs_dim(driver: Driver) -> usize {
    InterfaceDims::of(driver).obs
}

/// Action dimension of a driver (25 structured, 12 joint offsets).
pub fn action_dim(driver: Driver) -> usize {
    InterfaceDims::of(driver).action
}

/// Names of a driver's reward terms (Table III for the structured action, the recipe's for
/// the joint-space baseline).
pub fn reward_term_names(driver: Driver) -> &'static [&'static str] {
    InterfaceDims::of(driver).reward_terms
}

/// The driver a trained policy of a run with `driver` acts through: the joint-space
/// interface for joint-space runs, else the structured action.
pub fn policy_driver(driver: Driver) -> Driver {
    match driver {
        Driver::Joint => Driver::Joint,
        Driver::Structured | Driver::Mpc => Driver::Structured,
    }
}
