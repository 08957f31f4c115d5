//! Shared helpers for the integration tests: random instances, a clarabel reference and KKT checks.
#![allow(dead_code)]

use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use locoref_qp::{QpInfo, QpSolver};
use locoref_test_support::csc::dense_to_csc;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Friction coefficient of the WBIC-like pyramid blocks.
pub const MU: f64 = 0.45;

/// A dense QP in the crate's form.
#[derive(Debug, Clone)]
pub struct Qp {
    pub n: usize,
    pub g: Vec<f64>,
    pub a: Vec<f64>,
    pub e_mat: Vec<f64>,
    pub e: Vec<f64>,
    pub c_mat: Vec<f64>,
    pub d: Vec<f64>,
}

impl Qp {
    pub fn meq(&self) -> usize {
        self.e.len()
    }
    pub fn m(&self) -> usize {
        self.d.len()
    }
    pub fn solve(&self, s: &mut QpSolver, x: &mut [f64]) -> Result<QpInfo, locoref_qp::QpError> {
        s.solve(
            &self.g,
            &self.a,
            &self.e_mat,
            &self.e,
            &self.c_mat,
            &self.d,
            x,
        )
    }
    /// `½ xᵀ G x + aᵀ x` with the full matrix.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let n = self.n;
        let mut f = 0.0;
        for i in 0..n {
            let gx: f64 = (0..n).map(|j| self.g[i * n + j] * x[j]).sum();
            f += x[i] * (0.5 * gx + self.a[i]);
        }
        f
    }
    /// Appends an inequality row.
    pub fn push_ineq(&mut self, row: &[f64], rhs: f64) {
        assert_eq!(row.len(), self.n);
        self.c_mat.extend_from_slice(row);
        self.d.push(rhs);
    }
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

/// Random SPD matrix `D (MᵀM/n + δ I) D` with moderate conditioning.
pub fn random_spd(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    let mv: Vec<f64> = (0..n * n).map(|_| uniform(rng, -1.0, 1.0)).collect();
    let delta = uniform(rng, 0.05, 0.5);
    let dscale: Vec<f64> = (0..n)
        .map(|_| 10f64.powf(uniform(rng, -0.5, 0.5)))
        .collect();
    let mut g = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let mut s: f64 = (0..n).map(|k| mv[k * n + i] * mv[k * n + j]).sum::<f64>() / n as f64;
            if i == j {
                s += delta;
            }
            g[i * n + j] = dscale[i] * s * dscale[j];
        }
    }
    g
}

/// Random feasible instance: `x0` random, `d = C x0 − slack` (a fraction of slacks zero), `e = E x0`.
pub fn random_qp(rng: &mut ChaCha8Rng, n: usize, meq: usize, m: usize, a_scale: f64) -> Qp {
    let g = random_spd(rng, n);
    let a: Vec<f64> = (0..n).map(|_| a_scale * uniform(rng, -1.0, 1.0)).collect();
    let x0: Vec<f64> = (0..n).map(|_| uniform(rng, -1.0, 1.0)).collect();
    let mut e_mat = Vec::with_capacity(meq * n);
    let mut e = Vec::with_capacity(meq);
    for _ in 0..meq {
        let row: Vec<f64> = (0..n).map(|_| uniform(rng, -1.0, 1.0)).collect();
        e.push(dotv(&row, &x0));
        e_mat.extend_from_slice(&row);
    }
    let mut c_mat = Vec::with_capacity(m * n);
    let mut d = Vec::with_capacity(m);
    for _ in 0..m {
        let scale = 10f64.powf(uniform(rng, -1.0, 1.0));
        let row: Vec<f64> = (0..n).map(|_| scale * uniform(rng, -1.0, 1.0)).collect();
        let slack = if rng.random_bool(0.3) {
            0.0
        } else {
            scale * uniform(rng, 0.0, 1.0)
        };
        d.push(dotv(&row, &x0) - slack);
        c_mat.extend_from_slice(&row);
    }
    Qp {
        n,
        g,
        a,
        e_mat,
        e,
        c_mat,
        d,
    }
}

