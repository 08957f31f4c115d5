//! A small dense, allocation-free Goldfarb–Idnani dual active-set QP solver.
//!
//! # Problem
//!
//! ```text
//! minimise   ½ xᵀ G x + aᵀ x
//! subject to E x  = e      (meq rows, meq may be 0)
//!            C x ≥ d      (m rows, m may be 0)
//! ```
//!
//! `G` (n×n) must be symmetric positive definite; only its lower triangle (`j ≤ i`) is read.
//! All matrices are dense, row-major `&[f64]` slices. The sizes are taken from the vectors:
//! `n = a.len()`, `meq = e.len()`, `m = d.len()`.
//!
//! # Method
//!
//! The dual method of Goldfarb & Idnani (1983), in the form popularised by "quadprog".
//! Once per solve `G = L Lᵀ` is factorised and inverted to `J = L⁻ᵀ`, which gives the
//! unconstrained minimiser `−G⁻¹a = −J Jᵀ a`. The solver then
//! maintains `J = L⁻ᵀ Q` and the upper-triangular `R` of the QR factorisation
//! `L⁻¹ N = Q [R; 0]` of the active normals `N`, so that every change of the active set costs
//! `O(n²)`: adding a row applies one Householder reflection to the trailing columns of `J`,
//! removing one restores `R` with Givens rotations. Equality rows are added first and never
//! leave the active set. Each outer iteration then picks the most violated inequality row
//! (largest violation divided by the row's 2-norm, lowest index on ties) and takes
//! primal/dual steps until it becomes active, dropping rows whose multipliers reach zero on
//! the way. Products with a constraint row are restricted to its nonzero column range, so
//! block-sparse rows (friction pyramids, per-force MPC rows) are cheap.
//!
//! # Tolerances
//!
//! * Feasibility: inequality row `i` counts as satisfied when
//!   `cᵢᵀx − dᵢ ≥ −1e-10 · (|dᵢ| + ‖cᵢ‖₁ · max(1, ‖x‖∞))`, a bound on the rounding error of
//!   evaluating the row, relative to its scale (so it is invariant to scaling a row).
//! * Linear dependence: a new normal `n⁺` is treated as dependent on the active normals when
//!   the part of `Jᵀn⁺` outside the active span is below `1e-12` of its full norm.
//! * Infeasibility: a violated row whose normal depends on the active normals (`n⁺ = N r`),
//!   with no active multiplier able to give way, proves infeasibility
//!   ([`QpError::Infeasible`]) unless its violation is below `1e-9 · (1 + Σⱼ|rⱼ|‖nⱼ‖₁/‖n⁺‖₁)`
//!   in the relative measure above (rounding noise of the active rows, amplified by `r`).
//!   Such a row is set aside until the next removal from the active set, and the returned
//!   `x` may violate it by that much. This only happens at highly degenerate points (more
//!   rows through one vertex than unknowns) with ill-conditioned data.
//! * Positive definiteness: a Cholesky pivot must exceed `1e-14` times its diagonal entry.
//! * Iteration guard: at most `10 · (n + meq + m) + 100` active-set changes per solve.
//!
//! # Conventions
//!
//! Multipliers satisfy `G x + a = Eᵀ λ + Cᵀ μ` with `μ ≥ 0` and `μᵢ (cᵢᵀx − dᵢ) = 0`.
//! [`QpSolver::multipliers`] returns `λ` followed by `μ`.
//!
//! The solver is deterministic (no randomness, no threads, fixed summation order), and after
//! [`QpSolver::new`] a successful [`QpSolver::solve`] performs no heap allocation (only the
//! error message of [`QpError::Dimensions`] allocates).

#![forbid(unsafe_code)]
#![warn(missing_docs)]

use std::fmt;

/// Relative feasibility tolerance for inequality rows (see the crate docs).
const FEAS_TOL: f64 = 1e-10;
/// Relative tolerance below which a new normal counts as linearly dependent.
const DEP_TOL: f64 = 1e-12;
/// Relative tolerance for the dual step direction entries used in the ratio test.
const RATIO_TOL: f64 = 1e-13;
/// Relative violation (times the amplification `1 + Σ|rⱼ|‖nⱼ‖₁/‖n⁺‖₁`) up to which a row that
/// cannot enter the active set (its normal `n⁺ = N r` depends on the active normals and no
/// active multiplier can give way) is treated as rounding noise rather than as a proof of
/// infeasibility.
const NOISE_TOL: f64 = 1e-9;
/// Relative tolerance on Cholesky pivots.
const PD_TOL: f64 = 1e-14;

/// Summary of a successful solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpInfo {
    /// Objective value `½ xᵀ G x + aᵀ x` at the returned minimiser.
    pub objective: f64,
    /// Number of active-set changes (additions, equality rows included, plus removals).
    pub iterations: usize,
    /// Number of inequality rows in the final active set (`active_set().len()`).
    pub n_active: usize,
}

