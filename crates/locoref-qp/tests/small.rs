//! Hand-made cases with known solutions, and the error paths.

use locoref_qp::{cholesky_in_place, QpError, QpSolver};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

fn assert_vec(x: &[f64], want: &[f64]) {
    assert_eq!(x.len(), want.len());
    for (i, (u, v)) in x.iter().zip(want).enumerate() {
        assert!(
            close(*u, *v),
            "component {i}: got {u}, want {v} (x = {x:?})"
        );
    }
}

#[test]
fn one_d_lower_bound_active() {
    // min x² − 4x  s.t. x ≥ 3  → x = 3, μ = 2, f = −3.
    let mut s = QpSolver::new(1, 0, 1);
    let mut x = [0.0];
    let info = s
        .solve(&[2.0], &[-4.0], &[], &[], &[1.0], &[3.0], &mut x)
        .unwrap();
    assert_vec(&x, &[3.0]);
    assert!(close(info.objective, -3.0));
    assert_eq!(info.n_active, 1);
    assert_eq!(s.active_set(), &[0]);
    assert_vec(s.multipliers(), &[2.0]);
}

#[test]
fn one_d_upper_bound_active() {
    // min x² − 4x  s.t. −x ≥ −1 (x ≤ 1) → x = 1, μ = 2, f = −3.
    let mut s = QpSolver::new(1, 0, 1);
    let mut x = [0.0];
    let info = s
        .solve(&[2.0], &[-4.0], &[], &[], &[-1.0], &[-1.0], &mut x)
        .unwrap();
    assert_vec(&x, &[1.0]);
    assert!(close(info.objective, -3.0));
    assert_vec(s.multipliers(), &[2.0]);
}

#[test]
fn one_d_bound_inactive() {
    // min x² − 4x  s.t. x ≥ 0 → x = 2 (bound inactive).
    let mut s = QpSolver::new(1, 0, 1);
    let mut x = [0.0];
    let info = s
        .solve(&[2.0], &[-4.0], &[], &[], &[1.0], &[0.0], &mut x)
        .unwrap();
    assert_vec(&x, &[2.0]);
    assert!(close(info.objective, -4.0));
    assert_eq!(info.n_active, 0);
    assert!(s.active_set().is_empty());
    assert_vec(s.multipliers(), &[0.0]);
}

#[test]
fn two_d_one_active_constraint() {
    // min ½|x|² − x₁ − x₂  s.t. x₁ + x₂ ≤ 1 → x = (½, ½), μ = ½, f = −¾; x₁ ≥ −5 inactive.
    let g = [1.0, 0.0, 0.0, 1.0];
    let c = [-1.0, -1.0, 1.0, 0.0];
    let d = [-1.0, -5.0];
    let mut s = QpSolver::new(2, 0, 2);
    let mut x = [0.0; 2];
    let info = s
        .solve(&g, &[-1.0, -1.0], &[], &[], &c, &d, &mut x)
        .unwrap();
    assert_vec(&x, &[0.5, 0.5]);
    assert!(close(info.objective, -0.75));
    assert_eq!(s.active_set(), &[0]);
    assert_vec(s.multipliers(), &[0.5, 0.0]);
}

#[test]
fn two_d_vertex_two_active() {
    // min ½|x − (3, −3)|² s.t. x₂ ≥ 0, x₁ − x₂ ≤ 1 → x = (1, 0), μ = (1, 2).
    let g = [1.0, 0.0, 0.0, 1.0];
    let a = [-3.0, 3.0];
    let c = [0.0, 1.0, -1.0, 1.0];
    let d = [0.0, -1.0];
    let mut s = QpSolver::new(2, 0, 2);
    let mut x = [0.0; 2];
    let info = s.solve(&g, &a, &[], &[], &c, &d, &mut x).unwrap();
    assert_vec(&x, &[1.0, 0.0]);
    assert_eq!(info.n_active, 2);
    assert_eq!(s.active_set(), &[0, 1]);
    assert_vec(s.multipliers(), &[1.0, 2.0]);
    assert!(close(info.objective, 0.5 * (4.0 + 9.0) - 9.0));
}

