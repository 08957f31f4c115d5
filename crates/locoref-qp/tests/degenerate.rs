//! Degenerate instances: friction-pyramid tips (five rows active at one point, linearly
//! dependent), duplicate and scaled-duplicate rows, WBIC-like blocks with equalities.

mod common;

use common::*;
use locoref_qp::QpSolver;
use rand::Rng;

fn empty_qp(n: usize, g: Vec<f64>, a: Vec<f64>) -> Qp {
    Qp {
        n,
        g,
        a,
        e_mat: vec![],
        e: vec![],
        c_mat: vec![],
        d: vec![],
    }
}

/// Clarabel (an interior-point method) is only accurate to a few 1e-6 at these degenerate
/// points, so the comparison is looser than in the random tests; exact answers are asserted
/// separately where they are known.
const CLARABEL_REL: f64 = 1e-5;

fn solve_checked(qp: &Qp, label: &str) -> (Vec<f64>, QpSolver) {
    let mut s = QpSolver::new(qp.n, qp.meq(), qp.m());
    let mut x = vec![0.0; qp.n];
    let info = qp
        .solve(&mut s, &mut x)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    assert_kkt(qp, &x, &s, 1e-9, label);
    assert_matches_clarabel(qp, &x, &info, CLARABEL_REL, label);
    (x, s)
}

#[test]
fn single_pyramid_tip() {
    // Unconstrained optimum pulls straight down: the tip f = 0 is optimal and all five rows
    // are active there.
    let g = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let mut qp = empty_qp(3, g, vec![0.0, 0.0, 1.0]);
    push_pyramid(&mut qp, 0);
    let (x, s) = solve_checked(&qp, "tip");
    assert!(inf_norm(&x) <= 1e-12, "x = {x:?}");
    // The multipliers must reproduce a = Cᵀμ.
    let mu = s.multipliers();
    let fz: f64 = mu[0] + MU * (mu[1] + mu[2] + mu[3] + mu[4]);
    assert!((fz - 1.0).abs() < 1e-12, "μ = {mu:?}");
}

#[test]
fn pyramid_tip_pulled_sideways() {
    // Pull down and sideways, but within the polar cone: still the tip.
    for (k, a) in [[0.3, -0.2, 2.0], [2.0, 0.0, 5.0], [-0.4, 0.4, 0.9]]
        .iter()
        .enumerate()
    {
        let g = vec![2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 1.0];
        let mut qp = empty_qp(3, g, a.to_vec());
        push_pyramid(&mut qp, 0);
        let (x, _) = solve_checked(&qp, &format!("sideways {k}"));
        assert!(inf_norm(&x) <= 1e-12, "case {k}: x = {x:?}");
    }
}

#[test]
fn pyramid_edge_and_face() {
    // Outside the cone but not in the polar cone: optimum on an edge or face, f ≠ 0.
    for (k, t) in [
        [1.0, 0.0, 0.5],
        [1.0, 1.0, 0.2],
        [0.0, -3.0, 1.0],
        [0.5, 0.0, -0.1],
    ]
    .iter()
    .enumerate()
    {
        let g = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let a: Vec<f64> = t.iter().map(|v| -v).collect();
        let mut qp = empty_qp(3, g, a);
        push_pyramid(&mut qp, 0);
        solve_checked(&qp, &format!("edge {k}"));
    }
}

#[test]
fn four_feet_all_tips_with_duplicates() {
    // a = Cᵀμ for random μ ≥ 0 (many zero) makes x = 0 the unique optimum, with 20 rows
    // (plus duplicates) active at x = 0 in a 12-dimensional space.
    let mut rng = rng(0xdead_0001);
    for k in 0..40 {
        let g = random_spd(&mut rng, 12);
        let mut qp = empty_qp(12, g, vec![0.0; 12]);
        for foot in 0..4 {
            push_pyramid(&mut qp, 3 * foot);
        }
        // Duplicates: exact copies and positive multiples of some rows.
        let base_m = qp.m();
        for i in 0..base_m {
            if rng.random_bool(0.3) {
                let scale = if rng.random_bool(0.5) {
                    1.0
                } else {
                    uniform(&mut rng, 0.1, 10.0)
                };
                let row: Vec<f64> = qp.c_mat[i * 12..(i + 1) * 12]
                    .iter()
                    .map(|v| v * scale)
                    .collect();
                qp.push_ineq(&row, 0.0);
            }
        }
        let mut a = vec![0.0; 12];
        for i in 0..qp.m() {
            let mu = if rng.random_bool(0.4) {
                0.0
            } else {
                uniform(&mut rng, 0.0, 5.0)
            };
            for (aj, cij) in a.iter_mut().zip(&qp.c_mat[i * 12..(i + 1) * 12]) {
                *aj += cij * mu;
            }
        }
        qp.a = a;
        let (x, _) = solve_checked(&qp, &format!("tips {k}"));
        assert!(inf_norm(&x) <= 1e-10, "tips {k}: x = {x:?}");
    }
}