/// Reasons a solve can fail.
#[derive(Debug, Clone, PartialEq)]
pub enum QpError {
    /// A slice has the wrong length or a size exceeds the solver's capacity; names the argument.
    Dimensions(String),
    /// `G` is not (numerically) symmetric positive definite.
    NotPositiveDefinite,
    /// The constraints admit no feasible point.
    Infeasible,
    /// The equality rows are linearly dependent (or an equality row is zero).
    DependentEqualities,
    /// The iteration guard was hit; carries the limit.
    MaxIterations(usize),
}

impl fmt::Display for QpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            QpError::Dimensions(msg) => write!(f, "QP dimension error: {msg}"),
            QpError::NotPositiveDefinite => write!(f, "QP Hessian is not positive definite"),
            QpError::Infeasible => write!(f, "QP constraints are infeasible"),
            QpError::DependentEqualities => {
                write!(f, "QP equality constraints are linearly dependent")
            }
            QpError::MaxIterations(k) => write!(f, "QP solver hit the limit of {k} iterations"),
        }
    }
}

impl std::error::Error for QpError {}

/// In-place Cholesky factorisation `A = L Lᵀ` of a row-major n×n SPD matrix (lower triangle read).
///
/// On success the lower triangle of `a` holds `L` and the strict upper triangle is zeroed.
/// Fails with [`QpError::Dimensions`] if `a.len() != n * n` and with
/// [`QpError::NotPositiveDefinite`] if a pivot is not above `1e-14` times its diagonal entry
/// (non-finite entries included); `a` is then partially overwritten.
pub fn cholesky_in_place(a: &mut [f64], n: usize) -> Result<(), QpError> {
    if a.len() != n * n {
        return Err(QpError::Dimensions(format!(
            "a: expected length {} (n×n with n = {n}), got {}",
            n * n,
            a.len()
        )));
    }
    factor_lower(a, n)?;
    for i in 0..n {
        a[i * n + i + 1..(i + 1) * n].fill(0.0);
    }
    Ok(())
}

/// Cholesky factor of the lower triangle of the row-major `a` (n×n), written over that lower
/// triangle; the strict upper triangle is neither read nor written.
///
/// Left-looking by columns: once `Lⱼⱼ` is known, the entries `Lᵢⱼ` (i > j) below it are
/// independent dot products, which keeps the dependency chains short.
fn factor_lower(a: &mut [f64], n: usize) -> Result<(), QpError> {
    for j in 0..n {
        let (head, tail) = a.split_at_mut((j + 1) * n);
        let row_j = &mut head[j * n..j * n + j + 1];
        let ajj = row_j[j];
        let s = ajj - dot(&row_j[..j], &row_j[..j]);
        if !is_above(s, PD_TOL * ajj) || !s.is_finite() {
            return Err(QpError::NotPositiveDefinite);
        }
        let ljj = s.sqrt();
        row_j[j] = ljj;
        let inv = 1.0 / ljj;
        let lj = &row_j[..j];
        for row_i in tail.chunks_exact_mut(n) {
            row_i[j] = (row_i[j] - dot(&row_i[..j], lj)) * inv;
        }
    }
    Ok(())
}

/// Dense Goldfarb–Idnani QP solver with workspaces sized at construction.
#[derive(Debug, Clone)]
pub struct QpSolver {
    max_n: usize,
    max_meq: usize,
    max_m: usize,
    /// `J = L⁻ᵀ Q`, column-major (column `j` is `jmat[j n .. (j+1) n]`).
    jmat: Vec<f64>,
    /// Upper-triangular `R`, column-major with stride `n`.
    rmat: Vec<f64>,
    /// `d = Jᵀ n⁺`.
    dvec: Vec<f64>,
    /// Primal step direction.
    zvec: Vec<f64>,
    /// Dual step direction (one entry per active row).
    rvec: Vec<f64>,
    /// Multipliers of the active rows, in active-set order.
    uact: Vec<f64>,
    /// Constraint ids of the active rows (`< meq`: equality, else `meq + inequality row`).
    act: Vec<usize>,
    /// 2-norms of all rows (equalities then inequalities).
    norm2: Vec<f64>,
    /// 1-norms of all rows (equalities then inequalities).
    norm1: Vec<f64>,
    /// Reciprocal 2-norms of all rows (1 for zero rows).
    inv_norm2: Vec<f64>,
    /// `C x` for the current iterate.
    cx: Vec<f64>,
    /// First nonzero column of each row (equalities then inequalities).
    lo: Vec<usize>,
    /// One past the last nonzero column of each row.
    hi: Vec<usize>,
    /// Whether each inequality row is in the active set.
    is_active: Vec<bool>,
    /// Rows set aside until the next removal: violated only at rounding-noise level and
    /// dependent on the active rows.
    ignored: Vec<bool>,
    /// Output multipliers (equalities then inequalities).
    mult: Vec<f64>,
    /// Output active inequality rows, sorted.
    active_out: Vec<usize>,
    n_mult: usize,
    n_active_out: usize,
}

/// Borrowed problem data with sizes resolved.
struct Rows<'a> {
    n: usize,
    meq: usize,
    e_mat: &'a [f64],
    e: &'a [f64],
    c_mat: &'a [f64],
    d: &'a [f64],
}

