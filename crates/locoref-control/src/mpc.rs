//! Convex model-predictive control of the ground-reaction forces (Di Carlo et al., 2018) and
//! the MPC+WBIC comparison controller built on it (the Mini-Cheetah architecture of Kim et al.,
//! 2019; paper Sec. III-C). See `shared/notes/convex-mpc.md`.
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
//! centre of [`DynamicsSnapshot::foot_pos_w`] lowered by the foot radius, 0.022 m on the Go2).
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
//!
//! # MPC+WBIC ([`MpcController`])
//! The backbone ([`LocomotionController`]: gait scheduler, Raibert planner, swing, WBIC) with
//! neutral references except the stance forces: every `iterations_between_mpc` ticks (the first
//! tick included) the MPC is solved and its first-step forces are held, in the world frame, until
//! the next solve; each tick they are rotated into the heading frame of [`References`] with the
//! measured yaw (the backbone rotates them back). A leg that touches down between two solves has
//! no MPC force until the next solve (≤ 26 ms); WBIC's QP supplies its force meanwhile. The
//! horizon's contact schedule predicts the scheduler's phase at the nominal increment: step k
//! starts `1 + 13k` ticks ahead of the scheduler's θ, because the backbone advances θ before it
//! computes the contacts of a tick, so step 0 has exactly the contacts WBIC uses in this tick.
//!
//! Note on the shared WBIC weights: with `w_floating_base = 1000` (the backbone's setting) WBIC's
//! QP re-plans the stance forces from its own motion tasks (mean |f_WBIC − f_MPC| ≈ 22 N per
//! stance leg at 0.8 m/s); with the Mini Cheetah's 0.1 the MPC forces pass through (≈ 0.5 N) and
//! the MPC alone carries the trot. Both survive and track (see `locoref-env/tests/mpc.rs`).
//!
//! Everything here is allocation-free after construction.

use crate::controller::{ControllerConfig, LocomotionController};
use crate::planner::plan_foothold;
use crate::types::{Command, DynamicsSnapshot, References, RobotState, NLEGS};
use crate::wbic::WbicOutput;
use locoref_qp::QpSolver;
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::time::Instant;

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

/// Convex-MPC parameters; `Default` gives the reference values (MIT Mini Cheetah software,
/// adapted to the Go2 as documented per field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcConfig {
    /// Prediction horizon N (steps); 10.
    pub horizon: usize,
    /// Controller ticks between MPC solves; 13, i.e. dt_MPC = 13 × 0.002 s = 0.026 s (~38 Hz).
    pub iterations_between_mpc: usize,
    /// Diagonal state weights Q for (roll, pitch, yaw | p_x, p_y, p_z | ω_x, ω_y, ω_z | v_x, v_y,
    /// v_z); the reference's (0.25, 0.25, 10 | 2, 2, 50 | 0, 0, 0.3 | 0.2, 0.2, 0.1).
    pub weights: [f64; 12],
    /// Force regularisation α; 4e-5.
    pub alpha: f64,
    /// Turn the commanded velocity with the yaw reference over the horizon (v_ref,k =
    /// R_z(ψ̇ t_k) v_cmd,w, p_ref its integral) instead of holding the world velocity of the solve
    /// time as the reference does; then the plan includes the centripetal force of a turn.
    /// Default false (the reference's): in the loop it changed nothing measurable (heading-frame
    /// lateral drift 0.044 m/s either way at 0.5 m/s and 0.2 rad/s with WBIC weight 0.1).
    pub turn_reference: bool,
    /// Regularise `α ‖f − f_w‖²` about the weight share `f_w = (0, 0, m g / n_k)` of the n_k
    /// stance feet of each step instead of the reference's `α ‖f‖²` (H is unchanged; only the
    /// gradient shifts by `−2α f_w`). With `α ‖f‖²` the last steps' forces, which barely affect
    /// the predicted states, are pulled towards zero and the first step over-compensates: standing
    /// at the reference the first-step forces sum to 1.15 m g (172 N for 149 N). Default true.
    pub regularize_about_weight: bool,
    /// Friction-pyramid coefficient μ; 0.45 (the paper's).
    pub mu: f64,
    /// Normal-force bound per stance foot (N); 200 N ≈ 1.34 m g, the reference's ratio
    /// (120 N for the 9 kg Mini Cheetah) scaled to the 15.2 kg Go2 and ≈ 2.7× the 75 N a trot
    /// stance leg carries.
    pub f_max: f64,
    /// Total mass m (kg) of the Go2 model.
    pub mass: f64,
    /// Composite (base plus legs) inertia about the CoM at the nominal stance, body frame (kg·m²),
    /// row-major.
    pub inertia_b: [[f64; 3]; 3],
    /// CoM position relative to the base origin, body frame (m).
    pub com_offset_b: [f64; 3],
    /// Gravitational acceleration (m/s²).
    pub gravity: f64,
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self {
            horizon: 10,
            iterations_between_mpc: 13,
            weights: [
                0.25, 0.25, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1,
            ],
            alpha: 4e-5,
            turn_reference: false,
            regularize_about_weight: true,
            mu: 0.45,
            f_max: 200.0,
            mass: 15.206408,
            inertia_b: [
                [0.183913, 0.000122, -0.017459],
                [0.000122, 0.493874, -0.000031],
                [-0.017459, -0.000031, 0.531887],
            ],
            com_offset_b: [-0.00123, 0.0, -0.02404],
            gravity: 9.81,
        }
    }
}

