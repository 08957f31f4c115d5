//! The PPO training loop of the paper (Sec. III-B): rollouts of the complete
//! controller-in-the-loop environment pool, GAE, ten epochs of clipped PPO over 1024-sample
//! minibatches, the adaptive KL learning rate and the disturbance curriculum driven by the
//! global transition count.
//!
//! The update splits every minibatch across worker threads (each with its own copy of the
//! networks); the per-thread gradients are summed in a fixed order, so a run is deterministic
//! for a fixed seed and thread count. A resumed run restores networks, optimizer moments, the
//! learning rate, the normalizer, the sampling RNG and the transition count exactly; the
//! environments start fresh episodes seeded from the run seed and the iteration (MuJoCo and
//! controller state are not checkpointed), so resuming is deterministic but not identical to an
//! uninterrupted run.

use crate::adam::{clip_global_grad_norm, Adam};
use crate::checkpoint::Checkpoint;
use crate::config::{
    AdvantageNormalization, HiddenActivation, InitScheme, LrSchedule, TrainConfig,
};
use crate::mlp::{Activation, Mlp};
use crate::normalize::RunningMeanStd;
use crate::ppo::{
    explained_variance, gae, gaussian_kl_mean, kl_early_stop, minibatch_advantage_moments,
    normalize_advantages, ppo_loss, sample_gaussian_in, KlSchedule, PpoBatch, PpoCoefs, PpoGrads,
    PpoLossStats, RewardNormalizer, Rollout, StdBand,
};
use crate::LocorefConfig;
use crate::Network;
use locoref_env::config::Driver;
use locoref_env::env::{action_dim, obs_dim, reward_term_names};
use locoref_env::pool::{env_seed, Batch, EnvPool};
use locoref_model::Go2Model;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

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

/// Rows per thread when the rollout's inference over `rows` observations is split across
/// `threads` network copies (at least 64, below which a thread costs more than it saves).
fn inference_rows_per_thread(rows: usize, threads: usize) -> usize {
    rows.div_ceil(threads.max(1)).max(64)
}

/// Actor means and critic values of `rows` observation rows, split across the learners'
/// network copies (which hold the same parameters), one thread each. Each row's result does
/// not depend on the split (the products are row-independent), so this equals one
/// whole-batch forward bit for bit.
fn infer(learners: &mut [Learner], obs: &[f32], rows: usize, mean: &mut [f32], values: &mut [f32]) {
    fn run(l: &mut Learner, obs: &[f32], mean: &mut [f32], values: &mut [f32]) {
        let r = values.len();
        mean.copy_from_slice(l.actor.forward(obs, r));
        values.copy_from_slice(l.critic.forward(obs, r));
    }
    let per = inference_rows_per_thread(rows, learners.len());
    let (od, ad) = (obs.len() / rows.max(1), mean.len() / rows.max(1));
    if per >= rows {
        return run(&mut learners[0], obs, mean, values);
    }
    std::thread::scope(|s| {
        let mut parts = learners.iter_mut().zip(
            obs.chunks(per * od)
                .zip(mean.chunks_mut(per * ad))
                .zip(values.chunks_mut(per)),
        );
        let first = parts.next();
        for (l, ((o, m), v)) in parts {
            s.spawn(move || run(l, o, m, v));
        }
        if let Some((l, ((o, m), v))) = first {
            run(l, o, m, v);
        }
    });
}

/// One thread's share of a minibatch: its own network copies and gather buffers.
struct Learner {
    actor: Mlp,
    critic: Mlp,
    obs: Vec<f32>,
    actions: Vec<f32>,
    old_logp: Vec<f32>,
    old_values: Vec<f32>,
    adv: Vec<f32>,
    ret: Vec<f32>,
    old_mean: Vec<f32>,
    mean: Vec<f32>,
    values: Vec<f32>,
    g_mean: Vec<f32>,
    g_values: Vec<f32>,
    g_log_std: Vec<f32>,
    stats: PpoLossStats,
    kl: f64,
    /// This share's fraction of the last minibatch.
    weight: f32,
    /// Seconds of this share's last gather, forward (+ KL), loss and backward.
    phases: [f64; 4],
}

/// SB3's orthogonal-initialization gains for layer widths `sizes`: √2 on hidden layers,
/// `head` on the output layer.
fn orthogonal_gains(sizes: &[usize], head: f32) -> Vec<f32> {
    let mut g = vec![std::f32::consts::SQRT_2; sizes.len() - 1];
    if let Some(last) = g.last_mut() {
        *last = head;
    }
    g
}

impl Learner {
    fn new(actor: &Mlp, critic: &Mlp, rows: usize) -> Self {
        let a = actor.output_dim();
        let mut actor_k = Mlp::new(actor.sizes(), rows, 0).with_activation(actor.activation());
        actor_k.params_mut().copy_from_slice(actor.params());
        let mut critic_k = Mlp::new(critic.sizes(), rows, 0).with_activation(critic.activation());
        critic_k.params_mut().copy_from_slice(critic.params());
        Learner {
            actor: actor_k,
            critic: critic_k,
            obs: vec![0.0; rows * actor.input_dim()],
            actions: vec![0.0; rows * a],
            old_logp: vec![0.0; rows],
            old_values: vec![0.0; rows],
            adv: vec![0.0; rows],
            ret: vec![0.0; rows],
            old_mean: vec![0.0; rows * a],
            mean: vec![0.0; rows * a],
            values: vec![0.0; rows],
            g_mean: vec![0.0; rows * a],
            g_values: vec![0.0; rows],
            g_log_std: vec![0.0; a],
            stats: PpoLossStats::default(),
            kl: 0.0,
            weight: 0.0,
            phases: [0.0; 4],
        }
    }