impl Rows<'_> {
    /// Normal and right-hand side of constraint `id` (equalities first).
    #[inline]
    fn row(&self, id: usize) -> (&[f64], f64) {
        let n = self.n;
        if id < self.meq {
            (&self.e_mat[id * n..(id + 1) * n], self.e[id])
        } else {
            let i = id - self.meq;
            (&self.c_mat[i * n..(i + 1) * n], self.d[i])
        }
    }
}

fn dim_err(name: &str, expected: usize, what: &str, got: usize) -> QpError {
    QpError::Dimensions(format!(
        "{name}: expected length {expected} ({what}), got {got}"
    ))
}

fn cap_err(what: &str, value: usize, cap: &str, cap_value: usize) -> QpError {
    QpError::Dimensions(format!(
        "{what} = {value} exceeds {cap} = {cap_value} given to QpSolver::new"
    ))
}

impl QpSolver {
    /// Allocates all workspaces for problems up to these sizes; solve() allocates nothing.
    pub fn new(max_n: usize, max_meq: usize, max_m: usize) -> Self {
        let nn = max_n * max_n;
        let rows = max_meq + max_m;
        QpSolver {
            max_n,
            max_meq,
            max_m,
            jmat: vec![0.0; nn],
            rmat: vec![0.0; nn],
            dvec: vec![0.0; max_n],
            zvec: vec![0.0; max_n],
            rvec: vec![0.0; max_n],
            uact: vec![0.0; max_n],
            act: vec![0; max_n],
            norm2: vec![0.0; rows],
            norm1: vec![0.0; rows],
            inv_norm2: vec![0.0; rows],
            cx: vec![0.0; max_m],
            lo: vec![0; rows],
            hi: vec![0; rows],
            is_active: vec![false; max_m],
            ignored: vec![false; max_m],
            mult: vec![0.0; rows],
            active_out: vec![0; max_m],
            n_mult: 0,
            n_active_out: 0,
        }
    }

    /// Multipliers of the last solve: equality rows then inequality rows (0 for inactive).
    ///
    /// Empty after a failed solve.
    pub fn multipliers(&self) -> &[f64] {
        &self.mult[..self.n_mult]
    }

    /// Indices of the inequality rows active at the last solution (sorted ascending).
    ///
    /// This is the final working set; rows that merely touch their bound with a zero
    /// multiplier (degenerate points) need not be listed. Empty after a failed solve.
    pub fn active_set(&self) -> &[usize] {
        &self.active_out[..self.n_active_out]
    }

    /// Solves the QP; `g` is n×n row-major and is NOT modified (copy into workspace);
    /// `e_mat` meq×n row-major, `c_mat` m×n row-major. Writes the minimiser into `x` (len n).
    ///
    /// On error the contents of `x` are unspecified.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        g: &[f64],
        a: &[f64],
        e_mat: &[f64],
        e: &[f64],
        c_mat: &[f64],
        d: &[f64],
        x: &mut [f64],
    ) -> Result<QpInfo, QpError> {
        self.n_mult = 0;
        self.n_active_out = 0;
        let n = a.len();
        let meq = e.len();
        let m = d.len();
        if n > self.max_n {
            return Err(cap_err("n (a.len())", n, "max_n", self.max_n));
        }
        if meq > self.max_meq {
            return Err(cap_err("meq (e.len())", meq, "max_meq", self.max_meq));
        }
        if m > self.max_m {
            return Err(cap_err("m (d.len())", m, "max_m", self.max_m));
        }
        if g.len() != n * n {
            return Err(dim_err("g", n * n, "n×n, n = a.len()", g.len()));
        }
        if x.len() != n {
            return Err(dim_err("x", n, "n = a.len()", x.len()));
        }
        if e_mat.len() != meq * n {
            return Err(dim_err(
                "e_mat",
                meq * n,
                "meq×n, meq = e.len(), n = a.len()",
                e_mat.len(),
            ));
        }
        if c_mat.len() != m * n {
            return Err(dim_err(
                "c_mat",
                m * n,
                "m×n, m = d.len(), n = a.len()",
                c_mat.len(),
            ));
        }

        let rows = Rows {
            n,
            meq,
            e_mat,
            e,
            c_mat,
            d,
        };
        let nn = n * n;
        let nrows = meq + m;
        let mut w = Work {
            n,
            meq,
            m,
            jmat: &mut self.jmat[..nn],
            rmat: &mut self.rmat[..nn],
            dvec: &mut self.dvec[..n],
            zvec: &mut self.zvec[..n],
            rvec: &mut self.rvec[..n],
            uact: &mut self.uact[..n],
            act: &mut self.act[..n],
            norm2: &mut self.norm2[..nrows],
            norm1: &mut self.norm1[..nrows],
            inv_norm2: &mut self.inv_norm2[..nrows],
            cx: &mut self.cx[..m],
            lo: &mut self.lo[..nrows],
            hi: &mut self.hi[..nrows],
            is_active: &mut self.is_active[..m],
            ignored: &mut self.ignored[..m],
            q: 0,
            iterations: 0,
            max_iter: 10 * (n + meq + m) + 100,
        };
        w.unconstrained_minimiser(g, a, x)?;
        let dense_rows = w.measure_rows(&rows);
        w.add_equalities(&rows, x)?;
        while let Some(ip) = w.most_violated(&rows, dense_rows, x) {
            w.enforce(&rows, ip, x)?;
        }
        let (q, iterations) = (w.q, w.iterations);

        // Outputs.
        let mult = &mut self.mult[..nrows];
        mult.fill(0.0);
        let mut n_active = 0;
        for pos in 0..q {
            mult[self.act[pos]] = self.uact[pos];
            if self.act[pos] >= meq {
                self.active_out[n_active] = self.act[pos] - meq;
                n_active += 1;
            }
        }
        self.active_out[..n_active].sort_unstable();
        self.n_mult = nrows;
        self.n_active_out = n_active;
        Ok(QpInfo {
            objective: objective(g, a, x),
            iterations,
            n_active,
        })
    }
}

