//! Cross-check against clarabel on seeded random feasible instances, plus KKT checks.

mod common;

use common::*;
use locoref_qp::QpSolver;
use rand::Rng;

struct Stats {
    solved: usize,
    with_active: usize,
    with_drops: usize,
    total_active: usize,
}

fn run(seed: u64, count: usize, n_range: (usize, usize), meq: usize, m_max: usize) -> Stats {
    let mut rng = rng(seed);
    let mut solver = QpSolver::new(n_range.1, meq, m_max);
    let mut stats = Stats {
        solved: 0,
        with_active: 0,
        with_drops: 0,
        total_active: 0,
    };
    for k in 0..count {
        let n = rng.random_range(n_range.0..=n_range.1);
        let m = rng.random_range(0..=m_max);
        let a_scale = 10f64.powf(uniform(&mut rng, -1.0, 1.5));
        let qp = random_qp(&mut rng, n, meq, m, a_scale);
        let mut x = vec![0.0; n];
        let label = format!("seed {seed} instance {k} (n {n}, meq {meq}, m {m})");
        let info = qp
            .solve(&mut solver, &mut x)
            .unwrap_or_else(|e| panic!("{label}: {e}"));
        assert_eq!(info.n_active, solver.active_set().len());
        assert_kkt(&qp, &x, &solver, 1e-9, &label);
        assert_matches_clarabel(&qp, &x, &info, 1e-6, &label);
        stats.solved += 1;
        stats.total_active += info.n_active;
        if info.n_active > 0 {
            stats.with_active += 1;
        }
        if info.iterations > info.n_active + meq {
            stats.with_drops += 1;
        }
    }
    stats
}

#[test]
fn wbic_sized_without_equalities() {
    let s = run(0x5eed_0001, 150, (6, 18), 0, 24);
    assert_eq!(s.solved, 150);
    // The instances must exercise the active-set machinery, including removals.
    assert!(
        s.with_active > 100,
        "only {} instances had active rows",
        s.with_active
    );
    assert!(
        s.with_drops > 5,
        "only {} instances dropped a row",
        s.with_drops
    );
}

#[test]
fn wbic_sized_with_six_equalities() {
    let s = run(0x5eed_0002, 100, (6, 18), 6, 24);
    assert_eq!(s.solved, 100);
    assert!(
        s.with_active > 50,
        "only {} instances had active rows",
        s.with_active
    );
}

#[test]
fn mpc_sized() {
    let s = run(0x5eed_0003, 6, (60, 60), 0, 120);
    assert_eq!(s.solved, 6);
    assert!(
        s.total_active > 20,
        "only {} active rows in total",
        s.total_active
    );
}

#[test]
fn mpc_sized_with_equalities() {
    let s = run(0x5eed_0004, 3, (60, 60), 12, 120);
    assert_eq!(s.solved, 3);
}

#[test]
fn deterministic_and_workspace_reuse() {
    // Same answer bit for bit from a fresh solver and from one reused across sizes.
    let mut rng = rng(99);
    let big = random_qp(&mut rng, 60, 0, 120, 5.0);
    let small = random_qp(&mut rng, 12, 6, 20, 5.0);
    let mut reused = QpSolver::new(60, 6, 120);
    let mut x_big = vec![0.0; 60];
    let mut x_small = vec![0.0; 12];
    let i_big = big.solve(&mut reused, &mut x_big).unwrap();
    let i_small = small.solve(&mut reused, &mut x_small).unwrap();
    let mult_small = reused.multipliers().to_vec();
    for _ in 0..3 {
        let mut x2 = vec![0.0; 60];
        assert_eq!(big.solve(&mut reused, &mut x2).unwrap(), i_big);
        assert_eq!(x2, x_big);
        let mut fresh = QpSolver::new(12, 6, 20);
        let mut x3 = vec![1.0; 12];
        assert_eq!(small.solve(&mut fresh, &mut x3).unwrap(), i_small);
        assert_eq!(x3, x_small);
        assert_eq!(fresh.multipliers(), &mult_small[..]);
    }
}

#[test]
fn badly_scaled_rows_and_objective() {
    // Rows scaled over 8 orders of magnitude and a large linear term.
    let mut rng = rng(0x5eed_0005);
    let mut solver = QpSolver::new(12, 0, 24);
    for k in 0..30 {
        let mut qp = random_qp(&mut rng, 12, 0, 24, 50.0);
        for i in 0..qp.m() {
            let s = 10f64.powf(uniform(&mut rng, -4.0, 4.0));
            for v in &mut qp.c_mat[i * 12..(i + 1) * 12] {
                *v *= s;
            }
            qp.d[i] *= s;
        }
        let mut x = vec![0.0; 12];
        let label = format!("scaled instance {k}");
        let info = qp.solve(&mut solver, &mut x).unwrap();
        assert_kkt(&qp, &x, &solver, 1e-9, &label);
        assert_matches_clarabel(&qp, &x, &info, 1e-6, &label);
    }
}
