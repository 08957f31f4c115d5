//! Adam optimizer on flat parameter vectors and global gradient-norm clipping.

use serde::{Deserialize, Serialize};

/// Adam with bias correction (defaults β1 = 0.9, β2 = 0.999, ε = 1e-8).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Adam {
    /// Learning rate (may be changed between steps, e.g. by the KL schedule).
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator epsilon.
    pub eps: f32,
    m: Vec<f32>,
    v: Vec<f32>,
    t: u64,
}

impl Adam {
    /// New optimizer for `n` parameters with learning rate `lr` and default betas / epsilon.
    pub fn new(n: usize, lr: f32) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// Number of parameters this optimizer tracks.
    pub fn len(&self) -> usize {
        self.m.len()
    }

    /// True when tracking zero parameters.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    /// Number of steps taken so far.
    pub fn step_count(&self) -> u64 {
        self.t
    }

    /// One Adam step: `p -= lr · m̂ / (√v̂ + ε)` with bias-corrected moments.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert_eq!(params.len(), self.m.len(), "params length");
        assert_eq!(grads.len(), self.m.len(), "grads length");
        self.t += 1;
        let t = self.t as i32;
        let bc1 = 1.0 - (self.beta1 as f64).powi(t);
        let bc2 = 1.0 - (self.beta2 as f64).powi(t);
        // p -= lr/bc1 · m / (√v/√bc2 + ε)
        let step = (self.lr as f64 / bc1) as f32;
        let inv_sqrt_bc2 = (1.0 / bc2.sqrt()) as f32;
        crate::kernels::adam_update(
            params,
            grads,
            &mut self.m,
            &mut self.v,
            self.beta1,
            self.beta2,
            self.eps,
            step,
            inv_sqrt_bc2,
        );
    }

    /// First and second moments and the step count (for checkpoints).
    pub fn state(&self) -> (&[f32], &[f32], u64) {
        (&self.m, &self.v, self.t)
    }

    /// Restores moments and step count saved by [`Adam::state`]; lengths must match.
    pub fn set_state(&mut self, m: &[f32], v: &[f32], t: u64) -> Result<(), String> {
        if m.len() != self.m.len() || v.len() != self.v.len() {
            return Err(format!(
                "optimizer state has {} / {} moments, the network has {} parameters",
                m.len(),
                v.len(),
                self.m.len()
            ));
        }
        self.m.copy_from_slice(m);
        self.v.copy_from_slice(v);
        self.t = t;
        Ok(())
    }

    /// Reset moments and step counter.
    pub fn reset(&mut self) {
        self.m.fill(0.0);
        self.v.fill(0.0);
        self.t = 0;
    }
}

/// Global L2 norm over several gradient slices (accumulated in f64).
pub fn global_grad_norm(grads: &[&[f32]]) -> f32 {
    grads
        .iter()
        .flat_map(|g| g.iter())
        .map(|&x| (x as f64) * (x as f64))
        .sum::<f64>()
        .sqrt() as f32
}

/// Scale all gradient slices jointly so their global L2 norm is at most `max_norm`;
/// returns the norm before clipping. Slices with norm ≤ `max_norm` are untouched.
pub fn clip_global_grad_norm(grads: &mut [&mut [f32]], max_norm: f32) -> f32 {
    let norm = grads
        .iter()
        .flat_map(|g| g.iter())
        .map(|&x| (x as f64) * (x as f64))
        .sum::<f64>()
        .sqrt();
    if norm > max_norm as f64 && norm > 0.0 {
        let s = (max_norm as f64 / norm) as f32;
        for g in grads.iter_mut() {
            for x in g.iter_mut() {
                *x *= s;
            }
        }
    }
    norm as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_hand_computed() {
        // t = 1: m = 0.1 g, v = 0.001 g², m̂ = g, v̂ = g² → Δ = -lr · g / (|g| + ε) ≈ -lr·sign(g)
        let mut opt = Adam::new(3, 0.01);
        let mut p = vec![1.0f32, -2.0, 0.5];
        opt.step(&mut p, &[0.5, -3.0, 0.0]);
        assert!((p[0] - (1.0 - 0.01 * 0.5 / (0.5 + 1e-8))).abs() < 1e-7);
        assert!((p[1] - (-2.0 + 0.01 * 3.0 / (3.0 + 1e-8))).abs() < 1e-7);
        assert_eq!(p[2], 0.5);
        // t = 2 with g = 1 on param 0: m = 0.9·0.05 + 0.1 = 0.145, v = 0.999·0.00025 + 0.001
        let mut p0 = [p[0]];
        let mut o1 = opt.clone();
        o1.m.truncate(1);
        o1.v.truncate(1);
        o1.step(&mut p0, &[1.0]);
        let m = 0.9 * 0.05 + 0.1;
        let v = 0.999 * 0.00025 + 0.001;
        let mh = m / (1.0 - 0.81);
        let vh = v / (1.0 - 0.999f64 * 0.999);
        let expect = p[0] as f64 - 0.01 * mh / (vh.sqrt() + 1e-8);
        assert!(
            (p0[0] as f64 - expect).abs() < 1e-6,
            "{} vs {expect}",
            p0[0]
        );
        assert_eq!(o1.step_count(), 2);
    }

    #[test]
    fn clipping_scales_to_exact_norm() {
        let mut a = vec![3.0f32, 0.0];
        let mut b = vec![4.0f32];
        let n = clip_global_grad_norm(&mut [&mut a, &mut b], 0.1);
        assert_eq!(n, 5.0);
        assert!((global_grad_norm(&[&a, &b]) - 0.1).abs() < 1e-7);
        assert!((a[0] - 0.06).abs() < 1e-8 && (b[0] - 0.08).abs() < 1e-8);
        // below the threshold: untouched
        let mut c = vec![0.03f32, 0.04];
        let n = clip_global_grad_norm(&mut [&mut c], 0.1);
        assert!((n - 0.05).abs() < 1e-8);
        assert_eq!(c, vec![0.03, 0.04]);
    }
}