impl MpcConfig {
    /// Checks the parameters: positive horizon and solve period, finite non-negative weights,
    /// positive α, μ, f_max, mass and gravity, and a symmetric positive-definite inertia.
    pub fn validate(&self) -> Result<(), String> {
        if self.horizon == 0 {
            return Err("mpc: horizon must be >= 1".into());
        }
        if self.iterations_between_mpc == 0 {
            return Err("mpc: iterations_between_mpc must be >= 1".into());
        }
        if let Some(w) = self.weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
            return Err(format!("mpc: weights must be finite and >= 0, got {w}"));
        }
        for (name, v) in [
            ("alpha", self.alpha),
            ("mu", self.mu),
            ("f_max", self.f_max),
            ("mass", self.mass),
            ("gravity", self.gravity),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("mpc: {name} must be finite and > 0, got {v}"));
            }
        }
        let i = self.inertia_b();
        if (i - i.transpose()).amax() > 1e-9 * i.amax() || i.cholesky().is_none() {
            return Err(format!(
                "mpc: inertia_b must be symmetric positive definite, got {i}"
            ));
        }
        if self.com_offset_b.iter().any(|c| !c.is_finite()) {
            return Err("mpc: com_offset_b must be finite".into());
        }
        Ok(())
    }

    /// The body-frame inertia as a matrix.
    pub fn inertia_b(&self) -> Matrix3<f64> {
        let r = &self.inertia_b;
        Matrix3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        )
    }

    /// The CoM offset from the base origin, body frame.
    pub fn com_offset_b(&self) -> Vector3<f64> {
        Vector3::from(self.com_offset_b)
    }

    /// The 13 diagonal weights of Q, the gravity state's weight being 0.
    pub fn state_weights(&self) -> [f64; NX] {
        let mut q = [0.0; NX];
        q[..12].copy_from_slice(&self.weights);
        q
    }
}

/// The MPC's view of the measured state: CoM, world-frame angular velocity and Euler angles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MpcState {
    /// Roll, pitch, yaw (rad), ZYX Euler angles of the base.
    pub rpy: Vector3<f64>,
    /// CoM position, world frame (m).
    pub com_w: Vector3<f64>,
    /// Base angular velocity, world frame (rad/s).
    pub omega_w: Vector3<f64>,
    /// CoM velocity, world frame (m/s).
    pub vel_w: Vector3<f64>,
}

impl MpcState {
    /// Converts the measured base state (base-origin position and velocity, body-frame angular
    /// velocity) to the CoM state, with `com_offset_b` the CoM relative to the base origin.
    pub fn from_robot(state: &RobotState, com_offset_b: &Vector3<f64>) -> Self {
        let r_wb = state.quat_wb.to_rotation_matrix();
        let c_w = r_wb * com_offset_b;
        let omega_w = r_wb * state.omega_b;
        Self {
            rpy: state.rpy(),
            com_w: state.pos_w + c_w,
            omega_w,
            vel_w: state.vel_w + omega_w.cross(&c_w),
        }
    }

    /// The 13-vector `[Θ, p, ω, v, g]`.
    pub fn to_vector(&self, gravity: f64) -> StateVector {
        let mut x = StateVector::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&self.rpy);
        x.fixed_rows_mut::<3>(3).copy_from(&self.com_w);
        x.fixed_rows_mut::<3>(6).copy_from(&self.omega_w);
        x.fixed_rows_mut::<3>(9).copy_from(&self.vel_w);
        x[12] = gravity;
        x
    }
}

/// What the MPC tracks: the command in world coordinates and the CoM height.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MpcReference {
    /// Commanded horizontal CoM velocity, world frame (m/s); z is ignored.
    pub vel_w: Vector3<f64>,
    /// Commanded yaw rate (rad/s).
    pub yaw_rate: f64,
    /// CoM height reference (m).
    pub com_height: f64,
}

/// Figures of the last MPC solve.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MpcStats {
    /// Wall time of the last solve, problem construction plus QP (µs).
    pub solve_time_us: f64,
    /// Wall time of the QP alone in the last solve (µs).
    pub qp_time_us: f64,
    /// Active-set changes of the last QP solve.
    pub iterations: usize,
    /// Force variables of the last QP (3 per stance foot and step).
    pub n_vars: usize,
    /// Inequality rows of the last QP.
    pub n_constraints: usize,
    /// Active inequality rows at the last solution.
    pub n_active: usize,
    /// QP objective ½UᵀHU + gᵀU at the last solution (the constant term omitted).
    pub objective: f64,
    /// Whether the last QP solved (false: the fallback forces m g / n_stance were used).
    pub ok: bool,
    /// Solves since construction.
    pub solves: u64,
    /// Failed QP solves since construction.
    pub failures: u64,
}

