//! Convex model-predictive control of the ground-reaction forces (Di Carlo et al., 2018) and
//! the MPC+WBIC comparison controller built on it (the Mini-Cheetah architecture of Kim et al.,
//! 2019; paper Sec. III-C). Sources: Di Carlo et al., "Dynamic Locomotion in the MIT Cheetah 3
//! Through Convex Model-Predictive Control", IROS 2018; Kim et al., "Highly Dynamic Quadruped
//! Locomotion via Whole-Body Impulse Control and Model Predictive Control", arXiv:1909.06586;
//! the choices made here are summarised in `docs/design.md` ("MPC+WBIC baseline").
//!
//! # Model
//! A single rigid body with the 13 states `x = [Θ (roll, pitch, yaw), p (CoM, world), ω (world),
//! v (CoM, world), g]` and the world-frame stance forces `f_ℓ` as inputs:
//!
//! ```text
//! Θ̇ = R_z(ψ)ᵀ ω        (Euler-rate kinematics linearised for small roll and pitch)
//! ṗ = v
//! ω̇ = I_w⁻¹ Σ r_ℓ × f_ℓ,  I_w = R_z(ψ) I_b R_z(ψ)ᵀ
//! v̇ = Σ f_ℓ / m − g e_z  (the constant 13th state carries g = +9.81)
//! ```
//!
//! with ψ the yaw measured when the problem is built (kept for the whole horizon, as in the
//! reference) and `r_ℓ` the lever arm from the CoM to the foot's *contact point* (the foot-sphere
//! centre of [`DynamicsSnapshot::foot_pos_w`](crate::types::DynamicsSnapshot::foot_pos_w) lowered by the foot radius, 0.022 m on the Go2).
//! The lever arm of horizon step k is taken about the CoM *reference* of that step (the measured
//! CoM at step 0), so the moment arms follow the body as it walks over the 0.26 s horizon (the
//! reference implementation keeps the step-0 arms for the whole horizon).
//!
//! # Discretisation
//! Zero-order hold over dt: `A_d = exp(A dt)`, `B_d = Φ B` with `Φ = ∫₀^dt exp(A s) ds`, which is
//! the matrix exponential of the continuous block system `[[A, B], [0, 0]]`. [`discretize`]
//! evaluates both with a Taylor series and scaling and squaring (fixed-size, allocation-free).
//! For this model `A³ = 0` (every row of A reads only ω, v or g, and the ω and g rows of A are
//! zero, v̇ reads only g), so the series terminates after the quadratic term and the result is
//! exact to rounding; the tests check it against an RK4 integration of the continuous model.
//!
//! # Condensed QP
//! Over the horizon `x_{k+1} = A_d x_k + B_{d,k} u_k` (k = 0..N−1), stacked as
//! `X = A_qp x₀ + B_qp U` with `X = [x₁; …; x_N]`. Only the legs the contact schedule puts in
//! stance at step k have force variables (swing-leg forces are eliminated, not bounded to zero).
//! The cost `Σ_{k=1..N} (x_k − x_ref,k)ᵀ Q (x_k − x_ref,k) + α ‖U − U_w‖²` becomes
//! `½ Uᵀ H U + gᵀ U + const` with `H = 2 (B_qpᵀ S B_qp + α I)`,
//! `g = 2 B_qpᵀ S (A_qp x₀ − X_ref) − 2α U_w`. `U_w` is the weight share `(0, 0, m g / n_k)` of
//! the n_k stance feet of each step ([`MpcConfig::regularize_about_weight`], default); the
//! reference regularises `α ‖U‖²` (`U_w = 0`), which with its α = 4e-5 at the Go2's mass makes the
//! first-step forces of a robot standing at the reference sum to 1.15 m g: the last steps' forces
//! barely affect the predicted states, are pulled towards zero, and the first steps make up.
//! Per stance foot and step: the four friction-pyramid faces `μ f_z ± f_x ≥ 0`, `μ f_z ± f_y ≥ 0`
//! and `f_z ≤ f_max`. The lower bound `f_z ≥ 0` is implied by the pyramid
//! (`2μ f_z = (μ f_z + f_x) + (μ f_z − f_x) ≥ 0`) and is not a separate row: a redundant row
//! would only add degenerate vertices (five active rows through f = 0) for the active-set
//! solver. `f = 0` is always feasible, so the QP is never infeasible.
//! `H` is assembled with a backward recursion over the horizon (`Z_k = S b_k + A_dᵀ Z_{k+1}`)
//! instead of the dense product, and products with `A_d` use its sparsity. The QP is solved by
//! [`locoref_qp::QpSolver`] (Goldfarb–Idnani).
//!
//! # Reference trajectory
//! From the command and the measured state at the solve: `rpy_ref = (0, 0, ψ + ψ̇_cmd t_k)`,
//! `p_ref = p_CoM + v_cmd,w t_k` horizontally with the CoM height of the nominal body height,
//! `ω_ref = (0, 0, ψ̇_cmd)`, `v_ref = v_cmd,w` (the body-frame command rotated by the measured
//! yaw, held constant over the horizon as in the reference; [`MpcConfig::turn_reference`] turns
//! it with the yaw reference instead).
//! [`MpcConfig::integrate_position_reference`] replaces the position reference by the
//! reference's: the commanded velocity integrated every tick, clamped at each solve to ±0.1 m of
//! the measured CoM, step k at `p_des + v_cmd,w k dt`; [`MpcConfig::rpy_compensation`] sets the
//! roll and pitch references from the reference's integral pitch/roll compensation. The lever
//! arms stay about the CoM moving from its measured position at the commanded velocity.
//!
//! # MPC+WBIC ([`MpcController`])
//! The backbone ([`LocomotionController`](crate::controller::LocomotionController): gait scheduler, Raibert planner, swing, WBIC) with
//! neutral references except the stance forces: every `iterations_between_mpc` ticks (the first
//! tick included) the MPC is solved and its first-step forces are held, in the world frame, until
//! the next solve; each tick they are rotated into the heading frame of [`References`](crate::types::References) with the
//! measured yaw (the backbone rotates them back). The horizon's contact schedule predicts the
//! scheduler's phase at the nominal increment: step k starts `1 + 13k` ticks ahead of the
//! scheduler's θ, because the backbone advances θ before it computes the contacts of a tick, so
//! step 0 has exactly the contacts WBIC uses in this tick.
//!
//! Contact switches between solves. With the default timing (the backbone's 0.4 s cycle, solves
//! every 13 ticks from the first tick) a switch lands 0–12 ticks before the next solve: the
//! lifting pair's forces are dropped and the landing pair has no MPC force until then. WBIC does
//! *not* make up for it: with the baseline's floating-base weight 0.1 its QP adds a mean 0.15 N
//! (max 1.1 N) of normal force to a landing leg in that window, against ≈ 80 N on a stance leg
//! with an MPC force (0.8 m/s trot, 6.6 ticks per window on average; the test
//! `todays_timing_leaves_landing_legs_without_mpc_force_until_the_next_solve` in
//! `locoref-env/tests/mpc.rs`), so the robot is unsupported for those ticks. The reference's
//! timing ([`MpcConfig::gait_cycle`] = horizon × 13 ticks = 0.26 s with
//! [`MpcConfig::solve_on_contact_switch`], `configs/mpc-faithful.toml`) puts every switch on a
//! solve tick; the Cheetah-Software fidelity options are listed in `docs/results/mpc-fidelity/`.
//!
//! Note on the shared WBIC weights: with `w_floating_base = 1000` (the backbone's setting) WBIC's
//! QP re-plans the stance forces from its own motion tasks (mean |f_WBIC − f_MPC| ≈ 22 N per
//! stance leg at 0.8 m/s); with the Mini Cheetah's 0.1 the MPC forces pass through (≈ 0.5 N) and
//! the MPC alone carries the trot. Both survive and track (see `locoref-env/tests/mpc.rs`).
//!
//! Everything here is allocation-free after construction.
//!
//! # Files
//! * `config`: [`MpcConfig`], the parameters and their validation.
//! * `solver`: the model (A, B, [`discretize`]), the condensed QP and [`ConvexMpc`].
//! * `controller`: [`MpcController`], the MPC+WBIC baseline on the backbone.

mod config;
mod controller;
mod solver;

use crate::types::NLEGS;
use nalgebra::{SMatrix, SVector};

pub use config::{MpcConfig, RpyCompensation};
pub use controller::{baseline_controller_config, MpcController};
pub use solver::{
    continuous_a, continuous_b, discretize, world_inertia_inv, ConvexMpc, MpcReference, MpcState,
    MpcStats,
};

/// Number of MPC states: roll, pitch, yaw, CoM position, angular velocity, CoM velocity, g.
pub const NX: usize = 13;
/// Number of inputs of the continuous model: a world-frame force per leg.
pub const NU: usize = 3 * NLEGS;
/// Inequality rows per stance foot and horizon step (four pyramid faces and the f_z bound).
pub const ROWS_PER_FOOT: usize = 5;

/// An MPC state vector `[Θ, p, ω, v, g]`.
pub type StateVector = SVector<f64, NX>;
/// A state-transition-sized matrix.
pub type StateMatrix = SMatrix<f64, NX, NX>;
/// An input matrix of the four-leg model (13 × 12).
pub type InputMatrix = SMatrix<f64, NX, NU>;
