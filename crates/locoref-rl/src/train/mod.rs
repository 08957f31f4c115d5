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
use std::time::Instant;

mod learner;
mod rollout;
mod stats;
mod update;

use learner::{infer, inference_rows_per_thread, orthogonal_gains};
pub use stats::{IterationStats, UpdateProfile};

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
