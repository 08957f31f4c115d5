//! A trained policy for deployment and evaluation: the actor MLP with its observation
//! normalizer, acting deterministically (the Gaussian mean).

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::mlp::Mlp;
use crate::normalize::RunningMeanStd;
use crate::Network;
use std::path::Path;

/// The structured-reference policy π(a | o) at evaluation time: normalized observation →
/// actor mean, clipped to the action box [−1, 1].
#[derive(Clone, Debug)]
pub struct Policy {
    actor: Mlp,
    normalizer: RunningMeanStd,
    /// Frozen normalization: per-feature mean, 1/σ and clip (no allocation per call).
    mean: Vec<f32>,
    inv_std: Vec<f32>,
    input: Vec<f32>,
    action_bound: f32,
}

impl Policy {
    /// Builds the policy from a checkpoint, for batches of up to `max_batch` observations.
    pub fn from_checkpoint(ck: &Checkpoint, max_batch: usize) -> Result<Self, CheckpointError> {
        ck.validate()?;
        let mut actor =
            Mlp::new(&ck.actor_sizes, max_batch.max(1), 0).with_activation(ck.activation);
        actor.params_mut().copy_from_slice(&ck.actor_params);
        let (mean, inv_std) = ck.normalizer.frozen_f32();
        Ok(Policy {
            input: vec![0.0; ck.actor_sizes[0] * max_batch.max(1)],
            actor,
            mean,
            inv_std,
            normalizer: ck.normalizer.clone(),
            action_bound: ck.action_bound,
        })
    }

    /// Loads a checkpoint file and checks it maps `obs_dim` observations to `act_dim` actions.
    pub fn load(
        path: &Path,
        obs_dim: usize,
        act_dim: usize,
        max_batch: usize,
    ) -> Result<Self, CheckpointError> {
        let ck = Checkpoint::load(path).map_err(|e| e.in_file(path))?;
        ck.expect_dims(obs_dim, act_dim)
            .map_err(|e| e.in_file(path))?;
        Self::from_checkpoint(&ck, max_batch)
    }

    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.actor.input_dim()
    }

    /// The observation normalizer the policy was trained with.
    pub fn normalizer(&self) -> &RunningMeanStd {
        &self.normalizer
    }

    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        self.actor.output_dim()
    }

    /// The bound the deterministic action is clipped to (±).
    pub fn action_bound(&self) -> f32 {
        self.action_bound
    }

    /// The deterministic action for one raw observation without allocating (a matrix–vector
    /// product per layer; [`act`](Self::act) up to f32 rounding): what a 100 Hz controller
    /// step calls.
    pub fn act_one(&mut self, obs: &[f32], action: &mut [f32]) {
        let (o, a) = (self.obs_dim(), self.act_dim());
        assert_eq!(obs.len(), o, "observation length");
        assert_eq!(action.len(), a, "action buffer length");
        let x = &mut self.input[..o];
        normalize_row(&self.mean, &self.inv_std, self.normalizer.clip, obs, x);
        clip_actions(self.action_bound, self.actor.forward_one(x), action);
    }

    /// Deterministic actions for `rows` raw observations (`[rows × obs_dim]`), written to
    /// `actions` (`[rows × act_dim]`), each clipped to ±[`Policy::action_bound`] (1 for the
    /// structured action).
    pub fn act(&mut self, obs: &[f32], actions: &mut [f32]) {
        let (o, a) = (self.obs_dim(), self.act_dim());
        assert!(
            obs.len() % o == 0,
            "observation length must be a multiple of {o}"
        );
        let rows = obs.len() / o;
        assert_eq!(actions.len(), rows * a, "action buffer length");
        assert!(
            rows <= self.actor.max_batch(),
            "batch larger than max_batch"
        );
        let x = &mut self.input[..obs.len()];
        for (xr, or) in x.chunks_exact_mut(o).zip(obs.chunks_exact(o)) {
            normalize_row(&self.mean, &self.inv_std, self.normalizer.clip, or, xr);
        }
        clip_actions(self.action_bound, self.actor.forward(x, rows), actions);
    }
}

/// One observation through the frozen normalizer: x = clamp((o − mean) · 1/σ, ±clip).
fn normalize_row(mean: &[f32], inv_std: &[f32], clip: f32, obs: &[f32], x: &mut [f32]) {
    for (((xi, &oi), &m), &s) in x.iter_mut().zip(obs).zip(mean).zip(inv_std) {
        *xi = ((oi - m) * s).clamp(-clip, clip);
    }
}

/// The actor's means clipped to ±`bound` into `actions`.
fn clip_actions(bound: f32, means: &[f32], actions: &mut [f32]) {
    for (dst, &m) in actions.iter_mut().zip(means) {
        *dst = m.clamp(-bound, bound);
    }
}