/// ½ xᵀ G x + aᵀ x from the lower triangle of G (the part that was factorised).
fn objective(g: &[f64], a: &[f64], x: &[f64]) -> f64 {
    let n = a.len();
    let mut objective = 0.0;
    for i in 0..n {
        let row = &g[i * n..i * n + i];
        objective += x[i] * (0.5 * g[i * n + i] * x[i] + dot(row, &x[..i]) + a[i]);
    }
    objective
}

/// The dual active-set iteration's state over the solver's workspaces, split once per solve:
/// J = L⁻ᵀ Q and the upper-triangular R of the active normals, the step vectors, the active
/// set (rows and multipliers) and the row norms and nonzero ranges.
struct Work<'a> {
    n: usize,
    meq: usize,
    m: usize,
    jmat: &'a mut [f64],
    rmat: &'a mut [f64],
    dvec: &'a mut [f64],
    zvec: &'a mut [f64],
    rvec: &'a mut [f64],
    uact: &'a mut [f64],
    act: &'a mut [usize],
    norm2: &'a mut [f64],
    norm1: &'a mut [f64],
    inv_norm2: &'a mut [f64],
    cx: &'a mut [f64],
    lo: &'a mut [usize],
    hi: &'a mut [usize],
    is_active: &'a mut [bool],
    ignored: &'a mut [bool],
    /// Active rows.
    q: usize,
    iterations: usize,
    max_iter: usize,
}

