//! Dense f32 MLP with tanh (or ELU) hidden layers and a linear output layer.
//!
//! Parameter layout (flat): for each layer `l` with `n_in → n_out`, the weight
//! matrix `W_l` as row-major `[n_in × n_out]` (so `y = x·W + b`), followed by the
//! bias `b_l` of length `n_out`. Gradients use the same layout.

pub use crate::activation::{fast_tanh, Activation};
use crate::kernels::{self, gemm};
use crate::Network;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Apply [`fast_tanh`] in place to a slice (vectorized; AVX2 where the CPU has it).
pub fn fast_tanh_slice(xs: &mut [f32]) {
    kernels::activation_inplace(xs, Activation::Tanh);
}

/// Dense MLP `sizes[0] → … → sizes[L]`, tanh (or ELU) on hidden layers, linear output,
/// with all workspaces preallocated for `max_batch` rows.
#[derive(Clone, Debug)]
pub struct Mlp {
    sizes: Vec<usize>,
    activation: Activation,
    max_batch: usize,
    params: Vec<f32>,
    grads: Vec<f32>,
    /// Offsets of each layer's weights in `params`.
    w_off: Vec<usize>,
    /// `acts[0]` = input copy, `acts[l+1]` = output of layer `l` (post-activation).
    acts: Vec<Vec<f32>>,
    delta_a: Vec<f32>,
    delta_b: Vec<f32>,
    batch: usize,
}

