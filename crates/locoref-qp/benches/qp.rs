//! Timing of the Goldfarb–Idnani solver on WBIC- and MPC-sized instances, with clarabel on
//! the same instances (setup + solve, default settings) for a ratio.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};
use common::*;
use criterion::{criterion_group, criterion_main, Criterion};
use locoref_qp::QpSolver;
use locoref_test_support::csc::dense_to_csc;

struct ClarabelData {
    p: clarabel::algebra::CscMatrix<f64>,
    a: clarabel::algebra::CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

fn clarabel_data(qp: &Qp) -> ClarabelData {
    let neg_c: Vec<f64> = qp.c_mat.iter().map(|v| -v).collect();
    ClarabelData {
        p: dense_to_csc(qp.n, qp.n, &qp.g, true),
        a: dense_to_csc(qp.m(), qp.n, &neg_c, false),
        b: qp.d.iter().map(|v| -v).collect(),
        cones: vec![NonnegativeConeT(qp.m())],
    }
}

fn clarabel_solve_default(qp: &Qp, cd: &ClarabelData) -> f64 {
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let mut s = DefaultSolver::new(&cd.p, &qp.a, &cd.a, &cd.b, &cd.cones, settings).unwrap();
    s.solve();
    debug_assert!(matches!(s.solution.status, SolverStatus::Solved));
    s.solution.x[0]
}

fn bench(c: &mut Criterion) {
    let cases = [
        ("wbic_n6_m10", wbic_instance(2, 11)),
        ("wbic_n12_m20", wbic_instance(4, 12)),
        ("mpc_n60_m120", mpc_instance(13)),
    ];
    let mut solver = QpSolver::new(60, 0, 120);
    for (name, qp) in &cases {
        let mut x = vec![0.0; qp.n];
        let info = qp.solve(&mut solver, &mut x).unwrap();
        let xc = clarabel_solve(qp);
        let dx = x
            .iter()
            .zip(&xc)
            .fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
        eprintln!(
            "{name}: n {} m {} active {} iterations {} objective {:.6} |x - x_clarabel|inf {dx:.1e}",
            qp.n,
            qp.m(),
            info.n_active,
            info.iterations,
            info.objective
        );
    }

    let mut group = c.benchmark_group("qp");
    for (name, qp) in &cases {
        let mut x = vec![0.0; qp.n];
        group.bench_function(format!("goldfarb_idnani/{name}"), |b| {
            b.iter(|| {
                let info = solver
                    .solve(
                        black_box(&qp.g),
                        black_box(&qp.a),
                        &[],
                        &[],
                        black_box(&qp.c_mat),
                        black_box(&qp.d),
                        &mut x,
                    )
                    .unwrap();
                black_box((info, x[0]))
            })
        });
        let cd = clarabel_data(qp);
        group.bench_function(format!("clarabel/{name}"), |b| {
            b.iter(|| black_box(clarabel_solve_default(black_box(qp), &cd)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
