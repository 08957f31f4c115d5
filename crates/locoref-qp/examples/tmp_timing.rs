#[path = "../tests/common/mod.rs"]
mod common;
use common::*;
use locoref_qp::QpSolver;
use std::hint::black_box;
use std::time::Instant;
fn main() {
    let arg = std::env::args().nth(1);
    let mut u = wbic_instance(4, 12);
    u.c_mat.clear();
    u.d.clear();
    let mut i6 = wbic_instance(4, 12);
    // satisfied rows only: scale rhs very negative
    for v in &mut i6.d {
        *v = -1e9;
    }
    let cases = [
        ("n6", wbic_instance(2, 11)),
        ("n12", wbic_instance(4, 12)),
        ("mpc", mpc_instance(13)),
        ("n12u", u),
        ("n12sat", i6),
    ];
    let mut s = QpSolver::new(60, 0, 120);
    for (name, qp) in &cases {
        let mut x = vec![0.0; qp.n];
        if let Some(a) = &arg {
            if a != name {
                continue;
            }
            for _ in 0..100 {
                black_box(
                    s.solve(black_box(&qp.g), &qp.a, &[], &[], &qp.c_mat, &qp.d, &mut x)
                        .unwrap(),
                );
            }
            continue;
        }
        let reps = if qp.n > 20 { 200 } else { 20000 };
        let mut best = f64::INFINITY;
        for _ in 0..30 {
            let t = Instant::now();
            for _ in 0..reps {
                black_box(
                    s.solve(black_box(&qp.g), &qp.a, &[], &[], &qp.c_mat, &qp.d, &mut x)
                        .unwrap(),
                );
            }
            best = best.min(t.elapsed().as_secs_f64() / reps as f64);
        }
        println!("{name}: {:.3} us", best * 1e6);
    }
}