impl Work<'_> {
    /// Factorises G = L Lᵀ, forms J = L⁻ᵀ (column-major J = row-major L⁻¹) and writes the
    /// unconstrained minimiser x = −G⁻¹ a = −J Jᵀ a.
    #[inline]
    fn unconstrained_minimiser(
        &mut self,
        g: &[f64],
        a: &[f64],
        x: &mut [f64],
    ) -> Result<(), QpError> {
        let n = self.n;
        // R's workspace is free until the first row enters the active set: hold L there.
        self.rmat.copy_from_slice(g);
        factor_lower(self.rmat, n)?;
        self.jmat.fill(0.0);
        invert_lower(self.rmat, self.jmat, n);
        rows_dot(self.jmat, n, n, a, self.dvec);
        for v in self.dvec.iter_mut() {
            *v = -*v;
        }
        combo(self.jmat, n, n, self.dvec, x);
        Ok(())
    }

    /// Row norms and nonzero ranges (block-sparse rows such as friction pyramids only touch
    /// a few columns; all products with a row are restricted to its range). Returns whether
    /// the inequality rows are dense enough for a blocked product.
    #[inline]
    fn measure_rows(&mut self, rows: &Rows) -> bool {
        let n = self.n;
        let mut ineq_support = 0;
        for id in 0..self.meq + self.m {
            let (row, _) = rows.row(id);
            let first = row.iter().position(|&v| v != 0.0).unwrap_or(n);
            let last = row.iter().rposition(|&v| v != 0.0).map_or(first, |j| j + 1);
            let (mut s1, mut s2) = (0.0, 0.0);
            for &v in &row[first..last] {
                s1 += v.abs();
                s2 += v * v;
            }
            self.norm1[id] = s1;
            self.norm2[id] = s2.sqrt();
            self.inv_norm2[id] = if s2 > 0.0 { 1.0 / s2.sqrt() } else { 1.0 };
            self.lo[id] = first;
            self.hi[id] = last;
            if id >= self.meq {
                ineq_support += last - first;
            }
        }
        self.is_active.fill(false);
        self.ignored.fill(false);
        2 * ineq_support > self.m * n
    }

    /// Adds the equality rows, first and for good.
    #[inline]
    fn add_equalities(&mut self, rows: &Rows, x: &mut [f64]) -> Result<(), QpError> {
        let n = self.n;
        for id in 0..self.meq {
            self.iterations += 1;
            let q = self.q;
            let (np, bp) = rows.row(id);
            let (d2sq, dsq) = step_directions(
                self.jmat,
                self.rmat,
                n,
                q,
                np,
                (self.lo[id], self.hi[id]),
                self.dvec,
                self.zvec,
                self.rvec,
            );
            if !is_above(d2sq, DEP_TOL * DEP_TOL * dsq) || !d2sq.is_finite() {
                return Err(QpError::DependentEqualities);
            }
            let t = -(dot(np, x) - bp) / d2sq;
            axpy(t, self.zvec, x);
            for pos in 0..q {
                self.uact[pos] -= t * self.rvec[pos];
            }
            add_active(self.jmat, self.rmat, n, q, self.dvec, self.zvec, d2sq);
            self.act[q] = id;
            self.uact[q] = t;
            self.q += 1;
        }
        Ok(())
    }

    /// The most violated inactive inequality row (violation over its norm), if any is
    /// violated beyond the feasibility tolerance.
    #[inline]
    fn most_violated(&mut self, rows: &Rows, dense_rows: bool, x: &[f64]) -> Option<usize> {
        let (n, meq) = (self.n, self.meq);
        let (c_mat, d) = (rows.c_mat, rows.d);
        let xinf = x.iter().fold(1.0f64, |acc, v| acc.max(v.abs()));
        if dense_rows {
            rows_dot(c_mat, n, n, x, self.cx);
        } else {
            for (i, ci) in self.cx.iter_mut().enumerate() {
                if !self.is_active[i] {
                    let (l, h) = (self.lo[meq + i], self.hi[meq + i]);
                    *ci = dot(&c_mat[i * n + l..i * n + h], &x[l..h]);
                }
            }
        }
        let mut best: Option<usize> = None;
        let mut best_v = 0.0;
        for (i, ((&ci, &bi), &act_i)) in
            self.cx.iter().zip(d).zip(self.is_active.iter()).enumerate()
        {
            let s = ci - bi;
            if act_i || s >= 0.0 || self.ignored[i] {
                continue;
            }
            let id = meq + i;
            let tol = FEAS_TOL * (bi.abs() + self.norm1[id] * xinf);
            if s < -tol {
                let v = -s * self.inv_norm2[id];
                if v > best_v {
                    best_v = v;
                    best = Some(i);
                }
            }
        }
        best
    }

    /// Makes inequality row `ip` active: partial steps drop blocking rows until the full step
    /// adds it; a row in the span of the active normals with no row to give way is either
    /// rounding noise (ignored until the active set changes) or proof of infeasibility.
    #[inline]
    fn enforce(&mut self, rows: &Rows, ip: usize, x: &mut [f64]) -> Result<(), QpError> {
        let (n, meq) = (self.n, self.meq);
        let p = meq + ip;
        let (np, bp) = rows.row(p);
        let np_norm = self.norm2[p];
        let mut up = 0.0;
        loop {
            self.iterations += 1;
            if self.iterations > self.max_iter {
                return Err(QpError::MaxIterations(self.max_iter));
            }
            let q = self.q;
            let (d2sq, dsq) = step_directions(
                self.jmat,
                self.rmat,
                n,
                q,
                np,
                (self.lo[p], self.hi[p]),
                self.dvec,
                self.zvec,
                self.rvec,
            );
            let (t1, drop_pos) = self.blocking_step(np_norm);

            let has_primal = d2sq > DEP_TOL * DEP_TOL * dsq && d2sq.is_finite();
            if !has_primal {
                // n⁺ lies in the span of the active normals: step in the dual only.
                let Some(k) = drop_pos else {
                    // No active row can give way: infeasible, unless the violation is
                    // rounding noise and nothing has been changed for this row yet.
                    if up == 0.0 && self.is_rounding_noise(np, bp, p, x) {
                        self.ignored[ip] = true;
                        return Ok(());
                    }
                    return Err(QpError::Infeasible);
                };
                self.partial_step(t1, k, &mut up);
                continue;
            }

            // Full step length: makes row p exactly active.
            let (l, h) = (self.lo[p], self.hi[p]);
            let t2 = (-(dot(&np[l..h], &x[l..h]) - bp) / d2sq).max(0.0);
            if t2 <= t1 {
                axpy(t2, self.zvec, x);
                update_multipliers(
                    &mut self.uact[..q],
                    &self.rvec[..q],
                    &self.act[..q],
                    meq,
                    t2,
                );
                add_active(self.jmat, self.rmat, n, q, self.dvec, self.zvec, d2sq);
                self.act[q] = p;
                self.uact[q] = up + t2;
                self.is_active[ip] = true;
                self.q += 1;
                return Ok(());
            }
            let k = drop_pos.expect("t1 < t2 implies a blocking row");
            axpy(t1, self.zvec, x);
            self.partial_step(t1, k, &mut up);
        }
    }

    /// Partial step length: the largest dual step keeping the inequality multipliers ≥ 0, and
    /// the active position that reaches zero first.
    #[inline]
    fn blocking_step(&self, np_norm: f64) -> (f64, Option<usize>) {
        let mut t1 = f64::INFINITY;
        let mut drop_pos: Option<usize> = None;
        for pos in 0..self.q {
            let id = self.act[pos];
            if id < self.meq {
                continue;
            }
            let rj = self.rvec[pos];
            if rj * self.norm2[id] > RATIO_TOL * np_norm {
                let ratio = self.uact[pos] / rj;
                if ratio < t1 {
                    t1 = ratio;
                    drop_pos = Some(pos);
                }
            }
        }
        (t1, drop_pos)
    }

    /// A dual step of `t1` that drops active position `k`; `up` accumulates the entering
    /// row's multiplier.
    #[inline]
    fn partial_step(&mut self, t1: f64, k: usize, up: &mut f64) {
        let q = self.q;
        update_multipliers(
            &mut self.uact[..q],
            &self.rvec[..q],
            &self.act[..q],
            self.meq,
            t1,
        );
        *up += t1;
        drop_active(
            self.jmat,
            self.rmat,
            self.n,
            q,
            k,
            self.act,
            self.uact,
            self.is_active,
            self.meq,
        );
        self.q -= 1;
        self.ignored.fill(false);
    }

    /// Whether row `p`'s violation is within the rounding noise of the active rows, amplified
    /// by the coefficients of n⁺ = N r.
    #[inline]
    fn is_rounding_noise(&self, np: &[f64], bp: f64, p: usize, x: &[f64]) -> bool {
        let mut amp = self.norm1[p];
        for pos in 0..self.q {
            amp += self.rvec[pos].abs() * self.norm1[self.act[pos]];
        }
        let amp = if self.norm1[p] > 0.0 {
            amp / self.norm1[p]
        } else {
            1.0
        };
        let xinf = x.iter().fold(1.0f64, |acc, v| acc.max(v.abs()));
        let (l, h) = (self.lo[p], self.hi[p]);
        let sp = dot(&np[l..h], &x[l..h]) - bp;
        sp >= -NOISE_TOL * amp * (bp.abs() + self.norm1[p] * xinf)
    }
}