/// Appends the 5 friction-pyramid rows of the foot whose force starts at column `col`.
pub fn push_pyramid(qp: &mut Qp, col: usize) {
    let n = qp.n;
    let rows: [[f64; 3]; 5] = [
        [0.0, 0.0, 1.0],
        [1.0, 0.0, MU],
        [-1.0, 0.0, MU],
        [0.0, 1.0, MU],
        [0.0, -1.0, MU],
    ];
    for r in rows {
        let mut row = vec![0.0; n];
        row[col..col + 3].copy_from_slice(&r);
        qp.push_ineq(&row, 0.0);
    }
}

pub fn dotv(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Clarabel's solution of the same problem (tight tolerances). Returns `x`.
pub fn clarabel_solve(qp: &Qp) -> Vec<f64> {
    let (n, meq, m) = (qp.n, qp.meq(), qp.m());
    let p = dense_to_csc(n, n, &qp.g, true);
    // Ax + s = b: equality rows E (s = 0), inequality rows -C (s = C x - d ≥ 0).
    let mut a_dense = qp.e_mat.clone();
    a_dense.extend(qp.c_mat.iter().map(|v| -v));
    let a = dense_to_csc(meq + m, n, &a_dense, false);
    let mut b = qp.e.clone();
    b.extend(qp.d.iter().map(|v| -v));
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    if meq > 0 {
        cones.push(ZeroConeT(meq));
    }
    if m > 0 {
        cones.push(NonnegativeConeT(m));
    }
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-11,
        tol_gap_rel: 1e-11,
        tol_feas: 1e-11,
        tol_ktratio: 1e-9,
        max_iter: 500,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &qp.a, &a, &b, &cones, settings).unwrap();
    solver.solve();
    assert!(
        matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "clarabel status {:?}",
        solver.solution.status
    );
    solver.solution.x.clone()
}

pub fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, b| a.max(b.abs()))
}

/// Asserts `x` matches clarabel's minimiser and objective to `rel` (relative, floor 1).
pub fn assert_matches_clarabel(qp: &Qp, x: &[f64], info: &QpInfo, rel: f64, label: &str) {
    let xc = clarabel_solve(qp);
    let scale = inf_norm(x).max(1.0);
    let dx = x
        .iter()
        .zip(&xc)
        .fold(0.0f64, |a, (u, v)| a.max((u - v).abs()));
    assert!(
        dx <= rel * scale,
        "{label}: |x - x_clarabel|∞ = {dx:e} (scale {scale})\nx  = {x:?}\nxc = {xc:?}"
    );
    let f = qp.objective(x);
    let fc = qp.objective(&xc);
    let fscale = f.abs().max(1.0);
    assert!(
        (f - fc).abs() <= rel * fscale,
        "{label}: objective {f} vs clarabel {fc}"
    );
    assert!(
        (info.objective - f).abs() <= 1e-10 * fscale,
        "{label}: reported objective {} vs recomputed {f}",
        info.objective
    );
}