impl Mlp {
    /// Build an MLP with layer widths `sizes` (input, hidden…, output), preallocated for
    /// `max_batch` rows; weights and biases ~ U(-1/√n_in, 1/√n_in) from a ChaCha8 `seed`.
    pub fn new(sizes: &[usize], max_batch: usize, seed: u64) -> Self {
        assert!(sizes.len() >= 2, "need at least input and output sizes");
        assert!(sizes.iter().all(|&s| s > 0) && max_batch > 0);
        let mut w_off = Vec::with_capacity(sizes.len() - 1);
        let mut n = 0;
        for w in sizes.windows(2) {
            w_off.push(n);
            n += w[0] * w[1] + w[1];
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut params = vec![0.0f32; n];
        for (l, w) in sizes.windows(2).enumerate() {
            let bound = 1.0 / (w[0] as f32).sqrt();
            let len = w[0] * w[1] + w[1];
            for p in &mut params[w_off[l]..w_off[l] + len] {
                *p = rng.random_range(-bound..bound);
            }
        }
        let max_w = *sizes.iter().max().unwrap();
        Mlp {
            sizes: sizes.to_vec(),
            activation: Activation::Tanh,
            max_batch,
            grads: vec![0.0; n],
            params,
            w_off,
            acts: sizes.iter().map(|&s| vec![0.0; s * max_batch]).collect(),
            delta_a: vec![0.0; max_w * max_batch],
            delta_b: vec![0.0; max_w * max_batch],
            batch: 0,
        }
    }

    /// The same network with hidden nonlinearity `activation` (parameters unchanged).
    pub fn with_activation(mut self, activation: Activation) -> Self {
        self.activation = activation;
        self
    }

    /// The hidden layers' nonlinearity.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// Layer widths (input, hidden…, output).
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Total number of scalar parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    /// Multiply the output layer's weights and bias by `scale` (e.g. 0.01 for a policy head).
    pub fn scale_output_layer(&mut self, scale: f32) {
        let l = self.sizes.len() - 2;
        for p in &mut self.params[self.w_off[l]..] {
            *p *= scale;
        }
    }

    /// Orthogonal initialization (Saxe et al.; SB3's `init_weights`): each layer's weight matrix
    /// is a random orthogonal matrix (orthonormal columns when `n_in ≥ n_out`, rows otherwise)
    /// times `gains[l]`, and the biases are zero. Drawn from a ChaCha8 `seed`.
    pub fn init_orthogonal(&mut self, gains: &[f32], seed: u64) {
        assert_eq!(gains.len(), self.sizes.len() - 1, "one gain per layer");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for (l, &gain) in gains.iter().enumerate() {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (rows, cols) = (i.max(o), i.min(o));
            let q = random_orthonormal_columns(rows, cols, &mut rng);
            let (wr, br) = self.layer_ranges(l);
            let w = &mut self.params[wr];
            for r in 0..i {
                for c in 0..o {
                    // W is [n_in × n_out]; q is [rows × cols] with orthonormal columns
                    let v = if i >= o {
                        q[r * cols + c]
                    } else {
                        q[c * cols + r]
                    };
                    w[r * o + c] = (v * gain as f64) as f32;
                }
            }
            self.params[br].fill(0.0);
        }
    }

    fn layer_ranges(&self, l: usize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (i, o) = (self.sizes[l], self.sizes[l + 1]);
        let w0 = self.w_off[l];
        (w0..w0 + i * o, w0 + i * o..w0 + i * o + o)
    }
}

/// A `[rows × cols]` (rows ≥ cols) matrix with orthonormal columns: Gaussian entries
/// orthonormalized by modified Gram–Schmidt (two passes, for f64-level orthogonality); the
/// implied R has a positive diagonal, so the result is Haar-distributed.
fn random_orthonormal_columns(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    debug_assert!(rows >= cols);
    let mut a = vec![0.0f64; rows * cols];
    for x in a.iter_mut() {
        // Box–Muller standard normal
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random::<f64>();
        *x = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
    }
    for c in 0..cols {
        for _pass in 0..2 {
            for p in 0..c {
                let dot: f64 = (0..rows).map(|r| a[r * cols + c] * a[r * cols + p]).sum();
                for r in 0..rows {
                    a[r * cols + c] -= dot * a[r * cols + p];
                }
            }
            let norm = (0..rows)
                .map(|r| a[r * cols + c].powi(2))
                .sum::<f64>()
                .sqrt();
            for r in 0..rows {
                a[r * cols + c] /= norm;
            }
        }
    }
    a
}

impl Mlp {
    /// The output for one input row with a matrix–vector product per layer instead of the
    /// GEMM: no allocation (the GEMM allocates its packing buffers), for a controller's 100 Hz
    /// step; equal to `forward(input, 1)` up to f32 rounding of the summation order.
    pub fn forward_one(&mut self, input: &[f32]) -> &[f32] {
        assert_eq!(input.len(), self.sizes[0], "input length");
        self.batch = 1;
        self.acts[0][..input.len()].copy_from_slice(input);
        let n_layers = self.sizes.len() - 1;
        for l in 0..n_layers {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (wr, br) = self.layer_ranges(l);
            let (prev, rest) = self.acts.split_at_mut(l + 1);
            let x = &prev[l][..i];
            let y = &mut rest[0][..o];
            y.fill(0.0);
            let w = &self.params[wr];
            // y = Σ_k x_k · W[k, :]  (W row-major [i × o])
            for (k, &xk) in x.iter().enumerate() {
                for (yj, &wkj) in y.iter_mut().zip(&w[k * o..(k + 1) * o]) {
                    *yj += xk * wkj;
                }
            }
            let act = (l + 1 < n_layers).then_some(self.activation);
            kernels::bias_activation(y, &self.params[br], act);
        }
        &self.acts[n_layers][..self.sizes[n_layers]]
    }
}

impl Network for Mlp {
    fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    fn output_dim(&self) -> usize {
        *self.sizes.last().unwrap()
    }

    fn max_batch(&self) -> usize {
        self.max_batch
    }

    fn forward(&mut self, input: &[f32], batch: usize) -> &[f32] {
        assert!(batch <= self.max_batch, "batch {batch} > max_batch");
        assert_eq!(input.len(), batch * self.sizes[0], "input length");
        self.batch = batch;
        self.acts[0][..input.len()].copy_from_slice(input);
        let n_layers = self.sizes.len() - 1;
        for l in 0..n_layers {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (wr, br) = self.layer_ranges(l);
            let (prev, rest) = self.acts.split_at_mut(l + 1);
            let x = &prev[l][..batch * i];
            let y = &mut rest[0][..batch * o];
            // y = act(x·W + b): the product, then one fused pass for bias and nonlinearity
            gemm(batch, i, o, x, (i, 1), &self.params[wr], (o, 1), 0.0, y);
            let act = (l + 1 < n_layers).then_some(self.activation);
            kernels::bias_activation(y, &self.params[br], act);
        }
        &self.acts[n_layers][..batch * self.sizes[n_layers]]
    }