#[test]
fn unconstrained() {
    // x = −G⁻¹ a = −(1/3)(1, 1), f = −1/3.
    let g = [2.0, 1.0, 1.0, 2.0];
    let mut s = QpSolver::new(2, 0, 0);
    let mut x = [0.0; 2];
    let info = s
        .solve(&g, &[1.0, 1.0], &[], &[], &[], &[], &mut x)
        .unwrap();
    assert_vec(&x, &[-1.0 / 3.0, -1.0 / 3.0]);
    assert!(close(info.objective, -1.0 / 3.0));
    assert_eq!(info.iterations, 0);
    assert!(s.multipliers().is_empty());
}

#[test]
fn equality_only() {
    // min ½(x₁² + 2x₂²) s.t. x₁ + x₂ = 3 → x = (2, 1), λ = 2, f = 3.
    let g = [1.0, 0.0, 0.0, 2.0];
    let mut s = QpSolver::new(2, 1, 0);
    let mut x = [0.0; 2];
    let info = s
        .solve(&g, &[0.0, 0.0], &[1.0, 1.0], &[3.0], &[], &[], &mut x)
        .unwrap();
    assert_vec(&x, &[2.0, 1.0]);
    assert!(close(info.objective, 3.0));
    assert_eq!(info.n_active, 0);
    assert_vec(s.multipliers(), &[2.0]);
}

#[test]
fn equality_with_negative_multiplier() {
    // min ½|x|² s.t. x₁ + x₂ = −2 → x = (−1, −1), λ = −1.
    let g = [1.0, 0.0, 0.0, 1.0];
    let mut s = QpSolver::new(2, 1, 0);
    let mut x = [0.0; 2];
    s.solve(&g, &[0.0, 0.0], &[1.0, 1.0], &[-2.0], &[], &[], &mut x)
        .unwrap();
    assert_vec(&x, &[-1.0, -1.0]);
    assert_vec(s.multipliers(), &[-1.0]);
}

#[test]
fn equality_and_inequality() {
    // min ½|x|² s.t. x₁ + x₂ + x₃ = 3, x₁ ≥ 2 → x = (2, ½, ½), λ = ½, μ = 3/2, f = 9/4.
    let g = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let mut s = QpSolver::new(3, 1, 1);
    let mut x = [0.0; 3];
    let info = s
        .solve(
            &g,
            &[0.0; 3],
            &[1.0, 1.0, 1.0],
            &[3.0],
            &[1.0, 0.0, 0.0],
            &[2.0],
            &mut x,
        )
        .unwrap();
    assert_vec(&x, &[2.0, 0.5, 0.5]);
    assert!(close(info.objective, 2.25));
    assert_vec(s.multipliers(), &[0.5, 1.5]);
    assert_eq!(s.active_set(), &[0]);
}

#[test]
fn infeasible_bounds() {
    // x ≥ 1 and x ≤ 0.
    let mut s = QpSolver::new(1, 0, 2);
    let mut x = [0.0];
    let r = s.solve(&[1.0], &[0.0], &[], &[], &[1.0, -1.0], &[1.0, 0.0], &mut x);
    assert_eq!(r, Err(QpError::Infeasible));
    assert!(s.multipliers().is_empty());
    assert!(s.active_set().is_empty());
}

#[test]
fn infeasible_with_equality() {
    // x₁ + x₂ = 1, x₁ ≥ 1, x₂ ≥ 1.
    let g = [1.0, 0.0, 0.0, 1.0];
    let mut s = QpSolver::new(2, 1, 2);
    let mut x = [0.0; 2];
    let r = s.solve(
        &g,
        &[0.0, 0.0],
        &[1.0, 1.0],
        &[1.0],
        &[1.0, 0.0, 0.0, 1.0],
        &[1.0, 1.0],
        &mut x,
    );
    assert_eq!(r, Err(QpError::Infeasible));
}