    /// Forward, loss and backward on the rows `idx` of the rollout; gradients are scaled by
    /// `weight` (this share's fraction of the minibatch) so shares sum to the minibatch mean.
    #[allow(clippy::too_many_arguments)]
    fn compute(
        &mut self,
        buf: &RolloutBuffers,
        idx: &[u32],
        log_std_raw: &[f32],
        old_log_std: &[f32],
        new_log_std: &[f32],
        coefs: &PpoCoefs,
        weight: f32,
        adv_moments: Option<(f64, f64)>,
    ) {
        self.weight = weight;
        let t0 = Instant::now();
        let (o, a) = (self.actor.input_dim(), self.actor.output_dim());
        let n = idx.len();
        for (r, &k) in idx.iter().enumerate() {
            let k = k as usize;
            self.obs[r * o..(r + 1) * o].copy_from_slice(&buf.obs[k * o..(k + 1) * o]);
            self.actions[r * a..(r + 1) * a].copy_from_slice(&buf.actions[k * a..(k + 1) * a]);
            self.old_mean[r * a..(r + 1) * a].copy_from_slice(&buf.mean[k * a..(k + 1) * a]);
            self.old_logp[r] = buf.log_prob[k];
            self.old_values[r] = buf.values[k];
            self.adv[r] = match adv_moments {
                Some((m, inv)) => ((buf.advantages[k] as f64 - m) * inv) as f32,
                None => buf.adv_norm[k],
            };
            self.ret[r] = buf.returns[k];
        }
        let t1 = Instant::now();
        let mean = self.actor.forward(&self.obs[..n * o], n);
        self.mean[..n * a].copy_from_slice(mean);
        let values = self.critic.forward(&self.obs[..n * o], n);
        self.values[..n].copy_from_slice(values);
        self.kl = gaussian_kl_mean(
            &self.old_mean[..n * a],
            old_log_std,
            &self.mean[..n * a],
            new_log_std,
        ) as f64;
        let t2 = Instant::now();
        let batch = PpoBatch {
            mean: &self.mean[..n * a],
            log_std_raw,
            values: &self.values[..n],
            actions: &self.actions[..n * a],
            old_log_prob: &self.old_logp[..n],
            old_values: &self.old_values[..n],
            advantages: &self.adv[..n],
            returns: &self.ret[..n],
        };
        let mut grads = PpoGrads {
            mean: &mut self.g_mean[..n * a],
            log_std: &mut self.g_log_std,
            values: &mut self.g_values[..n],
        };
        self.stats = ppo_loss(&batch, coefs, &mut grads);
        for g in self.g_mean[..n * a]
            .iter_mut()
            .chain(self.g_values[..n].iter_mut())
            .chain(self.g_log_std.iter_mut())
        {
            *g *= weight;
        }
        let t3 = Instant::now();
        self.actor.backward(&self.g_mean[..n * a]);
        self.critic.backward(&self.g_values[..n]);
        self.phases = [
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            (t3 - t2).as_secs_f64(),
            t3.elapsed().as_secs_f64(),
        ];
    }
}

/// One rollout step's rewards (normalized when configured) and episode ends into the
/// buffers' rows `rows`.
fn store_step(
    b: &Batch,
    rows: std::ops::Range<usize>,
    reward_norm: &mut Option<RewardNormalizer>,
    done: &mut [bool],
    buf: &mut RolloutBuffers,
) {
    match reward_norm {
        Some(rn) => {
            for (d, (&te, &tr)) in done.iter_mut().zip(b.terminated.iter().zip(&b.truncated)) {
                *d = te || tr;
            }
            rn.step(&b.reward, done, &mut buf.rewards[rows.clone()]);
        }
        None => buf.rewards[rows.clone()].copy_from_slice(&b.reward),
    }
    buf.terminated[rows.clone()].copy_from_slice(&b.terminated);
    buf.truncated[rows].copy_from_slice(&b.truncated);
}

/// The episodes a rollout ended and its rewards, summed over its steps.
#[derive(Default)]
struct EpisodeTally {
    ended: u64,
    timeouts: u64,
    len_sum: f64,
    ret_sum: f64,
    rew_sum: f64,
}

impl EpisodeTally {
    /// Adds one step's rewards and reward terms and the episodes it ended; the final
    /// observations (`o` wide) of those that timed out go to `final_obs`, their envs to
    /// `final_rows`.
    fn count(
        &mut self,
        b: &Batch,
        o: usize,
        reward_terms: &mut [f64],
        final_obs: &mut [f32],
        final_rows: &mut Vec<usize>,
    ) {
        let n_terms = reward_terms.len();
        final_rows.clear();
        for i in 0..b.reward.len() {
            self.rew_sum += b.reward[i] as f64;
            for (acc, &v) in reward_terms
                .iter_mut()
                .zip(&b.reward_terms[i * n_terms..(i + 1) * n_terms])
            {
                *acc += v as f64;
            }
            if b.terminated[i] || b.truncated[i] {
                self.ended += 1;
                self.len_sum += b.episode_length[i] as f64;
                self.ret_sum += b.episode_return[i] as f64;
                if !b.terminated[i] {
                    self.timeouts += 1;
                    let r = final_rows.len();
                    final_obs[r * o..(r + 1) * o].copy_from_slice(&b.final_obs[i * o..(i + 1) * o]);
                    final_rows.push(i);
                }
            }
        }
    }

    /// The iteration's episode figures over `total` transitions.
    fn summarize(&self, st: &mut IterationStats, total: f64) {
        st.episodes = self.ended;
        st.falls = self.ended - self.timeouts;
        if self.ended > 0 {
            st.mean_episode_length = Some(self.len_sum / self.ended as f64);
            st.timeout_fraction = Some(self.timeouts as f64 / self.ended as f64);
            st.mean_episode_return = Some(self.ret_sum / self.ended as f64);
        }
        st.mean_reward = self.rew_sum / total;
        st.falls_per_1000_transitions = 1000.0 * st.falls as f64 / total;
    }
}

