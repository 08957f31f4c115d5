//! Floating-point work of the PPO update and the machine's sgemm rate on the same matrix
//! shapes, so `locoref bench train` can state how close the update runs to the GEMM peak.

use crate::kernels::gemm;
use std::time::Instant;

/// One matrix product `C[m × n] = op(A)[m × k] · op(B)[k × n]` as [`crate::Mlp`] runs it;
/// `a_t` / `b_t`: the operand is read transposed from its row-major storage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GemmShape {
    /// Rows of C.
    pub m: usize,
    /// Inner dimension.
    pub k: usize,
    /// Columns of C.
    pub n: usize,
    /// A is stored `[k × m]` and read transposed.
    pub a_t: bool,
    /// B is stored `[n × k]` and read transposed.
    pub b_t: bool,
}

impl GemmShape {
    /// Floating-point operations (two per multiply-add).
    pub fn flop(&self) -> f64 {
        2.0 * (self.m * self.k * self.n) as f64
    }
}

/// The products of one forward and one backward pass of an MLP with layer widths `sizes` over
/// `rows` rows, in [`crate::Mlp`]'s order and layouts: per layer `x·W`; then from the output
/// layer down `dW = xᵀ·δ` and, above the input layer, `δ·Wᵀ`.
pub fn mlp_train_gemms(sizes: &[usize], rows: usize) -> Vec<GemmShape> {
    let mut v = Vec::new();
    for w in sizes.windows(2) {
        v.push(GemmShape {
            m: rows,
            k: w[0],
            n: w[1],
            a_t: false,
            b_t: false,
        });
    }
    for (l, w) in sizes.windows(2).enumerate().rev() {
        v.push(GemmShape {
            m: w[0],
            k: rows,
            n: w[1],
            a_t: true,
            b_t: false,
        });
        if l > 0 {
            v.push(GemmShape {
                m: rows,
                k: w[1],
                n: w[0],
                a_t: false,
                b_t: true,
            });
        }
    }
    v
}

/// Floating-point operations of `shapes`.
pub fn flop(shapes: &[GemmShape]) -> f64 {
    shapes.iter().map(GemmShape::flop).sum()
}

/// Floating-point operations of the matrix products of one training row through an MLP of
/// `sizes` (forward and backward).
pub fn mlp_train_flop_per_row(sizes: &[usize]) -> f64 {
    flop(&mlp_train_gemms(sizes, 1))
}

/// Operands for one [`GemmShape`], filled with small deterministic values.
struct Operands {
    shape: GemmShape,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl Operands {
    fn new(shape: GemmShape) -> Self {
        let fill = |n: usize, p: usize| (0..n).map(|i| ((i % p) as f32 - 8.0) * 0.01).collect();
        Operands {
            shape,
            a: fill(shape.m * shape.k, 17),
            b: fill(shape.k * shape.n, 13),
            c: vec![0.0; shape.m * shape.n],
        }
    }

    fn run(&mut self) {
        let GemmShape { m, k, n, a_t, b_t } = self.shape;
        let sa = if a_t { (1, m) } else { (k, 1) };
        let sb = if b_t { (1, k) } else { (n, 1) };
        gemm(m, k, n, &self.a, sa, &self.b, sb, 0.0, &mut self.c);
    }
}

/// The sgemm rate (GFLOP/s, summed over threads) of `shapes`: `threads` threads each run the
/// whole set back to back, concurrently, for at least `min_seconds`; the best of three rounds.
pub fn sgemm_rate(shapes: &[GemmShape], threads: usize, min_seconds: f64) -> f64 {
    let per_set = flop(shapes);
    if per_set == 0.0 {
        return 0.0;
    }
    let one_thread = || {
        let mut ops: Vec<Operands> = shapes.iter().map(|&s| Operands::new(s)).collect();
        ops.iter_mut().for_each(Operands::run); // warm-up
        let mut best = 0.0f64;
        for _ in 0..3 {
            let t = Instant::now();
            let mut sets = 0usize;
            while t.elapsed().as_secs_f64() < min_seconds || sets == 0 {
                ops.iter_mut().for_each(Operands::run);
                sets += 1;
            }
            best = best.max(sets as f64 * per_set / t.elapsed().as_secs_f64());
        }
        best
    };
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads.max(1)).map(|_| s.spawn(one_thread)).collect();
        handles.into_iter().map(|h| h.join().unwrap()).sum::<f64>() / 1e9
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flop_count_of_the_paper_networks() {
        // per row: forward Σ i·o, dW Σ i·o, input gradients of all but the first layer
        let actor = [54usize, 256, 128, 25];
        let fwd = 54 * 256 + 256 * 128 + 128 * 25;
        let back = fwd + 256 * 128 + 128 * 25;
        assert_eq!(mlp_train_flop_per_row(&actor), 2.0 * (fwd + back) as f64);
        let g = mlp_train_gemms(&actor, 512);
        assert_eq!(g.len(), 3 + 3 + 2);
        assert_eq!(flop(&g), 512.0 * mlp_train_flop_per_row(&actor));
    }

    #[test]
    fn sgemm_rate_is_positive_and_finite() {
        let r = sgemm_rate(&mlp_train_gemms(&[16, 32, 4], 64), 1, 0.01);
        assert!(r.is_finite() && r > 0.0, "{r}");
    }
}