#[test]
fn infeasible_zero_row() {
    // 0·x ≥ 1.
    let g = [1.0, 0.0, 0.0, 1.0];
    let mut s = QpSolver::new(2, 0, 1);
    let mut x = [0.0; 2];
    let r = s.solve(&g, &[0.0, 0.0], &[], &[], &[0.0, 0.0], &[1.0], &mut x);
    assert_eq!(r, Err(QpError::Infeasible));
    // 0·x ≥ −1 is fine.
    let r = s.solve(&g, &[0.0, 0.0], &[], &[], &[0.0, 0.0], &[-1.0], &mut x);
    assert!(r.is_ok());
}

#[test]
fn infeasible_triangle() {
    // x₁ ≥ 1, x₂ ≥ 1, x₁ + x₂ ≤ 1.5: infeasible only jointly.
    let g = [2.0, 0.3, 0.3, 1.0];
    let mut s = QpSolver::new(2, 0, 3);
    let mut x = [0.0; 2];
    let c = [1.0, 0.0, 0.0, 1.0, -1.0, -1.0];
    let r = s.solve(&g, &[0.5, -0.2], &[], &[], &c, &[1.0, 1.0, -1.5], &mut x);
    assert_eq!(r, Err(QpError::Infeasible));
    // With x₁ + x₂ ≤ 2.5 it is feasible.
    let r = s.solve(&g, &[0.5, -0.2], &[], &[], &c, &[1.0, 1.0, -2.5], &mut x);
    assert!(r.is_ok(), "{r:?}");
}

fn dims_message(r: Result<locoref_qp::QpInfo, QpError>) -> String {
    match r {
        Err(QpError::Dimensions(msg)) => msg,
        other => panic!("expected Dimensions, got {other:?}"),
    }
}

#[test]
fn bad_slice_lengths_name_the_argument() {
    let g = [1.0, 0.0, 0.0, 1.0];
    let a = [0.0, 0.0];
    let em = [1.0, 1.0];
    let cm = [1.0, 0.0];
    let mut s = QpSolver::new(4, 2, 2);
    let mut x = [0.0; 2];
    let msg = dims_message(s.solve(&g[..3], &a, &em, &[1.0], &cm, &[0.0], &mut x));
    assert!(
        msg.starts_with("g:") && msg.contains("expected length 4"),
        "{msg}"
    );
    let msg = dims_message(s.solve(&g, &a, &em, &[1.0], &cm, &[0.0], &mut x[..1]));
    assert!(
        msg.starts_with("x:") && msg.contains("expected length 2"),
        "{msg}"
    );
    let msg = dims_message(s.solve(&g, &a, &em[..1], &[1.0], &cm, &[0.0], &mut x));
    assert!(
        msg.starts_with("e_mat:") && msg.contains("expected length 2"),
        "{msg}"
    );
    let msg = dims_message(s.solve(&g, &a, &em, &[1.0], &cm, &[0.0, 1.0], &mut x));
    assert!(
        msg.starts_with("c_mat:") && msg.contains("expected length 4"),
        "{msg}"
    );
    // Capacity limits.
    let mut small = QpSolver::new(1, 0, 0);
    let msg = dims_message(small.solve(&g, &a, &[], &[], &[], &[], &mut x));
    assert!(msg.contains("max_n = 1"), "{msg}");
    let msg = dims_message(small.solve(&[1.0], &[0.0], &[1.0], &[1.0], &[], &[], &mut x[..1]));
    assert!(msg.contains("max_meq = 0"), "{msg}");
    let msg = dims_message(small.solve(&[1.0], &[0.0], &[], &[], &[1.0], &[1.0], &mut x[..1]));
    assert!(msg.contains("max_m = 0"), "{msg}");
    // Display carries the message.
    let err = QpError::Dimensions("g: expected length 4".into());
    assert!(err.to_string().contains("g: expected length 4"));
}

