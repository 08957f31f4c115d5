//! The model-based backbone of the paper's Fig. 1: gait scheduler (eq. 3), footstep planner and
//! swing trajectories (eq. 4–6), whole-body impulse control and joint PD (eq. 7–9).
//!
//! Pure computation over a dynamics snapshot; no simulator dependency. Leg order everywhere in
//! this crate is the paper's: FR, FL, HR, HL (indices 0..4).

// Per-leg and per-joint loops index several parallel arrays; ranges read best here.
#![allow(clippy::needless_range_loop)]

pub mod controller;
pub mod estimator;
pub mod gait;
pub mod ground;
pub mod linalg;
pub mod mpc;
pub mod planner;
pub mod swing;
pub mod types;
pub mod wbic;

pub use controller::{ControllerConfig, LocomotionController};
pub use estimator::{EstimatorConfig, LegKinematics, StateEstimator};
pub use types::{Command, DynamicsSnapshot, References, RobotState, SensorReadings};