    fn backward(&mut self, grad_out: &[f32]) {
        let batch = self.batch;
        let n_layers = self.sizes.len() - 1;
        assert_eq!(
            grad_out.len(),
            batch * self.sizes[n_layers],
            "grad_out length"
        );
        let mut cur = std::mem::take(&mut self.delta_a);
        let mut nxt = std::mem::take(&mut self.delta_b);
        cur[..grad_out.len()].copy_from_slice(grad_out);
        for l in (0..n_layers).rev() {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (wr, br) = self.layer_ranges(l);
            let x = &self.acts[l][..batch * i];
            let d = &cur[..batch * o];
            // dW = xᵀ · δ   ([i × B] · [B × o])
            gemm(
                i,
                batch,
                o,
                x,
                (1, i),
                d,
                (o, 1),
                0.0,
                &mut self.grads[wr.clone()],
            );
            // db = Σ_rows δ
            kernels::column_sums(d, &mut self.grads[br]);
            if l > 0 {
                // δ_prev = (δ · Wᵀ) ⊙ σ'(a)
                let dp = &mut nxt[..batch * i];
                gemm(batch, o, i, d, (o, 1), &self.params[wr], (1, o), 0.0, dp);
                kernels::mul_activation_derivative(dp, x, self.activation);
                std::mem::swap(&mut cur, &mut nxt);
            }
        }
        self.delta_a = cur;
        self.delta_b = nxt;
    }

    fn params(&self) -> &[f32] {
        &self.params
    }

    fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    fn grads(&self) -> &[f32] {
        &self.grads
    }

    fn grads_mut(&mut self) -> &mut [f32] {
        &mut self.grads
    }