#[test]
fn not_positive_definite() {
    let mut s = QpSolver::new(2, 0, 0);
    let mut x = [0.0; 2];
    for g in [
        [1.0, 2.0, 2.0, 1.0],
        [0.0, 0.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0, 1.0],
        [1.0, 1.0, 1.0, 1.0],
        [f64::NAN, 0.0, 0.0, 1.0],
    ] {
        let r = s.solve(&g, &[0.0, 0.0], &[], &[], &[], &[], &mut x);
        assert_eq!(r, Err(QpError::NotPositiveDefinite), "g = {g:?}");
    }
    let mut g = [1.0, 1.0, 1.0, 1.0];
    assert_eq!(
        cholesky_in_place(&mut g, 2),
        Err(QpError::NotPositiveDefinite)
    );
}

#[test]
fn dependent_equalities() {
    let g = [1.0, 0.0, 0.0, 1.0];
    let mut s = QpSolver::new(2, 3, 0);
    let mut x = [0.0; 2];
    // Duplicate row.
    let r = s.solve(
        &g,
        &[0.0, 0.0],
        &[1.0, 1.0, 2.0, 2.0],
        &[1.0, 2.0],
        &[],
        &[],
        &mut x,
    );
    assert_eq!(r, Err(QpError::DependentEqualities));
    // Zero row.
    let r = s.solve(&g, &[0.0, 0.0], &[0.0, 0.0], &[0.0], &[], &[], &mut x);
    assert_eq!(r, Err(QpError::DependentEqualities));
    // More equalities than unknowns.
    let em = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0];
    let r = s.solve(&g, &[0.0, 0.0], &em, &[1.0, 1.0, 2.0], &[], &[], &mut x);
    assert_eq!(r, Err(QpError::DependentEqualities));
}

#[test]
fn error_display_and_trait() {
    let errs = [
        QpError::NotPositiveDefinite,
        QpError::Infeasible,
        QpError::DependentEqualities,
        QpError::MaxIterations(7),
    ];
    for e in &errs {
        let boxed: Box<dyn std::error::Error> = Box::new(e.clone());
        assert!(!boxed.to_string().is_empty());
    }
    assert!(QpError::MaxIterations(7).to_string().contains('7'));
}

#[test]
fn cholesky_helper_checks_length() {
    let mut a = [4.0, 2.0, 2.0, 3.0];
    assert!(matches!(
        cholesky_in_place(&mut a, 3),
        Err(QpError::Dimensions(_))
    ));
    cholesky_in_place(&mut a, 2).unwrap();
    assert_vec(&a, &[2.0, 0.0, 1.0, 2f64.sqrt()]);
}

#[test]
fn zero_variables() {
    // n = 0: only the signs of the right-hand sides matter.
    let mut s = QpSolver::new(0, 0, 2);
    let mut x: [f64; 0] = [];
    let info = s
        .solve(&[], &[], &[], &[], &[], &[-1.0, 0.0], &mut x)
        .unwrap();
    assert_eq!(info.objective, 0.0);
    assert_eq!(s.multipliers(), &[0.0, 0.0]);
    let r = s.solve(&[], &[], &[], &[], &[], &[-1.0, 1.0], &mut x);
    assert_eq!(r, Err(QpError::Infeasible));
}

#[test]
fn reported_iterations_count_changes() {
    // Two rows become active (two additions) and none is removed.
    let g = [1.0, 0.0, 0.0, 1.0];
    let mut s = QpSolver::new(2, 0, 2);
    let mut x = [0.0; 2];
    let info = s
        .solve(
            &g,
            &[-3.0, 3.0],
            &[],
            &[],
            &[0.0, 1.0, -1.0, 1.0],
            &[0.0, -1.0],
            &mut x,
        )
        .unwrap();
    assert_eq!(info.iterations, 2);
}