/// `u ← u − t r`, clamping inequality multipliers at zero.
#[inline]
fn update_multipliers(u: &mut [f64], r: &[f64], act: &[usize], meq: usize, t: f64) {
    for ((uj, &rj), &id) in u.iter_mut().zip(r).zip(act) {
        *uj -= t * rj;
        if id >= meq && *uj < 0.0 {
            *uj = 0.0;
        }
    }
}

/// Computes `d = Jᵀ n⁺`, `z = J₂ d₂` and `r = R⁻¹ d₁` for `q` active rows (`n⁺` is zero
/// outside `lo..hi`).
///
/// Returns `(‖d₂‖², ‖d‖²)`.
#[allow(clippy::too_many_arguments)]
#[inline]
fn step_directions(
    jmat: &[f64],
    rmat: &[f64],
    n: usize,
    q: usize,
    np: &[f64],
    (lo, hi): (usize, usize),
    dvec: &mut [f64],
    zvec: &mut [f64],
    rvec: &mut [f64],
) -> (f64, f64) {
    // d = Jᵀ n⁺ over the nonzero range of n⁺ only.
    rows_dot(&jmat[lo..], n, hi - lo, &np[lo..hi], dvec);
    combo(&jmat[q * n..], n, n, &dvec[q..n], zvec);
    let d1sq = dot(&dvec[..q], &dvec[..q]);
    let d2sq = dot(&dvec[q..n], &dvec[q..n]);
    // Back substitution with the column-major upper-triangular R.
    rvec[..q].copy_from_slice(&dvec[..q]);
    for j in (0..q).rev() {
        let col = &rmat[j * n..j * n + j + 1];
        let rj = rvec[j] / col[j];
        rvec[j] = rj;
        axpy(-rj, &col[..j], &mut rvec[..j]);
    }
    (d2sq, d1sq + d2sq)
}

/// Appends the normal whose `d = Jᵀ n⁺` (and `z = J₂ d₂`) is given as active column `q`.
///
/// A Householder reflection `H` with `H d₂ = −σ e₁` (σ = sign(d_q)‖d₂‖) is applied to the
/// trailing columns `J₂ ← J₂ H = J₂ − β (J₂ v) vᵀ`, where `J₂ v = z + σ J e_q` needs no extra
/// product. Then `d[0..q]` and `−σ` become column `q` of `R`.
fn add_active(
    jmat: &mut [f64],
    rmat: &mut [f64],
    n: usize,
    q: usize,
    dvec: &mut [f64],
    zvec: &mut [f64],
    d2sq: f64,
) {
    let dq = dvec[q];
    if q + 1 < n {
        let h = d2sq.sqrt();
        let sigma = if dq >= 0.0 { h } else { -h };
        // v = d₂ + σ e₁ (kept in dvec[q..]); β = 2 / vᵀv.
        let beta = 1.0 / (h * (h + dq.abs()));
        dvec[q] = dq + sigma;
        // w = J₂ v = z + σ J e_q (stored in zvec).
        axpy(sigma, &jmat[q * n..(q + 1) * n], zvec);
        for j in q..n {
            let coef = -beta * dvec[j];
            if coef != 0.0 {
                axpy(coef, zvec, &mut jmat[j * n..(j + 1) * n]);
            }
        }
        dvec[q] = -sigma;
    }
    rmat[q * n..q * n + q + 1].copy_from_slice(&dvec[..q + 1]);
}