/// Which references the policy moves: mean and standard deviation of its mean action per
/// channel over the rollout's `total` rows of `a` channels.
fn action_moments(mean: &[f32], a: usize, total: f64) -> (Vec<f64>, Vec<f64>) {
    let (mut m1, mut m2) = (vec![0.0f64; a], vec![0.0f64; a]);
    for row in mean.chunks_exact(a) {
        for j in 0..a {
            let x = row[j] as f64;
            m1[j] += x;
            m2[j] += x * x;
        }
    }
    for j in 0..a {
        m1[j] /= total;
        m2[j] = (m2[j] / total - m1[j] * m1[j]).max(0.0).sqrt();
    }
    (m1, m2)
}

/// Rollout storage, `[T × N]` rows in step-major order.
struct RolloutBuffers {
    obs: Vec<f32>,
    actions: Vec<f32>,
    mean: Vec<f32>,
    log_prob: Vec<f32>,
    values: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    final_values: Vec<f32>,
    advantages: Vec<f32>,
    adv_norm: Vec<f32>,
    returns: Vec<f32>,
}

impl RolloutBuffers {
    fn new(len: usize, obs_dim: usize, act_dim: usize) -> Self {
        RolloutBuffers {
            obs: vec![0.0; len * obs_dim],
            actions: vec![0.0; len * act_dim],
            mean: vec![0.0; len * act_dim],
            log_prob: vec![0.0; len],
            values: vec![0.0; len],
            rewards: vec![0.0; len],
            terminated: vec![false; len],
            truncated: vec![false; len],
            final_values: vec![0.0; len],
            advantages: vec![0.0; len],
            adv_norm: vec![0.0; len],
            returns: vec![0.0; len],
        }
    }
}

/// The PPO trainer: environment pool, actor, critic, state-independent log-std, Adam,
/// normalizer and the adaptive learning rate.
pub struct Trainer {
    cfg: LocorefConfig,
    tc: TrainConfig,
    seed: u64,
    threads: usize,
    pool: EnvPool,
    learners: Vec<Learner>,
    log_std: Vec<f32>,
    adam_actor: Adam,
    adam_critic: Adam,
    adam_log_std: Adam,
    lr: f32,
    normalizer: RunningMeanStd,
    reward_norm: Option<RewardNormalizer>,
    rng: ChaCha8Rng,
    iteration: u64,
    transitions: u64,
    obs: Vec<f32>,
    norm_obs: Vec<f32>,
    buf: RolloutBuffers,
    indices: Vec<u32>,
    grad_actor: Vec<f32>,
    grad_critic: Vec<f32>,
    grad_log_std: Vec<f32>,
    final_rows: Vec<usize>,
    final_obs: Vec<f32>,
    done: Vec<bool>,
    /// The std band of the policy.
    band: StdBand,
    /// Observation and action widths of the driver.
    od: usize,
    ad: usize,
    /// Number of stage overrides currently applied to the pool.
    stage_applied: usize,
    /// Phase timings of the last update.
    profile: UpdateProfile,
    /// Floating-point operations of one row's forward and backward through actor and critic.
    flop_per_row: f64,
}

/// The PPO update's sums over its minibatch steps: each step's share-weighted loss
/// statistics, its KL (the adaptive schedule's) and gradient norm; their means go into the
/// iteration's statistics.
#[derive(Debug, Default)]
struct LossSums {
    surrogate: f64,
    value: f64,
    entropy: f64,
    clip_fraction: f64,
    /// SB3's approximate KL (the early-stop criterion's).
    approx_kl: f64,
    value_clip_fraction: f64,
    kl: f64,
    grad_norm: f64,
    /// Minibatch steps taken.
    steps: usize,
}

impl LossSums {
    /// Adds one learner's share (weight `w`) of a minibatch's loss statistics.
    fn add_share(&mut self, w: f64, s: &PpoLossStats) {
        self.surrogate += w * s.surrogate as f64;
        self.value += w * s.value as f64;
        self.entropy += w * s.entropy as f64;
        self.clip_fraction += w * s.clip_fraction as f64;
        self.value_clip_fraction += w * s.value_clip_fraction as f64;
    }

    /// Counts a minibatch step with its KL and gradient norm.
    fn add_step(&mut self, kl: f64, grad_norm: f32) {
        self.kl += kl;
        self.grad_norm += grad_norm as f64;
        self.steps += 1;
    }

    /// The means over the steps (zero without steps) into `st`.
    fn write_means(&self, st: &mut IterationStats) {
        let d = self.steps.max(1) as f64;
        st.kl = self.kl / d;
        st.grad_norm = self.grad_norm / d;
        st.surrogate_loss = self.surrogate / d;
        st.value_loss = self.value / d;
        st.entropy = self.entropy / d;
        st.clip_fraction = self.clip_fraction / d;
        st.approx_kl = self.approx_kl / d;
        st.value_clip_fraction = self.value_clip_fraction / d;
        st.minibatch_steps = self.steps as u64;
    }
}

/// The MLP nonlinearity of a configured activation.
pub fn activation_of(a: HiddenActivation) -> Activation {
    match a {
        HiddenActivation::Tanh => Activation::Tanh,
        HiddenActivation::Elu => Activation::Elu,
    }
}

/// The std band a training config holds the policy in.
pub fn std_band_of(tc: &TrainConfig) -> StdBand {
    if tc.bound_std {
        StdBand::new(tc.std_bounds[0] as f32, tc.std_bounds[1] as f32)
    } else {
        StdBand::unbounded()
    }
}

/// The bound a deterministic action of `cfg`'s driver is clipped to (the environment's box).
pub fn action_bound_of(cfg: &LocorefConfig) -> f32 {
    match cfg.env.driver {
        Driver::Joint => cfg.env.joint.clip_actions as f32,
        Driver::Structured | Driver::Mpc => 1.0,
    }
}