/// WBIC-like: 4 feet, random SPD G, random pull (some feet towards the tip), friction
/// pyramids, optional fz ≤ fmax rows, duplicated rows, optionally 6 equalities.
fn wbic_like(rng: &mut rand_chacha::ChaCha8Rng, feet: usize, with_eq: bool) -> Qp {
    let n = 3 * feet;
    let g = random_spd(rng, n);
    // Target forces: some feet want to pull (fz < 0), some push outside the cone.
    let target: Vec<f64> = (0..feet)
        .flat_map(|_| {
            let fz = uniform(rng, -60.0, 120.0);
            [uniform(rng, -60.0, 60.0), uniform(rng, -60.0, 60.0), fz]
        })
        .collect();
    let mut a = vec![0.0; n];
    for i in 0..n {
        a[i] = -(0..n).map(|j| g[i * n + j] * target[j]).sum::<f64>();
    }
    let mut qp = empty_qp(n, g, a);
    for foot in 0..feet {
        push_pyramid(&mut qp, 3 * foot);
        if rng.random_bool(0.5) {
            let mut row = vec![0.0; n];
            row[3 * foot + 2] = -1.0;
            qp.push_ineq(&row, -100.0);
        }
    }
    let base_m = qp.m();
    for i in 0..base_m {
        if rng.random_bool(0.2) {
            let row = qp.c_mat[i * n..(i + 1) * n].to_vec();
            let rhs = qp.d[i];
            qp.push_ineq(&row, rhs);
        }
    }
    if with_eq {
        // Net force and moment rows (random lever arms) with a feasible right-hand side:
        // evaluate them at a force that is strictly inside every pyramid.
        let inside: Vec<f64> = (0..feet)
            .flat_map(|_| {
                [
                    uniform(rng, -5.0, 5.0),
                    uniform(rng, -5.0, 5.0),
                    uniform(rng, 20.0, 80.0),
                ]
            })
            .collect();
        let arms: Vec<[f64; 3]> = (0..feet)
            .map(|_| {
                [
                    uniform(rng, -0.3, 0.3),
                    uniform(rng, -0.2, 0.2),
                    uniform(rng, -0.35, -0.25),
                ]
            })
            .collect();
        for axis in 0..3 {
            let mut row = vec![0.0; n];
            for foot in 0..feet {
                row[3 * foot + axis] = 1.0;
            }
            qp.e.push(dotv(&row, &inside));
            qp.e_mat.extend_from_slice(&row);
        }
        for axis in 0..3 {
            // (r × f)_axis = r_{a+1} f_{a+2} − r_{a+2} f_{a+1}.
            let (i1, i2) = ((axis + 1) % 3, (axis + 2) % 3);
            let mut row = vec![0.0; n];
            for (foot, r) in arms.iter().enumerate() {
                row[3 * foot + i2] += r[i1];
                row[3 * foot + i1] -= r[i2];
            }
            qp.e.push(dotv(&row, &inside));
            qp.e_mat.extend_from_slice(&row);
        }
    }
    qp
}

#[test]
fn wbic_like_random_pulls() {
    let mut rng = rng(0xdead_0002);
    let mut tips = 0;
    for k in 0..120 {
        let feet = rng.random_range(1..=4);
        let qp = wbic_like(&mut rng, feet, false);
        let (x, _) = solve_checked(&qp, &format!("wbic {k} ({feet} feet)"));
        tips += (0..feet)
            .filter(|f| inf_norm(&x[3 * f..3 * f + 3]) <= 1e-9)
            .count();
    }
    assert!(tips > 30, "only {tips} feet ended at the pyramid tip");
}

