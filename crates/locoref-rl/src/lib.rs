//! PPO building blocks for locoref: a small dense f32 MLP over `matrixmultiply`,
//! Adam with global gradient-norm clipping, GAE / Gaussian-policy / PPO loss math,
//! and running observation normalization.
//!
//! The PPO math never touches a concrete network: it works on network *outputs*
//! and produces gradients w.r.t. those outputs, which are then fed to
//! [`Network::backward`]. A GPU backend only needs to implement [`Network`].

#![warn(missing_docs)]

pub mod activation;
pub mod adam;
pub mod checkpoint;
pub mod config;
pub mod kernels;
pub mod mlp;
pub mod normalize;
pub mod onnx;
pub mod perf;
pub mod policy;
pub mod ppo;
pub mod run;
pub mod train;

pub use adam::{clip_global_grad_norm, global_grad_norm, Adam};
pub use checkpoint::{Checkpoint, CheckpointError};
pub use config::{LocorefConfig, TrainConfig};
pub use mlp::{fast_tanh, fast_tanh_slice, Activation, Mlp};
pub use normalize::RunningMeanStd;
pub use policy::Policy;
pub use train::{IterationStats, Trainer, UpdateProfile};

/// Narrow interface a policy / value network backend must provide to PPO.
///
/// Contract: `forward` caches what `backward` needs; `backward` uses the most
/// recent `forward` batch and **overwrites** the gradient buffer (no
/// accumulation). Parameters and gradients are flat `f32` slices of equal length.
pub trait Network {
    /// Number of input features per row.
    fn input_dim(&self) -> usize;
    /// Number of output features per row.
    fn output_dim(&self) -> usize;
    /// Largest batch accepted by `forward`.
    fn max_batch(&self) -> usize;
    /// Forward a row-major `[batch × input_dim]` buffer; returns `[batch × output_dim]`.
    fn forward(&mut self, input: &[f32], batch: usize) -> &[f32];
    /// Backpropagate a row-major `[batch × output_dim]` gradient of the loss w.r.t. the
    /// outputs of the last `forward`, overwriting the parameter gradients.
    fn backward(&mut self, grad_out: &[f32]);
    /// Flat parameter vector.
    fn params(&self) -> &[f32];
    /// Mutable flat parameter vector.
    fn params_mut(&mut self) -> &mut [f32];
    /// Flat gradient vector (same layout as `params`).
    fn grads(&self) -> &[f32];
    /// Mutable flat gradient vector (for clipping).
    fn grads_mut(&mut self) -> &mut [f32];
    /// Simultaneous mutable access to parameters and gradients (for optimizer steps).
    fn params_and_grads_mut(&mut self) -> (&mut [f32], &mut [f32]);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// End-to-end smoke test of MLP + global clip + Adam: regression loss drops.
    #[test]
    fn mlp_adam_fits_small_regression() {
        let (b, d) = (64usize, 3usize);
        let mut net = Mlp::new(&[d, 16, 16, 1], b, 3);
        let x: Vec<f32> = (0..b * d)
            .map(|k| ((k * 29 % 61) as f32 / 61.0) * 2.0 - 1.0)
            .collect();
        let y: Vec<f32> = x
            .chunks_exact(d)
            .map(|r| (r[0] * 2.0).sin() + r[1] * r[2])
            .collect();
        let mut opt = Adam::new(net.params().len(), 3e-3);
        let mut grad = vec![0.0f32; b];
        let loss = |net: &mut Mlp, grad: &mut [f32]| {
            let out = net.forward(&x, b);
            let mut l = 0.0;
            for k in 0..b {
                let e = out[k] - y[k];
                l += e * e / b as f32;
                grad[k] = 2.0 * e / b as f32;
            }
            l
        };
        let l0 = loss(&mut net, &mut grad);
        for _ in 0..500 {
            loss(&mut net, &mut grad);
            net.backward(&grad);
            let (p, g) = net.params_and_grads_mut();
            clip_global_grad_norm(&mut [g], 1.0);
            opt.step(p, g);
        }
        let l1 = loss(&mut net, &mut grad);
        assert!(l1 < 0.1 * l0, "loss {l0} -> {l1}");
    }
}