/// Continuous-time state matrix A(ψ) of the single-rigid-body model.
pub fn continuous_a(yaw: f64) -> StateMatrix {
    let mut a = StateMatrix::zeros();
    let rz_t = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
        .inverse()
        .into_inner();
    a.fixed_view_mut::<3, 3>(0, 6).copy_from(&rz_t);
    a.fixed_view_mut::<3, 3>(3, 9)
        .copy_from(&Matrix3::identity());
    a[(11, 12)] = -1.0;
    a
}

/// Inverse world-frame inertia `R_z(ψ) I_b⁻¹ R_z(ψ)ᵀ`.
pub fn world_inertia_inv(inertia_b_inv: &Matrix3<f64>, yaw: f64) -> Matrix3<f64> {
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner();
    rz * inertia_b_inv * rz.transpose()
}

/// Continuous-time input matrix B for lever arms `r_w` (contact point minus CoM, world frame):
/// ω rows `I_w⁻¹ [r_ℓ]×`, v rows `I / m`, per leg.
pub fn continuous_b(
    inertia_w_inv: &Matrix3<f64>,
    mass: f64,
    r_w: &[Vector3<f64>; NLEGS],
) -> InputMatrix {
    let mut b = InputMatrix::zeros();
    let m_inv = Matrix3::identity() / mass;
    for (leg, r) in r_w.iter().enumerate() {
        b.fixed_view_mut::<3, 3>(6, 3 * leg)
            .copy_from(&(inertia_w_inv * r.cross_matrix()));
        b.fixed_view_mut::<3, 3>(9, 3 * leg).copy_from(&m_inv);
    }
    b
}

