//! The figures a training iteration logs (`metrics.jsonl`) and the update's phase timings.

use serde::{Deserialize, Serialize};

/// Figures of one training iteration (one rollout and one PPO update), as logged to
/// `metrics.jsonl`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct IterationStats {
    /// Iteration index (1-based: the number of updates done).
    pub iteration: u64,
    /// Global environment transitions after this iteration's rollout.
    pub transitions: u64,
    /// Disturbance ceiling of the curriculum during the rollout (m/s).
    pub disturbance_ceiling: f64,
    /// Episodes that ended during the rollout.
    pub episodes: u64,
    /// Of those, episodes that ended by a fall (termination).
    #[serde(default)]
    pub falls: u64,
    /// Mean length of the ended episodes (policy steps); `None` if none ended.
    pub mean_episode_length: Option<f64>,
    /// Fraction of the ended episodes that reached the time limit (vs. fell).
    pub timeout_fraction: Option<f64>,
    /// Mean undiscounted return of the ended episodes.
    pub mean_episode_return: Option<f64>,
    /// Mean reward per transition.
    pub mean_reward: f64,
    /// Mean weighted reward terms per transition (Table III order).
    pub reward_terms: Vec<f64>,
    /// Mean KL(old ‖ new) over the update's minibatches.
    pub kl: f64,
    /// Learning rate after the update.
    pub learning_rate: f64,
    /// Mean policy standard deviation after the update.
    pub policy_std: f64,
    /// Mean clipped surrogate loss.
    pub surrogate_loss: f64,
    /// Mean clipped value loss.
    pub value_loss: f64,
    /// Mean policy entropy.
    pub entropy: f64,
    /// Mean fraction of clipped ratios.
    pub clip_fraction: f64,
    /// Mean global gradient norm before clipping.
    pub grad_norm: f64,
    /// Wall time of the rollout (s).
    pub rollout_s: f64,
    /// Wall time of the update (s).
    pub update_s: f64,
    /// Environment transitions per second during the rollout (policy inference included).
    pub env_fps: f64,
    /// Seconds of the rollout spent outside the environment pool: observation normalization,
    /// policy and critic inference, sampling, storage, final-observation values and GAE.
    #[serde(default)]
    pub rollout_policy_s: f64,
    /// Rate of the update's matrix products (forward and backward of actor and critic over
    /// every minibatch row) over its wall time, GFLOP/s.
    #[serde(default)]
    pub update_gflops: f64,
    /// Falls per 1000 transitions of the rollout (the usable learning signal).
    #[serde(default)]
    pub falls_per_1000_transitions: f64,
    /// SB3's approximate KL, mean over the minibatch steps taken.
    #[serde(default)]
    pub approx_kl: f64,
    /// Mean fraction of samples whose value change exceeded the value clip.
    #[serde(default)]
    pub value_clip_fraction: f64,
    /// Optimizer steps the update took (epochs × minibatches unless the KL stopped it early).
    #[serde(default)]
    pub minibatch_steps: u64,
    /// The epoch (1-based) in which the KL early stop ended the update, if it did.
    #[serde(default)]
    pub early_stop_epoch: Option<u64>,
    /// Explained variance of the critic over the rollout, `1 − Var(R − V)/Var(R)`.
    #[serde(default)]
    pub explained_variance: Option<f64>,
    /// Scale applied to rewards by the return normalization (1 without it).
    #[serde(default)]
    pub reward_scale: Option<f64>,
    /// Per action channel (25, Table I order): mean of the policy's mean action over the rollout.
    #[serde(default)]
    pub action_mean: Vec<f64>,
    /// Per action channel: standard deviation of the policy's mean action over the rollout.
    #[serde(default)]
    pub action_std: Vec<f64>,
}

/// Wall-clock seconds of the phases of one update, summed over its minibatch steps (the
/// phases inside a share are those of the calling thread's share).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct UpdateProfile {
    /// Minibatch steps taken.
    pub steps: u64,
    /// Rows processed over all minibatch steps.
    pub rows: u64,
    /// Gathering a share's rows from the rollout buffers.
    pub gather_s: f64,
    /// Actor and critic forward passes and the KL of the share.
    pub forward_s: f64,
    /// PPO losses and their output gradients.
    pub loss_s: f64,
    /// Actor and critic backward passes.
    pub backward_s: f64,
    /// The parallel section (all shares, spawn to join).
    pub parallel_s: f64,
    /// The serial section: gradient sum, global norm clip, Adam, copies to the other shares.
    pub serial_s: f64,
    /// Everything else: shuffling, advantage moments.
    pub other_s: f64,
}