/// Checks primal feasibility, stationarity, dual feasibility and complementarity.
pub fn assert_kkt(qp: &Qp, x: &[f64], solver: &QpSolver, tol: f64, label: &str) {
    let (n, meq, m) = (qp.n, qp.meq(), qp.m());
    let mult = solver.multipliers();
    assert_eq!(mult.len(), meq + m, "{label}: multiplier length");
    let active = solver.active_set();
    assert!(
        active.windows(2).all(|w| w[0] < w[1]),
        "{label}: active set not sorted"
    );
    let row_scale = |row: &[f64], rhs: f64| -> f64 {
        1.0 + rhs.abs() + row.iter().zip(x).map(|(c, v)| (c * v).abs()).sum::<f64>()
    };
    for k in 0..meq {
        let row = &qp.e_mat[k * n..(k + 1) * n];
        let r = dotv(row, x) - qp.e[k];
        assert!(
            r.abs() <= tol * row_scale(row, qp.e[k]),
            "{label}: equality {k} residual {r:e}"
        );
    }
    for i in 0..m {
        let row = &qp.c_mat[i * n..(i + 1) * n];
        let s = dotv(row, x) - qp.d[i];
        let sc = row_scale(row, qp.d[i]);
        assert!(s >= -tol * sc, "{label}: inequality {i} violated by {s:e}");
        let mu = mult[meq + i];
        assert!(mu >= 0.0, "{label}: negative multiplier {mu} on row {i}");
        let is_act = active.binary_search(&i).is_ok();
        if !is_act {
            assert_eq!(mu, 0.0, "{label}: inactive row {i} has multiplier {mu}");
        } else {
            assert!(
                s.abs() <= tol * sc,
                "{label}: active row {i} has slack {s:e} (complementarity)"
            );
        }
    }
    for j in 0..n {
        let mut r = qp.a[j];
        let mut sc = 1.0 + qp.a[j].abs();
        for (gjk, xk) in qp.g[j * n..(j + 1) * n].iter().zip(x) {
            let t = gjk * xk;
            r += t;
            sc += t.abs();
        }
        for (k, lambda) in mult[..meq].iter().enumerate() {
            let t = qp.e_mat[k * n + j] * lambda;
            r -= t;
            sc += t.abs();
        }
        for i in 0..m {
            let t = qp.c_mat[i * n + j] * mult[meq + i];
            r -= t;
            sc += t.abs();
        }
        assert!(
            r.abs() <= tol * sc,
            "{label}: stationarity residual {r:e} in component {j} (scale {sc})"
        );
    }
}

/// WBIC-like: `feet` stance feet, 3 force unknowns each, 5 friction-pyramid rows each, a dense
/// SPD Hessian and a linear term that pulls some feet outside their cones.
pub fn wbic_instance(feet: usize, seed: u64) -> Qp {
    let mut rng = rng(seed);
    let n = 3 * feet;
    let g = random_spd(&mut rng, n);
    let target: Vec<f64> = (0..feet)
        .flat_map(|f| {
            let fz = if f % 2 == 0 { 80.0 } else { -20.0 };
            [
                uniform(&mut rng, -60.0, 60.0),
                uniform(&mut rng, -60.0, 60.0),
                fz,
            ]
        })
        .collect();
    let a: Vec<f64> = (0..n)
        .map(|i| -(0..n).map(|j| g[i * n + j] * target[j]).sum::<f64>())
        .collect();
    let mut qp = Qp {
        n,
        g,
        a,
        e_mat: vec![],
        e: vec![],
        c_mat: vec![],
        d: vec![],
    };
    for foot in 0..feet {
        push_pyramid(&mut qp, 3 * foot);
    }
    qp
}

/// MPC-like: 20 foot forces (2 stance feet × 10 steps), 6 rows per force (pyramid and
/// fz ≤ fmax), dense condensed Hessian.
pub fn mpc_instance(seed: u64) -> Qp {
    let mut rng = rng(seed);
    let forces = 20;
    let n = 3 * forces;
    let g = random_spd(&mut rng, n);
    let target: Vec<f64> = (0..forces)
        .flat_map(|_| {
            [
                uniform(&mut rng, -30.0, 30.0),
                uniform(&mut rng, -30.0, 30.0),
                uniform(&mut rng, 20.0, 160.0),
            ]
        })
        .collect();
    let a: Vec<f64> = (0..n)
        .map(|i| -(0..n).map(|j| g[i * n + j] * target[j]).sum::<f64>())
        .collect();
    let mut qp = Qp {
        n,
        g,
        a,
        e_mat: vec![],
        e: vec![],
        c_mat: vec![],
        d: vec![],
    };
    for f in 0..forces {
        push_pyramid(&mut qp, 3 * f);
        let mut row = vec![0.0; n];
        row[3 * f + 2] = -1.0;
        qp.push_ineq(&row, -120.0);
    }
    qp
}