    fn params_and_grads_mut(&mut self) -> (&mut [f32], &mut [f32]) {
        (&mut self.params, &mut self.grads)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthogonal_init_gives_scaled_orthonormal_weights_and_zero_biases() {
        // 54 → 256 (wide: orthonormal rows), 256 → 128 and 128 → 25 (narrow: columns)
        let sizes = [54usize, 256, 128, 25];
        let gains = [std::f32::consts::SQRT_2, std::f32::consts::SQRT_2, 0.01];
        let mut m = Mlp::new(&sizes, 1, 0);
        m.init_orthogonal(&gains, 42);
        for l in 0..3 {
            let (i, o) = (sizes[l], sizes[l + 1]);
            let (wr, br) = m.layer_ranges(l);
            let w = &m.params[wr];
            assert!(m.params[br].iter().all(|&b| b == 0.0));
            let g2 = (gains[l] as f64).powi(2);
            // Gram matrix over the smaller dimension must be g²·I
            let (k, n) = (i.min(o), i.max(o));
            for a in 0..k {
                for b in 0..k {
                    let dot: f64 = (0..n)
                        .map(|x| {
                            let (pa, pb) = if i >= o {
                                (w[x * o + a], w[x * o + b])
                            } else {
                                (w[a * o + x], w[b * o + x])
                            };
                            pa as f64 * pb as f64
                        })
                        .sum();
                    let want = if a == b { g2 } else { 0.0 };
                    assert!(
                        (dot - want).abs() < 1e-5 * g2.max(1.0),
                        "layer {l} ({a},{b}) {dot}"
                    );
                }
            }
        }
        let mut again = Mlp::new(&sizes, 1, 0);
        again.init_orthogonal(&gains, 42);
        assert_eq!(again.params, m.params, "deterministic for a seed");
        again.init_orthogonal(&gains, 43);
        assert_ne!(again.params, m.params);
    }

    #[test]
    fn fast_tanh_max_abs_error_below_5e7_on_minus10_10() {
        let n = 2_000_001;
        let mut max_err = 0.0f64;
        for k in 0..n {
            let x = -10.0 + 20.0 * (k as f64) / ((n - 1) as f64);
            let xf = x as f32;
            let err = (fast_tanh(xf) as f64 - (xf as f64).tanh()).abs();
            max_err = max_err.max(err);
        }
        assert!(max_err < 5e-7, "max abs error {max_err:e}");
        // also odd-symmetric, bounded, exact at 0
        assert_eq!(fast_tanh(0.0), 0.0);
        assert_eq!(fast_tanh(3.0), -fast_tanh(-3.0));
        assert!(fast_tanh(1e30).abs() <= 1.0 && fast_tanh(-1e30) >= -1.0);
    }

    #[test]
    fn fast_tanh_slice_matches_scalar() {
        let mut xs: Vec<f32> = (0..37).map(|k| k as f32 * 0.3 - 5.0).collect();
        let expect: Vec<f32> = xs.iter().map(|&x| fast_tanh(x)).collect();
        fast_tanh_slice(&mut xs);
        assert_eq!(xs, expect);
    }

    /// f64 reference forward of the same network, for `loss = Σ w_k · y_k`.
    fn ref_loss(mlp: &Mlp, params: &[f64], input: &[f64], batch: usize, w: &[f64]) -> f64 {
        let mut x = input.to_vec();
        let n_layers = mlp.sizes.len() - 1;
        for l in 0..n_layers {
            let (i, o) = (mlp.sizes[l], mlp.sizes[l + 1]);
            let (wr, br) = mlp.layer_ranges(l);
            let wm = &params[wr];
            let b = &params[br];
            let mut y = vec![0.0; batch * o];
            for r in 0..batch {
                for c in 0..o {
                    let mut s = b[c];
                    for k in 0..i {
                        s += x[r * i + k] * wm[k * o + c];
                    }
                    y[r * o + c] = if l + 1 >= n_layers {
                        s
                    } else {
                        match mlp.activation {
                            Activation::Tanh => s.tanh(),
                            Activation::Elu if s > 0.0 => s,
                            Activation::Elu => s.exp_m1(),
                        }
                    };
                }
            }
            x = y;
        }
        x.iter().zip(w).map(|(a, b)| a * b).sum()
    }

    #[test]
    fn forward_one_equals_the_batched_forward_to_rounding() {
        for act in [Activation::Tanh, Activation::Elu] {
            let mut mlp = Mlp::new(&[54, 64, 32, 25], 4, 3).with_activation(act);
            let input: Vec<f32> = (0..54)
                .map(|k| ((k * 13 % 17) as f32 - 8.0) * 0.2)
                .collect();
            let batched = mlp.forward(&input, 1).to_vec();
            let one = mlp.forward_one(&input).to_vec();
            for (a, b) in batched.iter().zip(&one) {
                assert!(
                    (a - b).abs() <= 1e-5 * (1.0 + a.abs()),
                    "{act:?}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn forward_matches_f64_reference() {
        for act in [Activation::Tanh, Activation::Elu] {
            forward_matches_f64_reference_with(act);
        }
    }

    fn forward_matches_f64_reference_with(act: Activation) {
        let mut mlp = Mlp::new(&[5, 8, 6, 3], 4, 1).with_activation(act);
        let batch = 3;
        let input: Vec<f32> = (0..batch * 5)
            .map(|k| ((k * 7 % 11) as f32 - 5.0) * 0.3)
            .collect();
        let out = mlp.forward(&input, batch).to_vec();
        let p64: Vec<f64> = mlp.params().iter().map(|&v| v as f64).collect();
        let in64: Vec<f64> = input.iter().map(|&v| v as f64).collect();
        for k in 0..out.len() {
            let mut w = vec![0.0; out.len()];
            w[k] = 1.0;
            let r = ref_loss(&mlp, &p64, &in64, batch, &w);
            assert!(
                (out[k] as f64 - r).abs() < 1e-5,
                "{act:?}: out[{k}] {} vs {r}",
                out[k]
            );
        }
    }

    #[test]
    fn backward_matches_central_finite_differences() {
        for act in [Activation::Tanh, Activation::Elu] {
            backward_matches_central_finite_differences_with(act);
        }
    }

    fn backward_matches_central_finite_differences_with(act: Activation) {
        let sizes = [6, 9, 7, 4];
        let mut mlp = Mlp::new(&sizes, 8, 42).with_activation(act);
        let batch = 5;
        let input: Vec<f32> = (0..batch * 6)
            .map(|k| ((k * 13 % 17) as f32 - 8.0) * 0.2)
            .collect();
        let w: Vec<f32> = (0..batch * 4)
            .map(|k| ((k * 5 % 7) as f32 - 3.0) * 0.5)
            .collect();
        mlp.forward(&input, batch);
        mlp.backward(&w);
        let g = mlp.grads().to_vec();
        let p64: Vec<f64> = mlp.params().iter().map(|&v| v as f64).collect();
        let in64: Vec<f64> = input.iter().map(|&v| v as f64).collect();
        let w64: Vec<f64> = w.iter().map(|&v| v as f64).collect();
        let h = 1e-6;
        let mut max_rel = 0.0f64;
        for k in 0..p64.len() {
            let mut pp = p64.clone();
            pp[k] += h;
            let lp = ref_loss(&mlp, &pp, &in64, batch, &w64);
            pp[k] -= 2.0 * h;
            let lm = ref_loss(&mlp, &pp, &in64, batch, &w64);
            let fd = (lp - lm) / (2.0 * h);
            let err = (g[k] as f64 - fd).abs() / (1.0 + fd.abs());
            max_rel = max_rel.max(err);
        }
        assert!(max_rel < 1e-4, "{act:?}: max gradient error {max_rel:e}");
    }

    /// Gradients of the previous implementation (libm `expm1f` for ELU, bias added before the
    /// product) in f32 scalar loops, on fixed data: the network's agree within 1e-5 relative
    /// (norm-wise: the largest difference over the largest gradient).
    #[test]
    fn gradients_match_the_previous_implementation_within_1e5() {
        for act in [Activation::Tanh, Activation::Elu] {
            let sizes = [9usize, 24, 16, 5];
            let batch = 13;
            let mut mlp = Mlp::new(&sizes, batch, 5).with_activation(act);
            let x: Vec<f32> = (0..batch * 9)
                .map(|k| ((k * 19 % 23) as f32 - 11.0) * 0.25)
                .collect();
            let w: Vec<f32> = (0..batch * 5)
                .map(|k| ((k * 7 % 9) as f32 - 4.0) * 0.3)
                .collect();
            let y = mlp.forward(&x, batch).to_vec();
            mlp.backward(&w);
            // the previous implementation, written out
            let p = mlp.params().to_vec();
            let n_layers = sizes.len() - 1;
            let mut acts = vec![x.clone()];
            for l in 0..n_layers {
                let (i, o) = (sizes[l], sizes[l + 1]);
                let (wr, br) = mlp.layer_ranges(l);
                let mut out = vec![0.0f32; batch * o];
                for r in 0..batch {
                    for c in 0..o {
                        let mut s = p[br.start + c];
                        for k in 0..i {
                            s += acts[l][r * i + k] * p[wr.start + k * o + c];
                        }
                        out[r * o + c] = match act {
                            _ if l + 1 == n_layers => s,
                            Activation::Tanh => fast_tanh(s),
                            Activation::Elu if s > 0.0 => s,
                            Activation::Elu => s.exp_m1(),
                        };
                    }
                }
                acts.push(out);
            }
            let mut g = vec![0.0f32; p.len()];
            let mut delta = w.clone();
            for l in (0..n_layers).rev() {
                let (i, o) = (sizes[l], sizes[l + 1]);
                let (wr, br) = mlp.layer_ranges(l);
                for r in 0..batch {
                    for c in 0..o {
                        let d = delta[r * o + c];
                        g[br.start + c] += d;
                        for k in 0..i {
                            g[wr.start + k * o + c] += acts[l][r * i + k] * d;
                        }
                    }
                }
                let mut prev = vec![0.0f32; batch * i];
                for r in 0..batch {
                    for k in 0..i {
                        let s: f32 = (0..o)
                            .map(|c| delta[r * o + c] * p[wr.start + k * o + c])
                            .sum();
                        prev[r * i + k] = s * act.derivative_from_output(acts[l][r * i + k]);
                    }
                }
                delta = prev;
            }
            // norm-wise relative error: max |a − b| over max |b|
            let rel = |a: &[f32], b: &[f32]| {
                let d = a
                    .iter()
                    .zip(b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f32::max);
                d / b.iter().map(|y| y.abs()).fold(0.0, f32::max)
            };
            let out_err = rel(&y, &acts[n_layers]);
            let grad_err = rel(mlp.grads(), &g);
            assert!(out_err <= 1e-5, "{act:?}: outputs {out_err:e}");
            assert!(grad_err <= 1e-5, "{act:?}: gradients {grad_err:e}");
        }
    }

    #[test]
    fn elu_values_and_derivative() {
        let mut xs = [-2.0f32, -0.5, 0.0, 0.7, 3.0];
        Activation::Elu.apply(&mut xs);
        let want = [(-2.0f32).exp() - 1.0, (-0.5f32).exp() - 1.0, 0.0, 0.7, 3.0];
        for (a, b) in xs.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        // derivative through the output: e^x for x <= 0, 1 above
        assert!((Activation::Elu.derivative_from_output(xs[0]) - (-2.0f32).exp()).abs() < 1e-6);
        assert_eq!(Activation::Elu.derivative_from_output(xs[3]), 1.0);
    }

    #[test]
    fn backward_overwrites_and_smaller_batch_works() {
        let mut mlp = Mlp::new(&[3, 4, 2], 6, 7);
        let input = vec![0.1f32; 6 * 3];
        mlp.forward(&input, 6);
        mlp.backward(&[1.0; 12]);
        let g6 = mlp.grads().to_vec();
        mlp.forward(&input[..9], 3);
        mlp.backward(&[1.0; 6]);
        mlp.forward(&input[..9], 3);
        mlp.backward(&[1.0; 6]);
        for (a, b) in mlp.grads().iter().zip(&g6) {
            assert!((2.0 * a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn param_count_and_output_scaling() {
        let mut mlp = Mlp::new(&[54, 256, 128, 25], 1024, 0);
        assert_eq!(
            mlp.num_params(),
            54 * 256 + 256 + 256 * 128 + 128 + 128 * 25 + 25
        );
        let before = mlp.params()[mlp.num_params() - 1];
        mlp.scale_output_layer(0.01);
        assert_eq!(mlp.params()[mlp.num_params() - 1], before * 0.01);
    }
}

#[cfg(test)]
mod timing {
    use super::*;
    use std::time::Instant;

    /// Prints the tanh error and speed and the recipe actor's forward/backward time.
    /// Run with `cargo test -p locoref-rl timing -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn print_tanh_and_mlp_timings() {
        let mut max_err = 0.0f64;
        let mut arg = 0.0f32;
        for k in 0..=20_000_000u32 {
            let x = -10.0 + 20.0 * (k as f64) / 20_000_000.0;
            let xf = x as f32;
            let e = (fast_tanh(xf) as f64 - (xf as f64).tanh()).abs();
            if e > max_err {
                max_err = e;
                arg = xf;
            }
        }
        println!("fast_tanh max abs err on [-10,10]: {max_err:e} at x = {arg}");
        let n = 1024 * 256;
        let base: Vec<f32> = (0..n).map(|k| (k % 977) as f32 * 0.01 - 4.9).collect();
        let mut buf = base.clone();
        let reps = 200;
        let t = Instant::now();
        for _ in 0..reps {
            buf.copy_from_slice(&base);
            fast_tanh_slice(&mut buf);
        }
        let fast = t.elapsed().as_secs_f64() / reps as f64;
        let t = Instant::now();
        for _ in 0..reps {
            buf.copy_from_slice(&base);
            for x in buf.iter_mut() {
                *x = x.tanh();
            }
        }
        let std = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "tanh over 1024x256: fast {:.3} ms, f32::tanh {:.3} ms",
            fast * 1e3,
            std * 1e3
        );
        let mut net = Mlp::new(&[54, 256, 128, 25], 1024, 0);
        let x: Vec<f32> = (0..1024 * 54)
            .map(|k| (k % 13) as f32 * 0.1 - 0.6)
            .collect();
        let g = vec![1e-3f32; 1024 * 25];
        net.forward(&x, 1024);
        net.backward(&g);
        let reps = 50;
        let t = Instant::now();
        for _ in 0..reps {
            net.forward(&x, 1024);
        }
        let f = t.elapsed().as_secs_f64() / reps as f64;
        let t = Instant::now();
        for _ in 0..reps {
            net.forward(&x, 1024);
            net.backward(&g);
        }
        let fb = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "actor 54-256-128-25 batch 1024: forward {:.3} ms, forward+backward {:.3} ms",
            f * 1e3,
            fb * 1e3
        );
    }
}
