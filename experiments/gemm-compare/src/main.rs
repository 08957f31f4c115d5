//! sgemm rate of `matrixmultiply` (locoref's choice) and `gemm` (faer's kernels) on the matrix
//! products of one thread's share of a PPO minibatch step, for both training recipes: each
//! product alone, and the whole set back to back (what the update runs). One thread.

use std::time::Instant;

#[derive(Clone, Copy)]
struct Shape {
    m: usize,
    k: usize,
    n: usize,
    a_t: bool,
    b_t: bool,
}

/// Forward `x·W` per layer, then from the top `dW = xᵀ·δ` and (above the input) `δ·Wᵀ`.
fn train_shapes(sizes: &[usize], rows: usize) -> Vec<Shape> {
    let mut v = Vec::new();
    for w in sizes.windows(2) {
        v.push(Shape { m: rows, k: w[0], n: w[1], a_t: false, b_t: false });
    }
    for (l, w) in sizes.windows(2).enumerate().rev() {
        v.push(Shape { m: w[0], k: rows, n: w[1], a_t: true, b_t: false });
        if l > 0 {
            v.push(Shape { m: rows, k: w[1], n: w[0], a_t: false, b_t: true });
        }
    }
    v
}

struct Ops {
    s: Shape,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

fn strides(s: Shape) -> ((isize, isize), (isize, isize)) {
    let a = if s.a_t { (1, s.m as isize) } else { (s.k as isize, 1) };
    let b = if s.b_t { (1, s.k as isize) } else { (s.n as isize, 1) };
    (a, b)
}

fn run_mm(o: &mut Ops) {
    let s = o.s;
    let ((rsa, csa), (rsb, csb)) = strides(s);
    // SAFETY: operand lengths match the shape and strides; C does not alias A or B.
    unsafe {
        matrixmultiply::sgemm(
            s.m, s.k, s.n, 1.0, o.a.as_ptr(), rsa, csa, o.b.as_ptr(), rsb, csb, 0.0,
            o.c.as_mut_ptr(), s.n as isize, 1,
        )
    }
}

fn run_gemm(o: &mut Ops) {
    let s = o.s;
    let ((rsa, csa), (rsb, csb)) = strides(s);
    // SAFETY: as above; gemm takes (column, row) strides.
    unsafe {
        gemm::gemm(
            s.m, s.n, s.k, o.c.as_mut_ptr(), 1, s.n as isize, false, o.a.as_ptr(), csa, rsa,
            o.b.as_ptr(), csb, rsb, 0.0, 1.0, false, false, false, gemm::Parallelism::None,
        )
    }
}

/// Best-of-three GFLOP/s of running `ops` back to back for at least 0.3 s.
fn rate(ops: &mut [Ops], f: fn(&mut Ops)) -> f64 {
    let flop: f64 = ops.iter().map(|o| 2.0 * (o.s.m * o.s.k * o.s.n) as f64).sum();
    ops.iter_mut().for_each(f);
    let mut best = 0.0f64;
    for _ in 0..3 {
        let t = Instant::now();
        let mut sets = 0;
        while t.elapsed().as_secs_f64() < 0.3 {
            ops.iter_mut().for_each(f);
            sets += 1;
        }
        best = best.max(sets as f64 * flop / t.elapsed().as_secs_f64() / 1e9);
    }
    best
}

fn ops(s: Shape) -> Ops {
    let fill = |n: usize, p: usize| (0..n).map(|i| ((i % p) as f32 - 8.0) * 0.01).collect();
    Ops { s, a: fill(s.m * s.k, 17), b: fill(s.k * s.n, 13), c: vec![0.0; s.m * s.n] }
}

fn main() {
    let recipes: [(&str, [&[usize]; 2], usize); 2] = [
        ("paper (tanh, 512 rows per thread)", [&[54, 256, 128, 25], &[54, 256, 128, 1]], 512),
        ("joint-space (ELU, 12288 rows per thread)", [&[48, 512, 256, 128, 12], &[48, 512, 256, 128, 1]], 12288),
    ];
    println!("{:<44} {:>16} {:>10}", "product", "matrixmultiply", "gemm");
    for (name, nets, rows) in recipes {
        println!("{name}");
        let mut all: Vec<Ops> = Vec::new();
        for sizes in nets {
            for s in train_shapes(sizes, rows) {
                let mut one = [ops(s)];
                let (a, b) = (rate(&mut one, run_mm), rate(&mut one, run_gemm));
                let label = format!(
                    "  {}{}×{}{} · {}×{}  (C {}×{})",
                    if s.a_t { "(" } else { "" }, s.m, s.k, if s.a_t { ")ᵀ" } else { "" }, s.k, s.n, s.m, s.n
                );
                println!("{label:<44} {a:>16.1} {b:>10.1}");
                all.push(ops(s));
            }
        }
        let (a, b) = (rate(&mut all, run_mm), rate(&mut all, run_gemm));
        println!("{:<44} {a:>16.1} {b:>10.1}", "  whole set (GFLOP/s)");
    }
}
