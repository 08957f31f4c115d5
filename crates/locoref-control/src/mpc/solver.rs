//! The convex MPC solver: the single-rigid-body model, its exact discretisation, the condensed
//! QP over the stance forces of a contact schedule and [`ConvexMpc`], which builds and solves it.

use super::{InputMatrix, MpcConfig, StateMatrix, StateVector, NU, NX, ROWS_PER_FOOT};
use crate::types::{RobotState, NLEGS};
use locoref_qp::QpSolver;
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector2, Vector3};
use std::time::Instant;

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
    /// Horizontal start of the position reference, world frame (m): `None` starts at the
    /// measured CoM (step k at `p_CoM + v t_{k+1}`); `Some(p)` is the reference's integrated and
    /// clamped desired position (step k at `p + v t_k`, as Cheetah-Software's `trajAll`).
    pub start_xy_w: Option<Vector2<f64>>,
    /// Roll reference over the horizon (rad); 0 unless the pitch/roll compensation is on.
    pub roll: f64,
    /// Pitch reference over the horizon (rad); 0 unless the pitch/roll compensation is on.
    pub pitch: f64,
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
        self.x0 = x0.to_vector(self.cfg.gravity);
        let yaw0 = x0.rpy.z;

        // Discrete model, linearised about the current yaw.
        let (a_d, phi) = discretize(&continuous_a(yaw0), self.dt);
        self.a_d = a_d;
        self.a_sparse.set(&self.a_d, true);
        self.write_reference(x0, reference);
        self.write_input_matrices(x0, reference, feet_w, &phi);
        self.write_blocks(contacts);
        self.write_prediction();
        self.write_gradient();
        self.write_hessian();

        // Friction pyramid and normal-force bound per stance foot: block diagonal, so the matrix
        // depends only on the number of blocks and is rewritten only when that changes.
        let nv = self.n_var;
        if self.c_layout != Some(nv) {
            self.write_constraints();
            self.c_layout = Some(nv);
        }
    }

    /// The reference's planar velocity at time `t` after the solve: with
    /// [`MpcConfig::turn_reference`] the commanded velocity turned by the yaw rate, else as
    /// commanded.
    fn reference_velocity(&self, reference: &MpcReference, t: f64) -> Vector2<f64> {
        let v = Vector2::new(reference.vel_w.x, reference.vel_w.y);
        if self.cfg.turn_reference {
            let (s, c) = (reference.yaw_rate * t).sin_cos();
            Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
        } else {
            v
        }
    }

    /// The reference trajectory x_ref,1..N (position by the midpoint rule on the turned
    /// velocity), from the reference's start point when it has one, else the measured CoM.
    fn write_reference(&mut self, x0: &MpcState, reference: &MpcReference) {
        let (dt, g, yaw0) = (self.dt, self.cfg.gravity, x0.rpy.z);
        let mut p = reference.start_xy_w.unwrap_or(x0.com_w.xy());
        for k in 0..self.cfg.horizon {
            let t = (k + 1) as f64 * dt;
            let p_k = if reference.start_xy_w.is_some() {
                // the reference's trajectory: step k (the state after k + 1 steps) at p + v k dt
                let p_k = p;
                p += self.reference_velocity(reference, t - 0.5 * dt) * dt;
                p_k
            } else {
                p += self.reference_velocity(reference, t - 0.5 * dt) * dt;
                p
            };
            let v_k = self.reference_velocity(reference, t);
            block_mut(&mut self.x_ref, k).copy_from_slice(&[
                reference.roll,
                reference.pitch,
                yaw0 + reference.yaw_rate * t,
                p_k.x,
                p_k.y,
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
    }

    /// Input matrices B_d,k: lever arms about the CoM moving at the commanded velocity from the
    /// measured CoM (the position reference of step k − 1 when it starts there; measured at
    /// step 0), at the reference height; `phi` is the discretization's input integral.
    fn write_input_matrices(
        &mut self,
        x0: &MpcState,
        reference: &MpcReference,
        feet_w: &[[Vector3<f64>; NLEGS]],
        phi: &StateMatrix,
    ) {
        let dt = self.dt;
        let iw_inv = world_inertia_inv(&self.inertia_b_inv, x0.rpy.z);
        let mut pc = x0.com_w.xy();
        for k in 0..self.cfg.horizon {
            let c_k = if k == 0 {
                x0.com_w
            } else {
                pc += self.reference_velocity(reference, k as f64 * dt - 0.5 * dt) * dt;
                Vector3::new(pc.x, pc.y, reference.com_height)
            };
            let r: [Vector3<f64>; NLEGS] = std::array::from_fn(|leg| feet_w[k][leg] - c_k);
            let b_c = continuous_b(&iw_inv, self.cfg.mass, &r);
            // Only the ω and v rows of B_c are nonzero.
            self.b_d[k] = phi.fixed_columns::<6>(6) * b_c.fixed_rows::<6>(6);
        }
    }

    /// The force-variable blocks (step, leg) of the schedule's stance legs and each step's
    /// stance count; sets the QP's variable and constraint counts.
    fn write_blocks(&mut self, contacts: &[[bool; NLEGS]]) {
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
        self.n_var = 3 * self.blocks.len();
        self.n_con = ROWS_PER_FOOT * self.blocks.len();
    }

    /// The free response x_free,k = A_d^{k+1} x₀, A_qp (A_d^{k+1}, column by column) and B_qp's
    /// columns: B_{d,k} at the column's step k, A_d-propagated below (zero above, not stored).
    fn write_prediction(&mut self) {
        let (n, nv) = (self.cfg.horizon, self.n_var);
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
    }

    /// Gradient: g = 2 B_qpᵀ S (x_free − x_ref) by the backward recursion
    /// Z_k = S e_k + A_dᵀ Z_{k+1} (Z_N = 0), g_c = 2 b_cᵀ Z_{k_c} with b_c the column's
    /// block at its own step k_c (B_qp is zero above it and A_d-propagated below), less the
    /// weight-share term when the force cost is about m g / n.
    fn write_gradient(&mut self) {
        let (n, nv) = (self.cfg.horizon, self.n_var);
        let a_sp = &self.a_sparse;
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
    }

    /// Hessian: H_{c1,c2} = 2 (Σ_{i ≥ k1} B_qp[i,c1]ᵀ S B_qp[i,c2] + α δ) for c1 ≥ c2 (so
    /// k1 ≥ k2). With B_qp[i,c] = A_d^{i−k} b_c this is 2 b_{c1}ᵀ P_{k1} B_qp[k1,c2] where
    /// P_k = Σ_{m=0}^{N−1−k} (A_dᵐ)ᵀ S A_dᵐ, i.e. P_{N−1} = S, P_k = S + A_dᵀ P_{k+1} A_d;
    /// the upper triangle mirrored.
    fn write_hessian(&mut self) {
        let (n, nv) = (self.cfg.horizon, self.n_var);
        let q = self.q_diag;
        let mut pk = StateMatrix::from_diagonal(&StateVector::from(q));
        for k in (0..n).rev() {
            if k + 1 < n {
                pk = self.a_sparse.congruence(&self.p_ctg[k + 1]);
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
