//! The update's hot loops: the matrix product, the fused bias + activation pass, the
//! activation derivative, bias-gradient column sums, the vectorized `expm1` of ELU, and the
//! Adam step.
//!
//! Each elementwise kernel is compiled twice — for the baseline target and for AVX2 + FMA —
//! and picks one at run time ([`multiversion!`]). Both versions run the same IEEE operations
//! in the same order (Rust never contracts `a * b + c` into a fused multiply-add), so the
//! results are bit-identical on every machine; only the vector width differs.

use crate::activation::{fast_tanh, Activation};

/// Defines `fn $name(..)` whose body is compiled for the baseline target and, on x86-64,
/// again with AVX2 + FMA enabled; the AVX2 copy runs when the CPU has both features.
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) {
                    body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the running CPU supports AVX2 and FMA (checked just above).
                    return unsafe { avx2($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

/// `C = A·B + beta·C` (row-major C `[m × n]`) for A `[m × k]` and B `[k × n]` given by their
/// (row, column) strides, via `matrixmultiply`'s runtime-dispatched sgemm.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    (rsa, csa): (usize, usize),
    b: &[f32],
    (rsb, csb): (usize, usize),
    beta: f32,
    c: &mut [f32],
) {
    assert!(m == 0 || k == 0 || a.len() > (m - 1) * rsa + (k - 1) * csa);
    assert!(k == 0 || n == 0 || b.len() > (k - 1) * rsb + (n - 1) * csb);
    assert!(c.len() >= m * n);
    // SAFETY: the largest index touched in A, B and C is asserted in bounds above for the given
    // strides; C is a distinct exclusive borrow, so it does not alias A or B.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// `e^x − 1` for `x ≤ 0` without a library call, so a loop over it vectorizes: Cody–Waite
/// reduction `x = n·ln2 + r`, |r| ≤ ln2/2, a degree-7 Taylor polynomial of `e^r − 1`, and
/// `2^n·(e^r − 1) + (2^n − 1)`. Absolute error below 1.2e-7 on (−∞, 0] and relative error below
/// 3e-7 for |x| ≤ ln2/2 (tests); inputs below −87 give −1.
#[inline(always)]
pub fn expm1_nonpositive(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 355.0 / 512.0; // few bits: n·LN2_HI is exact for the n that occur
    const LN2_LO: f32 = -2.121_944_4e-4; // ln 2 − LN2_HI
    const ROUND: f32 = 12_582_912.0; // 1.5·2²³: adding it rounds to an integer in the low bits
    let x = x.clamp(-87.0, 0.0);
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // e^r − 1 = r + r²·(1/2 + r·(1/6 + r·(1/24 + r·(1/120 + r·(1/720 + r/5040)))))
    let mut p = 1.0 / 5040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    let em1 = r + (r * r) * p;
    // t's low mantissa bits hold n; 2ⁿ has the biased exponent n + 127
    let ni = (t.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let s = f32::from_bits(((ni + 127) << 23) as u32);
    s * em1 + (s - 1.0)
}

/// ELU (α = 1) of one value: `x` above zero, [`expm1_nonpositive`] otherwise.
#[inline(always)]
pub fn elu(x: f32) -> f32 {
    let e = expm1_nonpositive(x);
    if x > 0.0 {
        x
    } else {
        e
    }
}

multiversion! {
    /// Adds `bias` to every `bias.len()`-wide row of `y`, then applies `act` (none: linear).
    pub fn bias_activation(y: &mut [f32], bias: &[f32], act: Option<Activation>) {
        let o = bias.len();
        match act {
            None => {
                for row in y.chunks_exact_mut(o) {
                    for (v, &b) in row.iter_mut().zip(bias) {
                        *v += b;
                    }
                }
            }
            Some(Activation::Tanh) => {
                for row in y.chunks_exact_mut(o) {
                    for (v, &b) in row.iter_mut().zip(bias) {
                        *v = fast_tanh(*v + b);
                    }
                }
            }
            Some(Activation::Elu) => {
                for row in y.chunks_exact_mut(o) {
                    for (v, &b) in row.iter_mut().zip(bias) {
                        *v = elu(*v + b);
                    }
                }
            }
        }
    }
}

multiversion! {
    /// Applies `act` in place to every element.
    pub fn activation_inplace(xs: &mut [f32], act: Activation) {
        match act {
            Activation::Tanh => xs.iter_mut().for_each(|x| *x = fast_tanh(*x)),
            Activation::Elu => xs.iter_mut().for_each(|x| *x = elu(*x)),
        }
    }
}

multiversion! {
    /// `g ⊙= σ'(y)`, the derivative taken from the activation's output `y` (backpropagation
    /// through a hidden layer).
    pub fn mul_activation_derivative(g: &mut [f32], y: &[f32], act: Activation) {
        match act {
            Activation::Tanh => {
                for (g, &y) in g.iter_mut().zip(y) {
                    *g *= 1.0 - y * y;
                }
            }
            Activation::Elu => {
                for (g, &y) in g.iter_mut().zip(y) {
                    *g *= if y > 0.0 { 1.0 } else { y + 1.0 };
                }
            }
        }
    }
}

multiversion! {
    /// `out[j] = Σ_rows d[row, j]` for the `out.len()`-wide rows of `d`, summed top to bottom
    /// (the bias gradient).
    pub fn column_sums(d: &[f32], out: &mut [f32]) {
        out.fill(0.0);
        for row in d.chunks_exact(out.len()) {
            for (g, &v) in out.iter_mut().zip(row) {
                *g += v;
            }
        }
    }
}

multiversion! {
    /// Elementwise `acc += x`.
    pub fn add_assign(acc: &mut [f32], x: &[f32]) {
        for (a, &v) in acc.iter_mut().zip(x) {
            *a += v;
        }
    }
}

multiversion! {
    /// The elementwise Adam update with bias-corrected `step` and `inv_sqrt_bc2`:
    /// `m = β1·m + (1−β1)·g`, `v = β2·v + (1−β2)·g²`, `p −= step·m / (√v·inv_sqrt_bc2 + ε)`.
    #[allow(clippy::too_many_arguments)]
    pub fn adam_update(
        p: &mut [f32],
        g: &[f32],
        m: &mut [f32],
        v: &mut [f32],
        b1: f32,
        b2: f32,
        eps: f32,
        step: f32,
        inv_sqrt_bc2: f32,
    ) {
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step * *m / (v.sqrt() * inv_sqrt_bc2 + eps);
        }
    }
}

impl Activation {
    /// Applies the nonlinearity in place (vectorized; AVX2 where the CPU has it).
    #[inline]
    pub fn apply(self, xs: &mut [f32]) {
        activation_inplace(xs, self);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expm1_abs_error_below_1_2e7_and_relative_near_zero() {
        let n = 4_000_001;
        let (mut max_abs, mut max_rel) = (0.0f64, 0.0f64);
        for k in 0..n {
            let x = -100.0 * (k as f64) / ((n - 1) as f64);
            let xf = x as f32;
            let exact = (xf as f64).exp_m1();
            let got = expm1_nonpositive(xf) as f64;
            max_abs = max_abs.max((got - exact).abs());
            if xf != 0.0 && (xf as f64) > -std::f64::consts::LN_2 / 2.0 {
                max_rel = max_rel.max(((got - exact) / exact).abs());
            }
        }
        // a fine grid near zero, where a plain exp(x) − 1 would lose all relative accuracy
        for k in 1..200_000 {
            let xf = -(k as f32) * 1e-6;
            let exact = (xf as f64).exp_m1();
            let got = expm1_nonpositive(xf) as f64;
            max_rel = max_rel.max(((got - exact) / exact).abs());
        }
        assert!(max_abs < 1.2e-7, "max abs error {max_abs:e}");
        assert!(max_rel < 3e-7, "max relative error near 0 {max_rel:e}");
        assert_eq!(expm1_nonpositive(0.0), 0.0);
        assert_eq!(expm1_nonpositive(-1e30), -1.0);
        assert_eq!(expm1_nonpositive(f32::NEG_INFINITY), -1.0);
    }

    #[test]
    fn elu_is_identity_above_zero_and_continuous_at_it() {
        for x in [1e-30f32, 0.5, 3.0, 1e6] {
            assert_eq!(elu(x), x);
        }
        assert_eq!(elu(0.0), 0.0);
        assert!((elu(-1e-7) - -1e-7).abs() < 1e-13);
    }

    /// The dispatched kernels equal plain scalar loops bit for bit (whichever version ran).
    #[test]
    fn kernels_match_scalar_loops_exactly() {
        let xs: Vec<f32> = (0..1003)
            .map(|k| ((k * 37 % 101) as f32 - 50.0) * 0.09)
            .collect();
        let bias: Vec<f32> = (0..17).map(|k| (k as f32 - 8.0) * 0.03).collect();
        let rows = 59;
        let y0: Vec<f32> = xs[..rows * 17].to_vec();
        for act in [None, Some(Activation::Tanh), Some(Activation::Elu)] {
            let mut y = y0.clone();
            bias_activation(&mut y, &bias, act);
            for (k, (&got, &x)) in y.iter().zip(&y0).enumerate() {
                let s = x + bias[k % 17];
                let want = match act {
                    None => s,
                    Some(Activation::Tanh) => fast_tanh(s),
                    Some(Activation::Elu) => elu(s),
                };
                assert_eq!(got.to_bits(), want.to_bits(), "{act:?} at {k}");
            }
        }
        for act in [Activation::Tanh, Activation::Elu] {
            let mut a = xs.clone();
            activation_inplace(&mut a, act);
            let mut g = xs.clone();
            mul_activation_derivative(&mut g, &a, act);
            for k in 0..xs.len() {
                let d = match act {
                    Activation::Tanh => 1.0 - a[k] * a[k],
                    Activation::Elu if a[k] > 0.0 => 1.0,
                    Activation::Elu => a[k] + 1.0,
                };
                assert_eq!(g[k].to_bits(), (xs[k] * d).to_bits());
            }
        }
        let mut sums = vec![0.0; 17];
        column_sums(&y0, &mut sums);
        for (j, &s) in sums.iter().enumerate() {
            let mut want = 0.0f32;
            for r in 0..rows {
                want += y0[r * 17 + j];
            }
            assert_eq!(s.to_bits(), want.to_bits());
        }
    }
}