/// Removes active position `k` of `q`, restoring `R` to triangular form with Givens rotations.
#[allow(clippy::too_many_arguments)]
fn drop_active(
    jmat: &mut [f64],
    rmat: &mut [f64],
    n: usize,
    q: usize,
    k: usize,
    act: &mut [usize],
    uact: &mut [f64],
    is_active: &mut [bool],
    meq: usize,
) {
    let id = act[k];
    debug_assert!(id >= meq);
    is_active[id - meq] = false;
    act.copy_within(k + 1..q, k);
    uact.copy_within(k + 1..q, k);
    // Shift columns k+1..q of R left by one.
    rmat.copy_within((k + 1) * n..q * n, k * n);
    // Columns k..q-2 now have one sub-diagonal entry each: zero them.
    for j in k..q - 1 {
        let a = rmat[j * n + j];
        let b = rmat[j * n + j + 1];
        if b == 0.0 {
            continue;
        }
        let h = (a * a + b * b).sqrt();
        let (c, s) = (a / h, b / h);
        rmat[j * n + j] = h;
        rmat[j * n + j + 1] = 0.0;
        for col in j + 1..q - 1 {
            let ra = rmat[col * n + j];
            let rb = rmat[col * n + j + 1];
            rmat[col * n + j] = c * ra + s * rb;
            rmat[col * n + j + 1] = c * rb - s * ra;
        }
        rotate_columns(jmat, n, j, c, s);
    }
}

/// Applies `(col_j, col_{j+1}) ← (c col_j + s col_{j+1}, −s col_j + c col_{j+1})` to `J`.
#[inline]
fn rotate_columns(jmat: &mut [f64], n: usize, j: usize, c: f64, s: f64) {
    let (lo, hi) = jmat.split_at_mut((j + 1) * n);
    let cj = &mut lo[j * n..];
    let cj1 = &mut hi[..n];
    for (u, v) in cj.iter_mut().zip(cj1.iter_mut()) {
        let (a, b) = (*u, *v);
        *u = c * a + s * b;
        *v = c * b - s * a;
    }
}

/// Writes `X = L⁻¹` (row-major, lower triangular) for the row-major lower-triangular `L`
/// (its strict upper triangle is not read); the strict upper triangle of `xmat` must be zero
/// on entry and is not written.
fn invert_lower(l: &[f64], xmat: &mut [f64], n: usize) {
    for i in 0..n {
        let (done, rest) = xmat.split_at_mut(i * n);
        let row_i = &mut rest[..n];
        let l_row = &l[i * n..i * n + n];
        // Row i of L⁻¹ = −(1/Lᵢᵢ) Σ_{k<i} Lᵢₖ (row k of L⁻¹); rows k < i vanish beyond column k.
        combo(done, n, i, &l_row[..i], row_i);
        let inv = 1.0 / l_row[i];
        for v in &mut row_i[..i] {
            *v *= -inv;
        }
        row_i[i] = inv;
    }
}

/// `out[k] = mat[k stride .. k stride + len] · v` for every `k < out.len()`, four rows at a time.
#[inline]
fn rows_dot(mat: &[f64], stride: usize, len: usize, v: &[f64], out: &mut [f64]) {
    let count = out.len();
    let v = &v[..len];
    let pairs = len / 2 * 2;
    let mut k = 0;
    while k + 4 <= count {
        let r0 = &mat[k * stride..k * stride + len];
        let r1 = &mat[(k + 1) * stride..(k + 1) * stride + len];
        let r2 = &mat[(k + 2) * stride..(k + 2) * stride + len];
        let r3 = &mat[(k + 3) * stride..(k + 3) * stride + len];
        let mut a0 = [0.0f64; 2];
        let mut a1 = [0.0f64; 2];
        let mut a2 = [0.0f64; 2];
        let mut a3 = [0.0f64; 2];
        for ((((c0, c1), c2), c3), vv) in r0
            .chunks_exact(2)
            .zip(r1.chunks_exact(2))
            .zip(r2.chunks_exact(2))
            .zip(r3.chunks_exact(2))
            .zip(v.chunks_exact(2))
        {
            a0[0] += c0[0] * vv[0];
            a0[1] += c0[1] * vv[1];
            a1[0] += c1[0] * vv[0];
            a1[1] += c1[1] * vv[1];
            a2[0] += c2[0] * vv[0];
            a2[1] += c2[1] * vv[1];
            a3[0] += c3[0] * vv[0];
            a3[1] += c3[1] * vv[1];
        }
        if pairs < len {
            let vl = v[pairs];
            a0[0] += r0[pairs] * vl;
            a1[0] += r1[pairs] * vl;
            a2[0] += r2[pairs] * vl;
            a3[0] += r3[pairs] * vl;
        }
        out[k] = a0[0] + a0[1];
        out[k + 1] = a1[0] + a1[1];
        out[k + 2] = a2[0] + a2[1];
        out[k + 3] = a3[0] + a3[1];
        k += 4;
    }
    while k < count {
        out[k] = dot(&mat[k * stride..k * stride + len], v);
        k += 1;
    }
}