fn layer_sizes(obs: usize, hidden: &[usize], out: usize) -> Vec<usize> {
    let mut s = vec![obs];
    s.extend_from_slice(hidden);
    s.push(out);
    s
}

/// Threads used for `requested` (0: all available cores).
pub fn resolve_threads(requested: usize) -> usize {
    if requested > 0 {
        requested
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

/// The reward normalizer's return statistics a training checkpoint carries (`None` when it
/// carries none, e.g. a run without reward normalization).
fn stored_reward_normalizer(ck: &Checkpoint) -> Option<Result<RewardNormalizer, &'static str>> {
    let mut v = ck.metadata.get("reward_normalizer")?.clone();
    // checkpoints of 5f18469 stored the unbounded clip of the return statistics as JSON null
    // (non-finite)
    if v["stats"]["clip"].is_null() {
        v["stats"]["clip"] = serde_json::json!(f32::MAX);
    }
    Some(serde_json::from_value(v).map_err(|_| "checkpoint `reward_normalizer` is malformed"))
}

impl Trainer {
    /// A fresh run: networks initialized from `seed`, environments seeded from `seed`.
    pub fn new(model: &Go2Model, cfg: &LocorefConfig, seed: u64) -> Result<Self, String> {
        let tc = cfg.train.clone();
        tc.validate()?;
        let (od, ad) = (obs_dim(cfg.env.driver), action_dim(cfg.env.driver));
        let (sa, sc) = (
            layer_sizes(od, &tc.actor_hidden, ad),
            layer_sizes(od, &tc.critic_hidden, 1),
        );
        let act = activation_of(tc.activation);
        let mut actor = Mlp::new(&sa, 1, env_seed(seed, 1 << 20)).with_activation(act);
        let mut critic = Mlp::new(&sc, 1, env_seed(seed, (1 << 20) + 1)).with_activation(act);
        match tc.init {
            InitScheme::Uniform => actor.scale_output_layer(tc.actor_output_scale as f32),
            InitScheme::Orthogonal => {
                actor.init_orthogonal(&orthogonal_gains(&sa, 0.01), env_seed(seed, 1 << 21));
                critic.init_orthogonal(&orthogonal_gains(&sc, 1.0), env_seed(seed, (1 << 21) + 1));
            }
        }
        let log_std = vec![std_band_of(&tc).effective((tc.init_std as f32).ln()); ad];
        let Some(path) = &tc.init_from else {
            return Self::assemble(model, cfg, seed, 0, 0, &actor, &critic, log_std, None);
        };
        // fine-tuning: the networks, action noise, observation normalizer and reward scale of
        // a checkpoint
        let what = |e: String| format!("train.init_from {}: {e}", path.display());
        let ck = Checkpoint::load(path).map_err(|e| what(e.to_string()))?;
        ck.expect_dims(od, ad).map_err(|e| what(e.to_string()))?;
        if ck.activation != act || ck.actor_sizes != sa || ck.critic_sizes != sc {
            return Err(what(format!(
                "its networks {:?} / {:?} ({:?}) are not the config's {sa:?} / {sc:?} ({act:?})",
                ck.actor_sizes, ck.critic_sizes, ck.activation
            )));
        }
        actor.params_mut().copy_from_slice(&ck.actor_params);
        critic.params_mut().copy_from_slice(&ck.critic_params);
        let mut t = Self::assemble(
            model,
            cfg,
            seed,
            0,
            0,
            &actor,
            &critic,
            ck.log_std.clone(),
            None,
        )?;
        t.normalizer = ck.normalizer.clone();
        // the critic's values are in the units of the checkpoint's reward scale: keep its
        // return statistics when they are of the same discounted return
        if let (Some(rn), Some(stored)) = (&mut t.reward_norm, stored_reward_normalizer(&ck)) {
            let stored = stored.map_err(|e| what(e.to_string()))?;
            if stored.gamma == tc.gamma {
                rn.stats = stored.stats;
            }
        }
        Ok(t)
    }

    /// Resumes from a checkpoint written by [`Trainer::checkpoint`] under the same config.
    pub fn resume(model: &Go2Model, cfg: &LocorefConfig, ck: &Checkpoint) -> Result<Self, String> {
        let tc = &cfg.train;
        let (od, ad) = (obs_dim(cfg.env.driver), action_dim(cfg.env.driver));
        ck.expect_dims(od, ad).map_err(|e| e.to_string())?;
        let want_a = layer_sizes(od, &tc.actor_hidden, ad);
        let want_c = layer_sizes(od, &tc.critic_hidden, 1);
        let act = activation_of(tc.activation);
        if ck.activation != act {
            return Err(format!(
                "checkpoint networks use {:?}, the config's train.activation is {act:?}",
                ck.activation
            ));
        }
        if ck.actor_sizes != want_a || ck.critic_sizes != want_c {
            return Err(format!(
                "checkpoint networks {:?} / {:?} do not match the config's {want_a:?} / {want_c:?}",
                ck.actor_sizes, ck.critic_sizes
            ));
        }
        let md = &ck.metadata;
        let get_u64 = |k: &str| {
            md.get(k).and_then(|v| v.as_u64()).ok_or_else(|| {
                format!("checkpoint metadata lacks `{k}` (not a training checkpoint?)")
            })
        };
        let seed = get_u64("seed")?;
        let iteration = get_u64("iteration")?;
        let transitions = get_u64("transitions")?;
        let mut actor = Mlp::new(&want_a, 1, 0).with_activation(act);
        actor.params_mut().copy_from_slice(&ck.actor_params);
        let mut critic = Mlp::new(&want_c, 1, 0).with_activation(act);
        critic.params_mut().copy_from_slice(&ck.critic_params);
        let mut t = Self::assemble(
            model,
            cfg,
            seed,
            iteration,
            transitions,
            &actor,
            &critic,
            ck.log_std.clone(),
            Some(ck),
        )?;
        t.normalizer = ck.normalizer.clone();
        if t.reward_norm.is_some() {
            let rn = stored_reward_normalizer(ck).ok_or(
                "checkpoint metadata lacks `reward_normalizer` (train.reward_normalization is on)",
            )??;
            t.reward_norm = Some(rn.with_envs(tc.envs));
        }
        Ok(t)
    }

    #[allow(clippy::too_many_arguments)]
    fn assemble(
        model: &Go2Model,
        cfg: &LocorefConfig,
        seed: u64,
        iteration: u64,
        transitions: u64,
        actor: &Mlp,
        critic: &Mlp,
        log_std: Vec<f32>,
        ck: Option<&Checkpoint>,
    ) -> Result<Self, String> {
        let tc = cfg.train.clone();
        let threads = resolve_threads(tc.threads);
        let n = tc.envs;
        let pool_seed = if iteration == 0 {
            seed
        } else {
            env_seed(seed, (1 << 32) + iteration as usize)
        };
        let pool = EnvPool::new(model, cfg, n, threads, n, pool_seed).map_err(|e| e.to_string())?;
        let (od, ad) = (pool.obs_dim(), pool.action_dim());
        let share = tc.minibatch_size().div_ceil(threads);
        let infer_rows = inference_rows_per_thread(n, threads);
        let mut learners: Vec<Learner> = (0..threads)
            .map(|k| {
                let rows = if k == 0 {
                    share.max(n)
                } else {
                    share.max(infer_rows)
                };
                Learner::new(actor, critic, rows)
            })
            .collect();
        let (na, nc) = (actor.num_params(), critic.num_params());
        let lr = tc.learning_rate as f32;
        // Adam is elementwise, so three optimizers with one rate, ε and step count are one
        // optimizer over actor, critic and log-std (SB3's single optimizer)
        let mut adam_actor = Adam::new(na, lr);
        let mut adam_critic = Adam::new(nc, lr);
        let mut adam_log_std = Adam::new(ad, lr);
        for opt in [&mut adam_actor, &mut adam_critic, &mut adam_log_std] {
            opt.eps = tc.adam_eps as f32;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(env_seed(seed, (1 << 20) + 2));
        let mut lr_now = lr;
        if let Some(ck) = ck {
            let md = &ck.metadata;
            let get = |k: &str| {
                ck.extra
                    .get(k)
                    .ok_or_else(|| format!("checkpoint lacks optimizer tensor `{k}`"))
            };
            let steps = md
                .get("adam_steps")
                .and_then(|v| v.as_u64())
                .ok_or("checkpoint metadata lacks `adam_steps`")?;
            adam_actor.set_state(get("adam.actor.m")?, get("adam.actor.v")?, steps)?;
            adam_critic.set_state(get("adam.critic.m")?, get("adam.critic.v")?, steps)?;
            adam_log_std.set_state(get("adam.log_std.m")?, get("adam.log_std.v")?, steps)?;
            lr_now = md
                .get("learning_rate")
                .and_then(|v| v.as_f64())
                .ok_or("checkpoint metadata lacks `learning_rate`")? as f32;
            let pos: u128 = md
                .get("rng_word_pos")
                .and_then(|v| v.as_str())
                .and_then(|s| s.parse().ok())
                .ok_or("checkpoint metadata lacks `rng_word_pos`")?;
            rng.set_word_pos(pos);
        }
        // learners[0]'s networks are the master copy used for rollouts
        for l in &mut learners {
            l.actor.params_mut().copy_from_slice(actor.params());
            l.critic.params_mut().copy_from_slice(critic.params());
        }
        let len = tc.batch_transitions();
        let mut obs = vec![0.0; n * od];
        pool.observations(&mut obs).map_err(|e| e.to_string())?;
        Ok(Trainer {
            cfg: cfg.clone(),
            seed,
            threads,
            pool,
            learners,
            log_std,
            adam_actor,
            adam_critic,
            adam_log_std,
            lr: lr_now,
            normalizer: RunningMeanStd::new(od, tc.obs_clip as f32),
            reward_norm: tc
                .reward_normalization
                .then(|| RewardNormalizer::new(n, tc.gamma, tc.reward_clip)),
            rng,
            iteration,
            transitions,
            norm_obs: vec![0.0; n * od],
            obs,
            buf: RolloutBuffers::new(len, od, ad),
            indices: (0..len as u32).collect(),
            grad_actor: vec![0.0; na],
            grad_critic: vec![0.0; nc],
            grad_log_std: vec![0.0; ad],
            final_rows: Vec::with_capacity(n),
            final_obs: vec![0.0; n * od],
            done: vec![false; n],
            band: std_band_of(&tc),
            od,
            ad,
            stage_applied: 0,
            profile: UpdateProfile::default(),
            flop_per_row: crate::perf::mlp_train_flop_per_row(actor.sizes())
                + crate::perf::mlp_train_flop_per_row(critic.sizes()),
            tc,
        })
    }

    /// Phase timings of the last update.
    pub fn last_update_profile(&self) -> &UpdateProfile {
        &self.profile
    }

    /// Layer widths of the actor and of the critic.
    pub fn network_sizes(&self) -> (&[usize], &[usize]) {
        (
            self.learners[0].actor.sizes(),
            self.learners[0].critic.sizes(),
        )
    }

    /// Rows of each thread's share of a minibatch (the last share may be smaller).
    pub fn share_rows(&self) -> usize {
        self.tc.minibatch_size().div_ceil(self.threads)
    }

    /// Updates done so far.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// Global environment transitions so far.
    pub fn transitions(&self) -> u64 {
        self.transitions
    }

    /// Worker threads of the pool and the update.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// True once the configured horizon is reached.
    pub fn done(&self) -> bool {
        self.transitions >= self.tc.total_transitions
    }

    /// The current learning rate.
    pub fn learning_rate(&self) -> f32 {
        self.lr
    }

    /// One iteration: a `rollout_steps` rollout of all environments, then the PPO update.
    pub fn iterate(&mut self) -> Result<IterationStats, String> {
        self.apply_stages()?;
        let t0 = Instant::now();
        let mut stats = self.rollout()?;
        let rollout_s = t0.elapsed().as_secs_f64();
        stats.rollout_policy_s = rollout_s - stats.rollout_policy_s;
        let t1 = Instant::now();
        self.update(&mut stats);
        stats.update_s = t1.elapsed().as_secs_f64();
        stats.update_gflops =
            self.profile.rows as f64 * self.flop_per_row / stats.update_s.max(1e-9) / 1e9;
        stats.rollout_s = rollout_s;
        stats.env_fps = self.tc.batch_transitions() as f64 / rollout_s.max(1e-9);
        self.iteration += 1;
        stats.iteration = self.iteration;
        stats.transitions = self.transitions;
        Ok(stats)
    }

    /// Applies the `train.stages` overrides due at the current iteration to the pool's
    /// environments (once per change; also right after a resume).
    fn apply_stages(&mut self) -> Result<(), String> {
        let sets = self.tc.stage_overrides(self.iteration);
        if sets.len() == self.stage_applied {
            return Ok(());
        }
        let mut base = self.cfg.clone();
        base.train.stages.clear();
        let staged = base.with_overrides(&sets)?;
        self.pool
            .set_env_config(&staged.env)
            .map_err(|e| e.to_string())?;
        self.stage_applied = sets.len();
        Ok(())
    }

    /// The environment configuration in force at the current iteration (stages applied).
    pub fn current_env_config(&self) -> Result<locoref_env::config::EnvConfig, String> {
        let mut base = self.cfg.clone();
        base.train.stages.clear();
        Ok(base
            .with_overrides(&self.tc.stage_overrides(self.iteration))?
            .sim
            .env)
    }

    fn normalize_into(&self, raw: &[f32], out: &mut [f32]) {
        out.copy_from_slice(raw);
        self.normalizer.normalize(out);
    }

    fn rollout(&mut self) -> Result<IterationStats, String> {
        let (n, steps) = (self.tc.envs, self.tc.rollout_steps);
        let (o, a) = (self.od, self.ad);
        let n_terms = reward_term_names(self.cfg.env.driver).len();
        let mut st = IterationStats {
            disturbance_ceiling: self.cfg.env.disturbance.ceiling(self.transitions),
            reward_terms: vec![0.0; n_terms],
            ..Default::default()
        };
        let mut tally = EpisodeTally::default();
        let mut pool_s = 0.0f64;
        for t in 0..steps {
            let rows = t * n..(t + 1) * n;
            self.act(rows.clone());
            self.pool.set_global_transitions(self.transitions);
            let tp = Instant::now();
            let b = self
                .pool
                .step(&self.buf.actions[rows.start * a..rows.end * a])
                .map_err(|e| e.to_string())?;
            pool_s += tp.elapsed().as_secs_f64();
            if let Some((k, e)) = b
                .errors
                .iter()
                .enumerate()
                .find_map(|(k, e)| e.as_ref().map(|e| (k, e)))
            {
                return Err(format!(
                    "iteration {}: the policy produced an invalid action for env {k}: {e}",
                    self.iteration + 1
                ));
            }
            store_step(
                b,
                rows.clone(),
                &mut self.reward_norm,
                &mut self.done,
                &mut self.buf,
            );
            tally.count(
                b,
                o,
                &mut st.reward_terms,
                &mut self.final_obs,
                &mut self.final_rows,
            );
            self.obs.copy_from_slice(&b.obs);
            self.bootstrap_timeouts(rows.start);
            self.transitions += n as u64;
        }
        self.advantages();
        let total = (n * steps) as f64;
        tally.summarize(&mut st, total);
        st.explained_variance = explained_variance(&self.buf.values, &self.buf.returns);
        st.reward_scale = Some(self.reward_norm.as_ref().map_or(1.0, |r| r.scale()));
        (st.action_mean, st.action_std) = action_moments(&self.buf.mean, a, total);
        for v in &mut st.reward_terms {
            *v /= total;
        }
        // the pool's share; `iterate` turns it into the time outside the pool
        st.rollout_policy_s = pool_s;
        Ok(st)
    }

    /// The policy's actions for rollout rows `rows` from the current observations (the
    /// normalizer updated first when configured): normalized observations, means, values,
    /// sampled actions and their log-probabilities into the buffers.
    fn act(&mut self, rows: std::ops::Range<usize>) {
        let (n, o, a) = (rows.len(), self.od, self.ad);
        if self.tc.obs_normalization {
            self.normalizer.update(&self.obs);
        }
        let mut norm = std::mem::take(&mut self.norm_obs);
        self.normalize_into(&self.obs, &mut norm);
        self.buf.obs[rows.start * o..rows.end * o].copy_from_slice(&norm);
        infer(
            &mut self.learners,
            &norm,
            n,
            &mut self.buf.mean[rows.start * a..rows.end * a],
            &mut self.buf.values[rows.clone()],
        );
        self.norm_obs = norm;
        sample_gaussian_in(
            self.band,
            &self.buf.mean[rows.start * a..rows.end * a],
            &self.log_std,
            &mut self.rng,
            &mut self.buf.actions[rows.start * a..rows.end * a],
            &mut self.buf.log_prob[rows],
        );
    }

    /// The critic's values of the final observations of the episodes that timed out in the
    /// step of rollout row `row0` (the bootstrap of a truncation).
    fn bootstrap_timeouts(&mut self, row0: usize) {
        let (m, o) = (self.final_rows.len(), self.od);
        if m > 0 {
            let mut fo = std::mem::take(&mut self.final_obs);
            self.normalizer.normalize(&mut fo[..m * o]);
            let v = self.learners[0].critic.forward(&fo[..m * o], m);
            for (r, &i) in self.final_rows.iter().enumerate() {
                self.buf.final_values[row0 + i] = v[r];
            }
            self.final_obs = fo;
        }
    }

    /// GAE over the rollout with the still-running episodes bootstrapped from the critic,
    /// and the normalized advantages.
    fn advantages(&mut self) {
        let (n, steps) = (self.tc.envs, self.tc.rollout_steps);
        let mut norm = std::mem::take(&mut self.norm_obs);
        self.normalize_into(&self.obs, &mut norm);
        let last: Vec<f32> = self.learners[0].critic.forward(&norm, n).to_vec();
        self.norm_obs = norm;
        let ro = Rollout {
            steps,
            envs: n,
            rewards: &self.buf.rewards,
            values: &self.buf.values,
            terminated: &self.buf.terminated,
            truncated: &self.buf.truncated,
            final_values: &self.buf.final_values,
            last_values: &last,
        };
        gae(
            &ro,
            self.tc.gamma as f32,
            self.tc.lambda as f32,
            &mut self.buf.advantages,
            &mut self.buf.returns,
        );
        self.buf.adv_norm.copy_from_slice(&self.buf.advantages);
        normalize_advantages(&mut self.buf.adv_norm);
    }

    /// Adds the first `used` learners' gradients (into the zeroed sums) and share-weighted
    /// loss statistics in learner order; returns the minibatch's share-weighted KL.
    fn sum_shares(&mut self, used: usize, sums: &mut LossSums) -> f64 {
        let mut kl = 0.0f64;
        for l in &self.learners[..used] {
            let w = l.weight as f64;
            for (g, &v) in self.grad_actor.iter_mut().zip(l.actor.grads()) {
                *g += v;
            }
            for (g, &v) in self.grad_critic.iter_mut().zip(l.critic.grads()) {
                *g += v;
            }
            for (g, &v) in self.grad_log_std.iter_mut().zip(&l.g_log_std) {
                *g += v;
            }
            kl += w * l.kl;
            sums.add_share(w, &l.stats);
        }
        kl
    }

    /// One minibatch's step on the summed gradients: the adaptive learning rate from its KL
    /// (rsl_rl order: before the step), global gradient-norm clipping (the norm before
    /// clipping is returned), Adam on the master learner and the log-std band, then the other
    /// learners take the master's parameters.
    fn optimizer_step(&mut self, sched: &KlSchedule, kl: f64) -> f32 {
        if self.tc.lr_schedule == LrSchedule::Adaptive && sched.target > 0.0 {
            self.lr = sched.update(self.lr, kl as f32);
        }
        let gn = clip_global_grad_norm(
            &mut [
                &mut self.grad_actor,
                &mut self.grad_critic,
                &mut self.grad_log_std,
            ],
            self.tc.max_grad_norm as f32,
        );
        for opt in [
            &mut self.adam_actor,
            &mut self.adam_critic,
            &mut self.adam_log_std,
        ] {
            opt.lr = self.lr;
        }
        let master = &mut self.learners[0];
        self.adam_actor
            .step(master.actor.params_mut(), &self.grad_actor);
        self.adam_critic
            .step(master.critic.params_mut(), &self.grad_critic);
        self.adam_log_std
            .step(&mut self.log_std, &self.grad_log_std);
        self.band.project(&mut self.log_std);
        let (head, rest) = self.learners.split_at_mut(1);
        for l in rest {
            l.actor.params_mut().copy_from_slice(head[0].actor.params());
            l.critic
                .params_mut()
                .copy_from_slice(head[0].critic.params());
        }
        gn
    }

    /// Fisher–Yates shuffle of the sample indices (one per epoch).
    fn shuffle_indices(&mut self, len: usize) {
        for i in (1..len).rev() {
            let j = (self.rng.next_u64() % (i as u64 + 1)) as usize;
            self.indices.swap(i, j);
        }
    }

    fn update(&mut self, st: &mut IterationStats) {
        let len = self.tc.batch_transitions();
        let mb = self.tc.minibatch_size();
        let band = self.band;
        let coefs = PpoCoefs {
            clip: self.tc.clip as f32,
            value_clip: self.tc.value_clip as f32,
            value_coef: self.tc.value_coef as f32,
            entropy_coef: self.tc.entropy_coef as f32,
            value_loss: self.tc.value_loss,
            std_band: band,
        };
        let per_minibatch = self.tc.advantage_normalization == AdvantageNormalization::Minibatch;
        let (kl_target, stop_factor) = (
            self.tc.kl_target as f32,
            self.tc.kl_early_stop_factor as f32,
        );
        let sched = KlSchedule {
            target: self.tc.kl_target as f32,
            factor: self.tc.kl_factor as f32,
            min_lr: self.tc.lr_bounds[0] as f32,
            max_lr: self.tc.lr_bounds[1] as f32,
        };
        let old_log_std: Vec<f32> = self.log_std.iter().map(|&r| band.effective(r)).collect();
        let mut sums = LossSums::default();
        let mut early_stop = None;
        let mut prof = UpdateProfile::default();
        'epochs: for epoch in 0..self.tc.epochs {
            let t_other = Instant::now();
            self.shuffle_indices(len);
            prof.other_s += t_other.elapsed().as_secs_f64();
            let mut start = 0;
            while start < len {
                let t_other = Instant::now();
                let end = (start + mb).min(len);
                let idx = &self.indices[start..end];
                let rows = idx.len();
                let share = rows.div_ceil(self.threads);
                let buf = &self.buf;
                let log_std = &self.log_std;
                let new_ls: Vec<f32> = log_std.iter().map(|&r| band.effective(r)).collect();
                let new_ls = &new_ls;
                let old_ls = &old_log_std;
                let coefs = &coefs;
                let moments = per_minibatch.then(|| {
                    minibatch_advantage_moments(idx.iter().map(|&k| buf.advantages[k as usize]))
                });
                let t_par = Instant::now();
                prof.other_s += (t_par - t_other).as_secs_f64();
                std::thread::scope(|s| {
                    let mut parts = self.learners.iter_mut().zip(idx.chunks(share));
                    let first = parts.next();
                    for (l, chunk) in parts {
                        let w = chunk.len() as f32 / rows as f32;
                        s.spawn(move || {
                            l.compute(buf, chunk, log_std, old_ls, new_ls, coefs, w, moments)
                        });
                    }
                    if let Some((l, chunk)) = first {
                        let w = chunk.len() as f32 / rows as f32;
                        l.compute(buf, chunk, log_std, old_ls, new_ls, coefs, w, moments);
                    }
                });
                let t_ser = Instant::now();
                prof.parallel_s += (t_ser - t_par).as_secs_f64();
                prof.rows += rows as u64;
                let ph = self.learners[0].phases;
                prof.gather_s += ph[0];
                prof.forward_s += ph[1];
                prof.loss_s += ph[2];
                prof.backward_s += ph[3];
                let used = rows.div_ceil(share);
                // sum the shares' gradients and statistics in a fixed order
                self.grad_actor.fill(0.0);
                self.grad_critic.fill(0.0);
                self.grad_log_std.fill(0.0);
                let approx_kl: f64 = self.learners[..used]
                    .iter()
                    .map(|l| l.weight as f64 * l.stats.approx_kl as f64)
                    .sum();
                if kl_early_stop(approx_kl as f32, kl_target, stop_factor) {
                    // SB3: this minibatch's step and the remaining epochs are skipped
                    early_stop = Some(epoch as u64 + 1);
                    break 'epochs;
                }
                let kl = self.sum_shares(used, &mut sums);
                sums.approx_kl += approx_kl;
                let gn = self.optimizer_step(&sched, kl);
                sums.add_step(kl, gn);
                start = end;
                prof.serial_s += t_ser.elapsed().as_secs_f64();
            }
        }
        prof.steps = sums.steps as u64;
        self.profile = prof;
        sums.write_means(st);
        st.early_stop_epoch = early_stop;
        st.learning_rate = self.lr as f64;
        st.policy_std = self
            .log_std
            .iter()
            .map(|&r| band.effective(r).exp() as f64)
            .sum::<f64>()
            / self.ad as f64;
    }

    /// A checkpoint of the current state: weights, normalizer, optimizer moments, learning
    /// rate, RNG position, seed, iteration and transitions, plus `metadata` (merged in).
    pub fn checkpoint(&self, metadata: serde_json::Value) -> Checkpoint {
        let master = &self.learners[0];
        let mut md = serde_json::json!({
            "kind": "locoref-ppo",
            "seed": self.seed,
            "iteration": self.iteration,
            "transitions": self.transitions,
            "learning_rate": self.lr,
            "adam_steps": self.adam_actor.step_count(),
            "rng_word_pos": self.rng.get_word_pos().to_string(),
            "threads": self.threads,
            "config": serde_json::to_value(&self.cfg).unwrap_or(serde_json::Value::Null),
        });
        if let Some(rn) = &self.reward_norm {
            md["reward_normalizer"] = serde_json::to_value(rn).unwrap_or(serde_json::Value::Null);
        }
        if let (Some(m), serde_json::Value::Object(extra)) = (md.as_object_mut(), metadata) {
            m.extend(extra);
        }
        let mut extra = std::collections::BTreeMap::new();
        for (name, opt) in [
            ("actor", &self.adam_actor),
            ("critic", &self.adam_critic),
            ("log_std", &self.adam_log_std),
        ] {
            let (m, v, _) = opt.state();
            extra.insert(format!("adam.{name}.m"), m.to_vec());
            extra.insert(format!("adam.{name}.v"), v.to_vec());
        }
        Checkpoint {
            actor_sizes: master.actor.sizes().to_vec(),
            critic_sizes: master.critic.sizes().to_vec(),
            actor_params: master.actor.params().to_vec(),
            critic_params: master.critic.params().to_vec(),
            log_std: self.log_std.clone(),
            normalizer: self.normalizer.clone(),
            metadata: md,
            extra,
            activation: master.actor.activation(),
            action_bound: action_bound_of(&self.cfg),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rollout's inference split across threads equals one whole-batch forward bit for bit
    /// (tanh and ELU, an uneven split included).
    #[test]
    fn split_inference_equals_one_whole_batch_forward() {
        for act in [Activation::Tanh, Activation::Elu] {
            let (od, ad, rows) = (11usize, 5usize, 203usize);
            let actor = Mlp::new(&[od, 40, 24, ad], 1, 1).with_activation(act);
            let critic = Mlp::new(&[od, 40, 24, 1], 1, 2).with_activation(act);
            let obs: Vec<f32> = (0..rows * od)
                .map(|k| ((k * 31 % 97) as f32 - 48.0) * 0.05)
                .collect();
            let mut whole = Learner::new(&actor, &critic, rows);
            let want_mean = whole.actor.forward(&obs, rows).to_vec();
            let want_values = whole.critic.forward(&obs, rows).to_vec();
            for threads in [2usize, 3] {
                let per = inference_rows_per_thread(rows, threads);
                assert!(per < rows, "the test must split");
                let mut ls: Vec<Learner> = (0..threads)
                    .map(|_| Learner::new(&actor, &critic, per))
                    .collect();
                let (mut mean, mut values) = (vec![0.0; rows * ad], vec![0.0; rows]);
                infer(&mut ls, &obs, rows, &mut mean, &mut values);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&mean), bits(&want_mean), "{act:?}, {threads} threads");
                assert_eq!(
                    bits(&values),
                    bits(&want_values),
                    "{act:?}, {threads} threads"
                );
            }
        }
    }
}