/// Zero-order-hold discretisation: returns `(exp(A dt), Φ)` with `Φ = ∫₀^dt exp(A s) ds`, so that
/// `B_d = Φ B` (together, the exponential of the block matrix `[[A, B], [0, 0]] dt`).
///
/// Taylor series of `exp(A h)` and `Φ(h)` for `h = dt / 2^s` with `‖A h‖₁ ≤ 1/2`, then `s`
/// squarings `Φ(2h) = (I + exp(A h)) Φ(h)`, `exp(2A h) = exp(A h)²`. The series stops when a
/// term no longer changes the sum (for the nilpotent MPC model after the quadratic term, exactly:
/// the cubic term is zero). The series products use the sparsity of `A`.
pub fn discretize(a_c: &StateMatrix, dt: f64) -> (StateMatrix, StateMatrix) {
    let norm = (0..NX)
        .map(|j| a_c.column(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut h = dt;
    let mut squarings = 0;
    while norm * h.abs() > 0.5 && squarings < 64 {
        h *= 0.5;
        squarings += 1;
    }
    let ah = Sparse::new(&(a_c * h), false);
    let mut term = StateMatrix::identity();
    let mut e = StateMatrix::identity();
    let mut p = StateMatrix::identity(); // Φ(h) / h = Σ (A h)^k / (k + 1)!
    for k in 1..=30 {
        // term ← term · (A h) / k, column by column over the nonzeros of A h.
        let mut next = StateMatrix::zeros();
        for &(i, j, v) in ah.entries() {
            let src = term.column(i) * (v / k as f64);
            let mut dst = next.column_mut(j);
            dst += src;
        }
        term = next;
        let size = term.amax();
        if size == 0.0 {
            break;
        }
        e += term;
        p += term / (k + 1) as f64;
        if size <= f64::EPSILON * 1e-3 * e.amax() {
            break;
        }
    }
    let mut phi = p * h;
    for _ in 0..squarings {
        phi += e * phi;
        e = e * e;
    }
    (e, phi)
}

/// A state matrix as its diagonal plus a list of off-diagonal nonzeros `(row, col, value)`,
/// for cheap products with the very sparse A_d.
#[derive(Debug, Clone)]
struct Sparse {
    diag: [f64; NX],
    off: [(usize, usize, f64); NX * NX],
    len: usize,
}

impl Sparse {
    /// Splits `a`; with `split_diag` false the diagonal goes to the entry list too.
    fn new(a: &StateMatrix, split_diag: bool) -> Self {
        let mut s = Self {
            diag: [0.0; NX],
            off: [(0, 0, 0.0); NX * NX],
            len: 0,
        };
        s.set(a, split_diag);
        s
    }

    /// Re-splits `a` in place.
    fn set(&mut self, a: &StateMatrix, split_diag: bool) {
        self.len = 0;
        for j in 0..NX {
            for i in 0..NX {
                let v = a[(i, j)];
                if split_diag && i == j {
                    self.diag[i] = v;
                } else if v != 0.0 {
                    self.off[self.len] = (i, j, v);
                    self.len += 1;
                }
            }
        }
        if !split_diag {
            self.diag = [0.0; NX];
        }
    }

    /// The listed entries.
    fn entries(&self) -> &[(usize, usize, f64)] {
        &self.off[..self.len]
    }

    /// A x.
    fn apply(&self, x: &[f64; NX]) -> [f64; NX] {
        let mut y = [0.0; NX];
        for i in 0..NX {
            y[i] = self.diag[i] * x[i];
        }
        for &(i, j, v) in self.entries() {
            y[i] += v * x[j];
        }
        y
    }

    /// Aᵀ P A (both products over the nonzeros of A).
    fn congruence(&self, p: &StateMatrix) -> StateMatrix {
        // M = P A column by column: M[:, j] = diag_j P[:, j] + Σ_{(i, j, v)} v P[:, i].
        let m = self.right_mul(p);
        // Aᵀ M = (Mᵀ A)ᵀ, with the same column recipe applied to Mᵀ.
        self.right_mul(&m.transpose()).transpose()
    }

    /// P A, column by column over the nonzeros of A.
    fn right_mul(&self, p: &StateMatrix) -> StateMatrix {
        let mut m = StateMatrix::zeros();
        for j in 0..NX {
            m.column_mut(j).axpy(self.diag[j], &p.column(j), 0.0);
        }
        for &(i, j, v) in self.entries() {
            let src = p.column(i).into_owned();
            m.column_mut(j).axpy(v, &src, 1.0);
        }
        m
    }

    /// Aᵀ x.
    fn apply_t(&self, x: &[f64; NX]) -> [f64; NX] {
        let mut y = [0.0; NX];
        for i in 0..NX {
            y[i] = self.diag[i] * x[i];
        }
        for &(i, j, v) in self.entries() {
            y[j] += v * x[i];
        }
        y
    }
}

/// The `k`-th NX-block of a slice as a fixed-size array.
fn block(v: &[f64], k: usize) -> &[f64; NX] {
    v[NX * k..NX * (k + 1)].try_into().expect("NX block")
}

/// The `k`-th NX-block of a slice as a mutable fixed-size array.
fn block_mut(v: &mut [f64], k: usize) -> &mut [f64; NX] {
    (&mut v[NX * k..NX * (k + 1)]).try_into().expect("NX block")
}

/// Dot product of two NX-vectors, with four independent partial sums (a single running sum is a
/// chain of dependent additions, the bottleneck of the Hessian assembly).
fn dot13(a: &[f64; NX], b: &[f64; NX]) -> f64 {
    let mut s = [0.0; 4];
    for i in 0..3 {
        for l in 0..4 {
            s[l] += a[4 * i + l] * b[4 * i + l];
        }
    }
    (s[0] + s[1]) + (s[2] + s[3]) + a[12] * b[12]
}

/// Convex MPC of the stance forces over a contact schedule; preallocated for its horizon.
#[derive(Debug, Clone)]
pub struct ConvexMpc {
    cfg: MpcConfig,
    dt: f64,
    inertia_b_inv: Matrix3<f64>,
    q_diag: [f64; NX],
    a_d: StateMatrix,
    a_sparse: Sparse,
    b_d: Vec<InputMatrix>,
    /// Force-variable blocks `(step, leg)`, ordered by step then leg.
    blocks: Vec<(usize, usize)>,
    /// Stance feet per step.
    step_stance: Vec<usize>,
    n_var: usize,
    n_con: usize,
    /// The variable count the constraint matrix was last written for.
    c_layout: Option<usize>,
    x0: StateVector,
    x_ref: Vec<f64>,
    x_free: Vec<f64>,
    aqp: Vec<f64>,
    /// B_qp by step blocks: `bqp[(k · n + c) · NX + i]` is row `NX k + i` of column c (n the
    /// current variable count), so that one step's blocks of all columns are contiguous; blocks
    /// above a column's step (zero) are not stored.
    bqp: Vec<f64>,
    /// Backward-recursion workspace Z_k (NX per step).
    z: Vec<f64>,
    /// Cost-to-go weights P_k of the Hessian assembly, per step.
    p_ctg: Vec<StateMatrix>,
    h: Vec<f64>,
    grad: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
    u: Vec<f64>,
    qp: QpSolver,
    forces_w: [Vector3<f64>; NLEGS],
    stats: MpcStats,
}

impl ConvexMpc {
    /// Creates the solver for step length `dt` (s) with all workspaces for `cfg.horizon` steps.
    ///
    /// # Panics
    /// If `cfg` fails [`MpcConfig::validate`] or `dt` is not positive and finite.
    pub fn new(cfg: MpcConfig, dt: f64) -> Self {
        if let Err(e) = cfg.validate() {
            panic!("invalid MpcConfig: {e}");
        }
        assert!(
            dt.is_finite() && dt > 0.0,
            "MPC step dt must be > 0, got {dt}"
        );
        let n = cfg.horizon;
        let max_var = NU * n;
        let max_con = ROWS_PER_FOOT * NLEGS * n;
        let rows = NX * n;
        Self {
            inertia_b_inv: cfg.inertia_b().try_inverse().expect("validated inertia"),
            q_diag: cfg.state_weights(),
            dt,
            a_d: StateMatrix::identity(),
            a_sparse: Sparse::new(&StateMatrix::identity(), true),
            b_d: vec![InputMatrix::zeros(); n],
            blocks: Vec::with_capacity(NLEGS * n),
            step_stance: vec![0; n],
            n_var: 0,
            n_con: 0,
            c_layout: None,
            x0: StateVector::zeros(),
            x_ref: vec![0.0; rows],
            x_free: vec![0.0; rows],
            aqp: vec![0.0; rows * NX],
            bqp: vec![0.0; rows * max_var],
            z: vec![0.0; rows],
            p_ctg: vec![StateMatrix::zeros(); n],
            h: vec![0.0; max_var * max_var],
            grad: vec![0.0; max_var],
            c: vec![0.0; max_con * max_var],
            d: vec![0.0; max_con],
            u: vec![0.0; max_var],
            qp: QpSolver::new(max_var, 0, max_con),
            forces_w: [Vector3::zeros(); NLEGS],
            stats: MpcStats::default(),
            cfg,
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }

    /// The MPC step dt (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The horizon N.
    pub fn horizon(&self) -> usize {
        self.cfg.horizon
    }

    /// Statistics of the last solve.
    pub fn stats(&self) -> &MpcStats {
        &self.stats
    }

    /// The last solve's first-step forces per leg, world frame (zero for swing legs).
    pub fn forces_w(&self) -> &[Vector3<f64>; NLEGS] {
        &self.forces_w
    }

    /// The discrete state matrix A_d of the last built problem.
    pub fn a_d(&self) -> &StateMatrix {
        &self.a_d
    }

    /// The discrete input matrix B_{d,k} (all four legs) of step `k` of the last built problem.
    pub fn b_d(&self, k: usize) -> &InputMatrix {
        &self.b_d[k]
    }

    /// The measured state x₀ of the last built problem.
    pub fn x0(&self) -> &StateVector {
        &self.x0
    }

    /// The reference trajectory `[x_ref,1; …; x_ref,N]` (NX·N) of the last built problem.
    pub fn x_ref(&self) -> &[f64] {
        &self.x_ref
    }

    /// The condensed free-response matrix A_qp = [A_d; A_d²; …; A_d^N], row-major (NX·N × NX).
    pub fn aqp(&self) -> &[f64] {
        &self.aqp
    }

    /// Entry (`row`, `col`) of the condensed input matrix B_qp (NX·N × [`n_vars`](Self::n_vars)).
    pub fn bqp(&self, row: usize, col: usize) -> f64 {
        assert!(col < self.n_var, "B_qp column {col} of {}", self.n_var);
        assert!(row < NX * self.cfg.horizon, "B_qp row {row}");
        let k = row / NX;
        if k < self.blocks[col / 3].0 {
            0.0
        } else {
            self.bqp[(k * self.n_var + col) * NX + row % NX]
        }
    }

    /// Block `k` (rows `NX k..NX (k + 1)`) of B_qp column `c`; only for k ≥ the column's step.
    fn bqp_block(&self, k: usize, c: usize) -> &[f64; NX] {
        block(&self.bqp, k * self.n_var + c)
    }

    /// Number of force variables of the last built QP.
    pub fn n_vars(&self) -> usize {
        self.n_var
    }

    /// `(step, leg)` of force block `b` (variables `3b..3b+3` are that foot's f_x, f_y, f_z).
    pub fn var_block(&self, b: usize) -> (usize, usize) {
        self.blocks[b]
    }

    /// The QP Hessian H (n × n, row-major, both triangles) of the last built problem.
    pub fn qp_hessian(&self) -> &[f64] {
        &self.h[..self.n_var * self.n_var]
    }

    /// The QP gradient g (n) of the last built problem.
    pub fn qp_gradient(&self) -> &[f64] {
        &self.grad[..self.n_var]
    }

    /// The inequality rows C (m × n, row-major) of `C U ≥ d` of the last built problem.
    pub fn qp_constraints(&self) -> (&[f64], &[f64]) {
        (&self.c[..self.n_con * self.n_var], &self.d[..self.n_con])
    }

    /// The QP solution U of the last solve (n), ordered as [`var_block`](Self::var_block).
    pub fn solution(&self) -> &[f64] {
        &self.u[..self.n_var]
    }

    /// Predicted state x_k (k = 1..=N) of the last solution: `A_qp x₀ + B_qp U`, block k−1.
    pub fn predicted_state(&self, k: usize) -> StateVector {
        assert!((1..=self.cfg.horizon).contains(&k), "step {k}");
        let r0 = NX * (k - 1);
        let mut x = StateVector::from_column_slice(&self.x_free[r0..r0 + NX]);
        for c in 0..self.n_var {
            if self.blocks[c / 3].0 < k {
                let col = self.bqp_block(k - 1, c);
                for i in 0..NX {
                    x[i] += col[i] * self.u[c];
                }
            }
        }
        x
    }

    /// The MPC cost `Σ_k (x_k − x_ref,k)ᵀ Q (x_k − x_ref,k) + α ‖U − U_w‖²` of forces `u` (n,
    /// `U_w` from [`force_reference`](Self::force_reference)), by forward simulation of the
    /// discrete model (independent of H and g; for tests).
    pub fn cost(&self, u: &[f64]) -> f64 {
        assert_eq!(u.len(), self.n_var);
        let mut x = self.x0;
        let mut cost = 0.0;
        for (i, v) in u.iter().enumerate() {
            let e = v - self.force_reference(i);
            cost += self.cfg.alpha * e * e;
        }
        for k in 0..self.cfg.horizon {
            let mut f = SVector::<f64, NU>::zeros();
            for (b, &(step, leg)) in self.blocks.iter().enumerate() {
                if step == k {
                    for j in 0..3 {
                        f[3 * leg + j] = u[3 * b + j];
                    }
                }
            }
            x = self.a_d * x + self.b_d[k] * f;
            for i in 0..NX {
                let e = x[i] - self.x_ref[NX * k + i];
                cost += self.q_diag[i] * e * e;
            }
        }
        cost
    }

    /// The regularisation target of force variable `i`: the weight share m g / n_k on f_z when
    /// [`MpcConfig::regularize_about_weight`] is set, else 0.
    pub fn force_reference(&self, i: usize) -> f64 {
        if self.cfg.regularize_about_weight && i % 3 == 2 {
            let (k, _) = self.blocks[i / 3];
            self.cfg.mass * self.cfg.gravity / self.step_stance[k] as f64
        } else {
            0.0
        }
    }

    /// Builds the condensed QP for measured state `x0`, `reference`, the per-step contact
    /// schedule `contacts` and contact-point positions `feet_w` (world frame; read for stance
    /// legs only), without solving it.
    ///
    /// # Panics
    /// If `contacts` or `feet_w` does not have one entry per horizon step.
    pub fn build(
        &mut self,
        x0: &MpcState,
        reference: &MpcReference,
        contacts: &[[bool; NLEGS]],
        feet_w: &[[Vector3<f64>; NLEGS]],
    ) {
        let n = self.cfg.horizon;
        assert_eq!(contacts.len(), n, "contact schedule length");
        assert_eq!(feet_w.len(), n, "foot positions length");
        let dt = self.dt;
        let g = self.cfg.gravity;
        self.x0 = x0.to_vector(g);
        let yaw0 = x0.rpy.z;

        // Discrete model, linearised about the current yaw.
        let (a_d, phi) = discretize(&continuous_a(yaw0), dt);
        self.a_d = a_d;
        self.a_sparse.set(&self.a_d, true);
        let iw_inv = world_inertia_inv(&self.inertia_b_inv, yaw0);
        // Reference trajectory x_ref,1..N. With `turn_reference` the commanded velocity turns
        // with the yaw reference (midpoint rule for the position).
        let v = Vector2::new(reference.vel_w.x, reference.vel_w.y);
        let turn = |t: f64| -> Vector2<f64> {
            if self.cfg.turn_reference {
                let (s, c) = (reference.yaw_rate * t).sin_cos();
                Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
            } else {
                v
            }
        };
        let mut p = x0.com_w.xy();
        for k in 0..n {
            let t = (k + 1) as f64 * dt;
            p += turn(t - 0.5 * dt) * dt;
            let v_k = turn(t);
            block_mut(&mut self.x_ref, k).copy_from_slice(&[
                0.0,
                0.0,
                yaw0 + reference.yaw_rate * t,
                p.x,
                p.y,
                reference.com_height,
                0.0,
                0.0,
                reference.yaw_rate,
                v_k.x,
                v_k.y,
                0.0,
                g,
            ]);
        }

        // Input matrices: lever arms about the CoM reference of each step (measured at step 0).
        for k in 0..n {
            let c_k = if k == 0 {
                x0.com_w
            } else {
                let xr = block(&self.x_ref, k - 1);
                Vector3::new(xr[3], xr[4], xr[5])
            };
            let r: [Vector3<f64>; NLEGS] = std::array::from_fn(|leg| feet_w[k][leg] - c_k);
            let b_c = continuous_b(&iw_inv, self.cfg.mass, &r);
            // Only the ω and v rows of B_c are nonzero.
            self.b_d[k] = phi.fixed_columns::<6>(6) * b_c.fixed_rows::<6>(6);
        }

        // Force-variable blocks from the schedule.
        self.blocks.clear();
        for (k, c) in contacts.iter().enumerate() {
            self.step_stance[k] = 0;
            for leg in 0..NLEGS {
                if c[leg] {
                    self.blocks.push((k, leg));
                    self.step_stance[k] += 1;
                }
            }
        }
        let nv = 3 * self.blocks.len();
        let nc = ROWS_PER_FOOT * self.blocks.len();
        self.n_var = nv;
        self.n_con = nc;

        // Free response x_free,k = A_d^{k+1} x₀, and A_qp (A_d^{k+1}, column by column).
        let a_sp = &self.a_sparse;
        let mut x = [0.0; NX];
        x.copy_from_slice(self.x0.as_slice());
        for k in 0..n {
            x = a_sp.apply(&x);
            *block_mut(&mut self.x_free, k) = x;
        }
        for j in 0..NX {
            let mut col = [0.0; NX];
            col[j] = 1.0;
            for k in 0..n {
                col = a_sp.apply(&col);
                for i in 0..NX {
                    self.aqp[(NX * k + i) * NX + j] = col[i];
                }
            }
        }

        // B_qp columns: B_{d,k} at the column's step k, A_d-propagated below (zero above, not
        // stored).
        for (b, &(k, leg)) in self.blocks.iter().enumerate() {
            for j in 0..3 {
                let c = 3 * b + j;
                let mut y = [0.0; NX];
                y.copy_from_slice(self.b_d[k].column(3 * leg + j).as_slice());
                *block_mut(&mut self.bqp, k * nv + c) = y;
                for i in k + 1..n {
                    y = a_sp.apply(&y);
                    *block_mut(&mut self.bqp, i * nv + c) = y;
                }
            }
        }

        // Gradient: g = 2 B_qpᵀ S (x_free − x_ref) by the backward recursion
        // Z_k = S e_k + A_dᵀ Z_{k+1} (Z_N = 0), g_c = 2 b_cᵀ Z_{k_c} with b_c the column's
        // block at its own step k_c (B_qp is zero above it and A_d-propagated below).
        let q = self.q_diag;
        let mut zk = [0.0; NX];
        for k in (0..n).rev() {
            let t = a_sp.apply_t(&zk);
            let (xf, xr) = (block(&self.x_free, k), block(&self.x_ref, k));
            for i in 0..NX {
                zk[i] = q[i] * (xf[i] - xr[i]) + t[i];
            }
            *block_mut(&mut self.z, k) = zk;
        }
        for (b, &(k, _)) in self.blocks.iter().enumerate() {
            for j in 0..3 {
                let c = 3 * b + j;
                let col = block(&self.bqp, k * nv + c);
                self.grad[c] = 2.0 * dot13(col, block(&self.z, k));
            }
        }
        if self.cfg.regularize_about_weight {
            let mg = self.cfg.mass * self.cfg.gravity;
            for (b, &(k, _)) in self.blocks.iter().enumerate() {
                let f_ref = mg / self.step_stance[k] as f64;
                self.grad[3 * b + 2] -= 2.0 * self.cfg.alpha * f_ref;
            }
        }

        // Hessian: H_{c1,c2} = 2 (Σ_{i ≥ k1} B_qp[i,c1]ᵀ S B_qp[i,c2] + α δ) for c1 ≥ c2 (so
        // k1 ≥ k2). With B_qp[i,c] = A_d^{i−k} b_c this is 2 b_{c1}ᵀ P_{k1} B_qp[k1,c2] where
        // P_k = Σ_{m=0}^{N−1−k} (A_dᵐ)ᵀ S A_dᵐ, i.e. P_{N−1} = S, P_k = S + A_dᵀ P_{k+1} A_d.
        let mut pk = StateMatrix::from_diagonal(&StateVector::from(q));
        for k in (0..n).rev() {
            if k + 1 < n {
                pk = a_sp.congruence(&self.p_ctg[k + 1]);
                for i in 0..NX {
                    pk[(i, i)] += q[i];
                }
            }
            self.p_ctg[k] = pk;
        }
        let alpha = self.cfg.alpha;
        for (b1, &(k1, leg1)) in self.blocks.iter().enumerate() {
            let w: SMatrix<f64, NX, 3> = self.p_ctg[k1] * self.b_d[k1].fixed_columns::<3>(3 * leg1);
            for j1 in 0..3 {
                let c1 = 3 * b1 + j1;
                let mut wc = [0.0; NX];
                wc.copy_from_slice(w.column(j1).as_slice());
                // Lower triangle of row c1; step k1's blocks of columns 0..=c1 are contiguous.
                let blk = &self.bqp[k1 * nv * NX..(k1 * nv + c1 + 1) * NX];
                let row = &mut self.h[c1 * nv..c1 * nv + c1 + 1];
                for (hv, b2) in row.iter_mut().zip(blk.chunks_exact(NX)) {
                    *hv = 2.0 * dot13(&wc, b2.try_into().expect("NX block"));
                }
                row[c1] += 2.0 * alpha;
            }
        }
        for i in 0..nv {
            for j in i + 1..nv {
                self.h[i * nv + j] = self.h[j * nv + i];
            }
        }

        // Friction pyramid and normal-force bound per stance foot: block diagonal, so the matrix
        // depends only on the number of blocks and is rewritten only when that changes.
        if self.c_layout != Some(nv) {
            self.write_constraints();
            self.c_layout = Some(nv);
        }
    }

    /// Writes the constraint rows C U ≥ d for the current blocks.
    fn write_constraints(&mut self) {
        let (nv, nc) = (self.n_var, self.n_con);
        let mu = self.cfg.mu;
        self.c[..nc * nv].fill(0.0);
        for b in 0..self.blocks.len() {
            let rows5: [[f64; 3]; ROWS_PER_FOOT] = [
                [-1.0, 0.0, mu],
                [1.0, 0.0, mu],
                [0.0, -1.0, mu],
                [0.0, 1.0, mu],
                [0.0, 0.0, -1.0],
            ];
            for (r, coef) in rows5.iter().enumerate() {
                let row = ROWS_PER_FOOT * b + r;
                self.c[row * nv + 3 * b..row * nv + 3 * b + 3].copy_from_slice(coef);
                self.d[row] = if r == 4 { -self.cfg.f_max } else { 0.0 };
            }
        }
    }

    /// Builds and solves the MPC (see [`build`](Self::build)) and returns the first step's forces
    /// per leg, world frame (zero for legs in swing at step 0). On a QP failure the stance legs of
    /// step 0 share m g vertically and [`MpcStats::ok`] is false.
    pub fn solve(
        &mut self,
        x0: &MpcState,
        reference: &MpcReference,
        contacts: &[[bool; NLEGS]],
        feet_w: &[[Vector3<f64>; NLEGS]],
    ) -> &[Vector3<f64>; NLEGS] {
        let t0 = Instant::now();
        self.build(x0, reference, contacts, feet_w);
        let (nv, nc) = (self.n_var, self.n_con);
        let tq = Instant::now();
        self.forces_w = [Vector3::zeros(); NLEGS];
        let result = if nv == 0 {
            Ok(None)
        } else {
            self.qp
                .solve(
                    &self.h[..nv * nv],
                    &self.grad[..nv],
                    &[],
                    &[],
                    &self.c[..nc * nv],
                    &self.d[..nc],
                    &mut self.u[..nv],
                )
                .map(Some)
        };
        let qp_time = tq.elapsed();
        self.stats.solves += 1;
        self.stats.n_vars = nv;
        self.stats.n_constraints = nc;
        match result {
            Ok(info) => {
                for (b, &(k, leg)) in self.blocks.iter().enumerate() {
                    if k == 0 {
                        self.forces_w[leg] =
                            Vector3::new(self.u[3 * b], self.u[3 * b + 1], self.u[3 * b + 2]);
                    }
                }
                self.stats.ok = true;
                self.stats.iterations = info.map_or(0, |i| i.iterations);
                self.stats.n_active = info.map_or(0, |i| i.n_active);
                self.stats.objective = info.map_or(0.0, |i| i.objective);
            }
            Err(_) => {
                let n0 = contacts[0].iter().filter(|&&c| c).count();
                for leg in 0..NLEGS {
                    if contacts[0][leg] {
                        self.forces_w[leg] =
                            Vector3::new(0.0, 0.0, self.cfg.mass * self.cfg.gravity / n0 as f64);
                    }
                }
                self.u[..nv].fill(0.0);
                self.stats.ok = false;
                self.stats.failures += 1;
                self.stats.iterations = 0;
                self.stats.n_active = 0;
                self.stats.objective = f64::NAN;
            }
        }
        self.stats.qp_time_us = qp_time.as_secs_f64() * 1e6;
        self.stats.solve_time_us = t0.elapsed().as_secs_f64() * 1e6;
        &self.forces_w
    }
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
}

impl MpcController {
    /// Creates the controller; the MPC step is `iterations_between_mpc` gait ticks.
    ///
    /// # Panics
    /// If `mpc` fails [`MpcConfig::validate`] or the gait configuration is invalid.
    pub fn new(controller: ControllerConfig, mpc: MpcConfig) -> Self {
        let dt = mpc.iterations_between_mpc as f64 * controller.gait.dt;
        let n = mpc.horizon;
        Self {
            mpc: ConvexMpc::new(mpc.clone(), dt),
            inner: LocomotionController::new(controller),
            contacts: vec![[false; NLEGS]; n],
            feet_w: vec![[Vector3::zeros(); NLEGS]; n],
            forces_w: [Vector3::zeros(); NLEGS],
            ticks_to_solve: 0,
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
    }

    /// One 2 ms tick: solves the MPC every `iterations_between_mpc` ticks (the first included),
    /// then runs the backbone with the held forces as its stance-force references.
    pub fn tick(
        &mut self,
        state: &RobotState,
        snap: &DynamicsSnapshot,
        cmd: &Command,
    ) -> &WbicOutput {
        if self.ticks_to_solve == 0 {
            self.ticks_to_solve = self.cfg.iterations_between_mpc;
            self.plan(state, snap, cmd);
            self.forces_w = *self.mpc.solve(
                &MpcState::from_robot(state, &self.cfg.com_offset_b()),
                &self.reference(state, cmd),
                &self.contacts,
                &self.feet_w,
            );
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

    /// The MPC reference for the current command and measured yaw.
    fn reference(&self, state: &RobotState, cmd: &Command) -> MpcReference {
        let (_, _, yaw) = state.quat_wb.euler_angles();
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        MpcReference {
            vel_w: r * Vector3::new(cmd.vx, cmd.vy, 0.0),
            yaw_rate: cmd.yaw_rate,
            com_height: self.inner.config().body.nominal_height + self.cfg.com_offset_b[2],
        }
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
        for (k, c) in self.contacts.iter_mut().enumerate() {
            for leg in 0..NLEGS {
                let th = if k == 0 {
                    leg_phase[leg]
                } else {
                    wrap_unit(leg_phase[leg] + k as f64 * step_dtheta)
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
                self.feet_w[k][leg] = if in_stance && (k as f64 * step_dtheta) < to_touchdown {
                    snap.foot_pos_w[leg] - radius
                } else {
                    *touchdown.get_or_insert_with(|| {
                        let t_rem = if dtheta > 0.0 {
                            to_touchdown * gcfg.dt / dtheta
                        } else {
                            gcfg.max_phase_duration
                        };
                        plan_foothold(
                            &ccfg.planner,
                            &state.pos_w,
                            &r_wb,
                            &Vector3::from(ccfg.legs.hip_offset_b[leg]),
                            &v_cmd_b,
                            cmd.yaw_rate,
                            &state.vel_w,
                            state.pos_w.z,
                            t_st,
                            t_rem,
                            &Vector2::zeros(),
                        )
                    })
                };
            }
        }
    }
}