/// `out[..len] = Σⱼ coef[j] · mat[j stride .. j stride + len]`, four vectors at a time.
#[inline]
fn combo(mat: &[f64], stride: usize, len: usize, coef: &[f64], out: &mut [f64]) {
    let out = &mut out[..len];
    let count = coef.len();
    let mut k = 0;
    if count < 4 {
        out.fill(0.0);
    }
    while k + 4 <= count {
        let r0 = &mat[k * stride..k * stride + len];
        let r1 = &mat[(k + 1) * stride..(k + 1) * stride + len];
        let r2 = &mat[(k + 2) * stride..(k + 2) * stride + len];
        let r3 = &mat[(k + 3) * stride..(k + 3) * stride + len];
        let (c0, c1, c2, c3) = (coef[k], coef[k + 1], coef[k + 2], coef[k + 3]);
        if k == 0 {
            for i in 0..len {
                out[i] = (c0 * r0[i] + c1 * r1[i]) + (c2 * r2[i] + c3 * r3[i]);
            }
        } else {
            for i in 0..len {
                out[i] += (c0 * r0[i] + c1 * r1[i]) + (c2 * r2[i] + c3 * r3[i]);
            }
        }
        k += 4;
    }
    while k < count {
        axpy(coef[k], &mat[k * stride..k * stride + len], out);
        k += 1;
    }
}

/// `v > t`, false when either is NaN.
#[inline(always)]
fn is_above(v: f64, t: f64) -> bool {
    matches!(v.partial_cmp(&t), Some(std::cmp::Ordering::Greater))
}

/// Dot product with four independent accumulators (fixed order, so deterministic).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    let ac = a[..len].chunks_exact(4);
    let bc = b[..len].chunks_exact(4);
    let (ar, br) = (ac.remainder(), bc.remainder());
    let mut acc = [0.0f64; 4];
    for (x, y) in ac.zip(bc) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (x, y) in ar.iter().zip(br) {
        s += x * y;
    }
    s
}

/// `y ← y + α x` (pairs, so that short vectors need no scalar tail loop).
#[inline(always)]
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    let mut yc = y.chunks_exact_mut(2);
    let mut xc = x.chunks_exact(2);
    for (yy, xx) in (&mut yc).zip(&mut xc) {
        yy[0] += alpha * xx[0];
        yy[1] += alpha * xx[1];
    }
    for (yy, xx) in yc.into_remainder().iter_mut().zip(xc.remainder()) {
        *yy += alpha * xx;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_reconstructs_matrix() {
        let a0 = [4.0, 2.0, 0.4, 2.0, 5.0, 1.0, 0.4, 1.0, 3.0];
        let mut l = a0;
        cholesky_in_place(&mut l, 3).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                if j > i {
                    assert_eq!(l[i * 3 + j], 0.0);
                }
                let s: f64 = (0..3).map(|k| l[i * 3 + k] * l[j * 3 + k]).sum();
                assert!((s - a0[i * 3 + j]).abs() < 1e-12, "({i},{j}): {s}");
            }
        }
    }

    #[test]
    fn cholesky_rejects_bad_input() {
        let mut a = [1.0, 2.0, 2.0, 1.0];
        assert_eq!(
            cholesky_in_place(&mut a, 2),
            Err(QpError::NotPositiveDefinite)
        );
        let mut a = [1.0, 0.0, 0.0];
        assert!(matches!(
            cholesky_in_place(&mut a, 2),
            Err(QpError::Dimensions(_))
        ));
    }

    #[test]
    fn inverse_of_cholesky_factor() {
        // X = L⁻¹: lower triangular and X L = I.
        for n in [1usize, 3, 5, 9, 13] {
            let mut g = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    let v = 1.0 / (1.0 + (i as f64 - j as f64).abs()) + (i * j) as f64 * 1e-3;
                    g[i * n + j] = v + if i == j { n as f64 } else { 0.0 };
                }
            }
            let mut l = g.clone();
            cholesky_in_place(&mut l, n).unwrap();
            let mut x = vec![0.0; n * n];
            invert_lower(&l, &mut x, n);
            for i in 0..n {
                for j in 0..n {
                    if j > i {
                        assert_eq!(x[i * n + j], 0.0);
                    }
                    let xl: f64 = (0..n).map(|k| x[i * n + k] * l[k * n + j]).sum();
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((xl - want).abs() < 1e-13, "n {n} ({i},{j}): {xl}");
                }
            }
        }
    }

    #[test]
    fn dot_matches_naive() {
        let a: Vec<f64> = (0..11).map(|i| i as f64 * 0.5 - 2.0).collect();
        let b: Vec<f64> = (0..11).map(|i| (i * i) as f64 * 0.25).collect();
        let naive: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot(&a, &b) - naive).abs() < 1e-12);
    }
}