#[test]
fn wbic_like_with_equalities() {
    let mut rng = rng(0xdead_0003);
    for k in 0..60 {
        let feet = rng.random_range(3..=4);
        let qp = wbic_like(&mut rng, feet, true);
        solve_checked(&qp, &format!("wbic-eq {k} ({feet} feet)"));
    }
}

#[test]
fn duplicated_rows_do_not_change_the_answer() {
    let mut rng = rng(0xdead_0004);
    for k in 0..40 {
        let qp = random_qp(&mut rng, 10, 0, 16, 10.0);
        let (x, _) = solve_checked(&qp, &format!("orig {k}"));
        let mut dup = qp.clone();
        for i in 0..qp.m() {
            let row = qp.c_mat[i * 10..(i + 1) * 10].to_vec();
            dup.push_ineq(&row, qp.d[i]);
            let row2: Vec<f64> = row.iter().map(|v| 3.0 * v).collect();
            dup.push_ineq(&row2, 3.0 * qp.d[i]);
        }
        let (xd, _) = solve_checked(&dup, &format!("dup {k}"));
        let diff = x
            .iter()
            .zip(&xd)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            diff <= 1e-9 * inf_norm(&x).max(1.0),
            "dup {k}: diff {diff:e}"
        );
    }
}

#[test]
fn pyramid_infeasible() {
    // fz ≥ 0 with fz ≤ −1 on top of the pyramid.
    let g = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let mut qp = empty_qp(3, g, vec![0.0, 0.0, 1.0]);
    push_pyramid(&mut qp, 0);
    qp.push_ineq(&[0.0, 0.0, -1.0], 1.0);
    let mut s = QpSolver::new(3, 0, 6);
    let mut x = [0.0; 3];
    assert_eq!(
        qp.solve(&mut s, &mut x),
        Err(locoref_qp::QpError::Infeasible)
    );
    // |fx| ≥ 1 forced by a row while fz ≤ 1 keeps |fx| ≤ μ: infeasible as well.
    qp.c_mat.truncate(15);
    qp.d.truncate(5);
    qp.push_ineq(&[1.0, 0.0, 0.0], 1.0);
    qp.push_ineq(&[0.0, 0.0, -1.0], -1.0);
    let mut s = QpSolver::new(3, 0, 7);
    assert_eq!(
        qp.solve(&mut s, &mut x),
        Err(locoref_qp::QpError::Infeasible)
    );
}

#[test]
fn many_rows_through_an_equality_determined_vertex() {
    // meq ≥ n − 1 (nearly) pins x at x0 and every inequality row passes through x0 (zero
    // slack), with an ill-conditioned G: the rows are satisfied only up to rounding noise,
    // which must not be reported as infeasibility (it is without the noise rule).
    let mut rng = rng(0xdead_0005);
    let mut solver = QpSolver::new(8, 8, 60);
    for k in 0..1000 {
        let n = rng.random_range(2..=8);
        let meq = if k % 2 == 0 { n } else { n - 1 };
        let mut qp = random_qp(&mut rng, n, meq, 0, 10.0);
        let sc: Vec<f64> = (0..n)
            .map(|_| 10f64.powf(uniform(&mut rng, -2.0, 2.0)))
            .collect();
        for i in 0..n {
            for j in 0..n {
                qp.g[i * n + j] *= sc[i] * sc[j];
            }
        }
        // x0 is recoverable from the equalities: solve them with a tiny QP.
        let mut x0 = vec![0.0; n];
        let mut eq_only = qp.clone();
        eq_only.a = vec![0.0; n];
        eq_only.solve(&mut solver, &mut x0).unwrap();
        let m = rng.random_range(10..=60);
        for _ in 0..m {
            let row: Vec<f64> = (0..n).map(|_| uniform(&mut rng, -1.0, 1.0)).collect();
            let rhs = dotv(&row, &x0);
            qp.push_ineq(&row, rhs);
        }
        let mut x = vec![0.0; n];
        let label = format!("vertex {k} (n {n}, meq {meq}, m {m})");
        qp.solve(&mut solver, &mut x)
            .unwrap_or_else(|e| panic!("{label}: {e}"));
        // G's condition number reaches ~1e8 here, so x is only accurate to ~1e-8 relative.
        assert_kkt(&qp, &x, &solver, 1e-6, &label);
    }
}
