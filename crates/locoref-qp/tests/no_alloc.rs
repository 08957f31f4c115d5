//! Proves that `QpSolver::solve` performs no heap allocation after construction, using a
//! counting global allocator (counts only on the thread that enables it).

mod common;

use common::*;
use locoref_qp::{QpError, QpSolver};
use locoref_test_support::alloc::counted;

locoref_test_support::counting_allocator!();

#[test]
fn solve_does_not_allocate() {
    // The counter itself works.
    let (_, n) = counted(|| std::hint::black_box(vec![1u8; 16]));
    assert!(n >= 1, "counting allocator did not see a Vec allocation");

    let mut rng = rng(7);
    let problems = [
        random_qp(&mut rng, 6, 0, 10, 5.0),
        random_qp(&mut rng, 12, 0, 20, 5.0),
        random_qp(&mut rng, 12, 6, 24, 5.0),
        random_qp(&mut rng, 60, 0, 120, 5.0),
        random_qp(&mut rng, 3, 0, 0, 1.0),
    ];
    let mut solver = QpSolver::new(60, 6, 120);
    let mut xs: Vec<Vec<f64>> = problems.iter().map(|p| vec![0.0; p.n]).collect();
    let mut infeasible_x = [0.0];

    let (results, allocs) = counted(|| {
        let mut active = 0;
        for _ in 0..3 {
            for (p, x) in problems.iter().zip(xs.iter_mut()) {
                let info = p.solve(&mut solver, x).expect("feasible instance");
                active += info.n_active + solver.active_set().len() + solver.multipliers().len();
            }
            // Error paths other than Dimensions do not allocate either.
            let r = solver.solve(
                &[1.0],
                &[0.0],
                &[],
                &[],
                &[1.0, -1.0],
                &[1.0, 0.0],
                &mut infeasible_x,
            );
            assert!(matches!(r, Err(QpError::Infeasible)));
            let r = solver.solve(&[-1.0], &[0.0], &[], &[], &[], &[], &mut infeasible_x);
            assert!(matches!(r, Err(QpError::NotPositiveDefinite)));
        }
        active
    });
    assert_eq!(allocs, 0, "solve() allocated {allocs} times");
    assert!(results > 0);
}
