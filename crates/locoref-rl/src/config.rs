//! The training recipe (`[train]`, paper Sec. III-B) and the whole configuration file: the
//! environment's sections (`locoref_env::SimConfig`) with the recipe beside them.

use locoref_env::config::{load_with, overridden_toml, SimConfig};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::ops::{Deref, DerefMut};
use std::path::Path;

/// Which PPO implementation's reading of the paper's recipe a run follows (Sec. III-B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Recipe {
    /// Stable-Baselines3's PPO (+ `VecNormalize`): fixed rate, `target_kl` as an early stop of
    /// the epochs, per-minibatch advantage normalization, value loss on the clipped
    /// prediction with weight 0.5, normalized rewards, orthogonal initialization, Adam ε 1e-5.
    Sb3,
    /// rsl_rl's PPO: the KL-adaptive rate, whole-rollout advantage normalization, the
    /// max(clipped, unclipped) value loss with weight 1, raw rewards, Adam ε 1e-8.
    RslRl,
}

/// How the learning rate evolves during training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// The rate stays at `learning_rate` (SB3).
    Fixed,
    /// rsl_rl's rule per minibatch: ÷`kl_factor` above 2·`kl_target`, ×`kl_factor` below
    /// `kl_target`/2, bounded to `lr_bounds`.
    Adaptive,
}

/// Over which samples advantages are normalized to zero mean and unit std.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdvantageNormalization {
    /// Each minibatch separately, sample std (SB3).
    Minibatch,
    /// The whole rollout once, population std (rsl_rl).
    Rollout,
}

/// The form of the clipped value loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueLoss {
    /// `(v_old + clip(v − v_old, ±value_clip) − R)²` (SB3's `clip_range_vf`).
    ClippedPrediction,
    /// `max((v − R)², (v_clip − R)²)` (rsl_rl, PPO2).
    MaxClipped,
}

/// The hidden-layer nonlinearity of actor and critic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HiddenActivation {
    /// tanh (the paper's networks).
    Tanh,
    /// ELU (rsl_rl's default; the joint-space recipe).
    Elu,
}

/// A change of configuration from a given training iteration on (e.g. the joint-space
/// recipe's height objective after 1500 iterations).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainStage {
    /// The first iteration (0-based count of updates done) the overrides apply to.
    pub from_iteration: u64,
    /// `key.path=value` overrides of `env.*` keys (the environment is not rebuilt, so only
    /// per-step parameters such as reward weights may change; `env.driver` may not).
    pub set: Vec<String>,
}

/// Initialization of the actor and critic weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitScheme {
    /// Orthogonal matrices with gain √2 on hidden layers, 0.01 on the policy head and 1 on the
    /// value head, zero biases (SB3).
    Orthogonal,
    /// U(±1/√fan_in) weights and biases, the actor head scaled by `actor_output_scale`.
    Uniform,
}

/// The PPO recipe (paper Sec. III-B "Training"). `recipe` picks the defaults of every part
/// (see [`TrainConfig::preset`]); each part is also a key of its own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Which implementation's reading of the recipe supplies the defaults of the parts below.
    pub recipe: Recipe,
    /// Parallel environments (paper: 256).
    pub envs: usize,
    /// Rollout length per environment and iteration (paper: 512 steps).
    pub rollout_steps: usize,
    /// PPO epochs per update (paper: 10).
    pub epochs: usize,
    /// Minibatch size (paper: 1024).
    pub minibatch: usize,
    /// Training horizon in environment transitions (paper: 85 M).
    pub total_transitions: u64,
    /// Hidden widths of the actor (paper: [256, 128], tanh).
    pub actor_hidden: Vec<usize>,
    /// Hidden widths of the critic (paper: [256, 128], tanh).
    pub critic_hidden: Vec<usize>,
    /// Learning rate (paper: 1e-5); the adaptive schedule's starting value.
    pub learning_rate: f64,
    /// Fixed or KL-adaptive learning rate.
    pub lr_schedule: LrSchedule,
    /// Target KL (paper: 0.01): the adaptive rate's target, or the early-stop threshold's base.
    pub kl_target: f64,
    /// SB3's `target_kl`: stop the update's remaining epochs once a minibatch's approximate KL
    /// exceeds `kl_early_stop_factor`·`kl_target` (SB3: 1.5); 0 disables the early stop.
    pub kl_early_stop_factor: f64,
    /// Adaptive learning rate: multiplicative step (rsl_rl: 1.5).
    pub kl_factor: f64,
    /// Adaptive learning rate bounds [min, max] (rsl_rl: 1e-5 … 1e-2).
    pub lr_bounds: [f64; 2],
    /// Adam's denominator ε (SB3 1e-5, PyTorch/rsl_rl 1e-8).
    pub adam_eps: f64,
    /// Entropy coefficient (paper: 0.05).
    pub entropy_coef: f64,
    /// Discount γ (paper: 0.995).
    pub gamma: f64,
    /// GAE λ (paper: 0.97).
    pub lambda: f64,
    /// Policy ratio clip ε (paper: 0.1).
    pub clip: f64,
    /// Value clip (paper: 0.2).
    pub value_clip: f64,
    /// Form of the clipped value loss.
    pub value_loss: ValueLoss,
    /// Value-loss weight (SB3 0.5, rsl_rl 1.0).
    pub value_coef: f64,
    /// Advantage normalization per minibatch or per rollout.
    pub advantage_normalization: AdvantageNormalization,
    /// Rewards divided by the running std of the discounted return (SB3 `VecNormalize`).
    pub reward_normalization: bool,
    /// Normalized rewards are clipped to ± this (SB3: 10).
    pub reward_clip: f64,
    /// Global gradient-norm limit (paper: 0.1).
    pub max_grad_norm: f64,
    /// Initial policy std, clamped into `std_bounds` when `bound_std` is on (ours: 0.30).
    pub init_std: f64,
    /// Normalized observations are clipped to ± this (SB3 10; ours before: 5).
    pub obs_clip: f64,
    /// Weight initialization of actor and critic.
    pub init: InitScheme,
    /// With `init = "uniform"`: scale of the actor's output layer (0.01, so the untrained
    /// policy's mean is near the neutral action, i.e. the backbone).
    pub actor_output_scale: f64,
    /// Hidden-layer nonlinearity of actor and critic.
    pub activation: HiddenActivation,
    /// Hold the policy std in `std_bounds` (the paper's [0.05, 0.30]); off: unbounded.
    pub bound_std: bool,
    /// The std band [min, max] when `bound_std` is on.
    pub std_bounds: [f64; 2],
    /// Normalize observations by running statistics (off: the environment's own scales only,
    /// as legged_gym does; `obs_clip` still applies).
    pub obs_normalization: bool,
    /// rsl_rl's `num_mini_batches`: when > 0, each epoch is split into this many minibatches
    /// (size batch / n) and `minibatch` is ignored.
    pub num_minibatches: usize,
    /// Configuration changes from given iterations on, applied in order.
    pub stages: Vec<TrainStage>,
    /// Write a checkpoint every this many iterations (and always at the end).
    pub checkpoint_every: usize,
    /// Keep only the newest this many `checkpoints/iter_*` files (0: keep all).
    pub keep_checkpoints: usize,
    /// Worker threads for the pool and the update (0: all cores).
    pub threads: usize,
    /// A new run starts from this checkpoint's networks, action noise, observation normalizer
    /// and reward normalizer's return statistics (when it has them for the same `gamma`;
    /// fine-tuning: its optimizer state, iteration and transitions start afresh) instead of a
    /// random initialization. Written only when set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<std::path::PathBuf>,
}

impl Default for TrainConfig {
    /// The recipe `configs/paper.toml` holds (see its `[train]` comment for why).
    fn default() -> Self {
        Self::preset(Recipe::Sb3)
    }
}

impl TrainConfig {
    /// The paper's numbers read through one implementation: sizes, γ, λ, clips, entropy,
    /// grad-norm limit and std bound are the paper's in both; the rest is the library's.
    pub fn preset(recipe: Recipe) -> Self {
        let sb3 = recipe == Recipe::Sb3;
        Self {
            recipe,
            envs: 256,
            rollout_steps: 512,
            epochs: 10,
            minibatch: 1024,
            total_transitions: 85_000_000,
            actor_hidden: vec![256, 128],
            critic_hidden: vec![256, 128],
            learning_rate: 1e-5,
            lr_schedule: if sb3 {
                LrSchedule::Fixed
            } else {
                LrSchedule::Adaptive
            },
            kl_target: 0.01,
            kl_early_stop_factor: if sb3 { 1.5 } else { 0.0 },
            kl_factor: 1.5,
            lr_bounds: [1e-5, 1e-2],
            adam_eps: if sb3 { 1e-5 } else { 1e-8 },
            entropy_coef: 0.05,
            gamma: 0.995,
            lambda: 0.97,
            clip: 0.1,
            value_clip: 0.2,
            value_loss: if sb3 {
                ValueLoss::ClippedPrediction
            } else {
                ValueLoss::MaxClipped
            },
            value_coef: if sb3 { 0.5 } else { 1.0 },
            advantage_normalization: if sb3 {
                AdvantageNormalization::Minibatch
            } else {
                AdvantageNormalization::Rollout
            },
            reward_normalization: sb3,
            reward_clip: 10.0,
            max_grad_norm: 0.1,
            init_std: 0.3,
            obs_clip: if sb3 { 10.0 } else { 5.0 },
            init: if sb3 {
                InitScheme::Orthogonal
            } else {
                InitScheme::Uniform
            },
            actor_output_scale: 0.01,
            activation: HiddenActivation::Tanh,
            bound_std: true,
            std_bounds: [0.05, 0.30],
            obs_normalization: true,
            num_minibatches: 0,
            stages: Vec::new(),
            checkpoint_every: 10,
            keep_checkpoints: 0,
            threads: 0,
            init_from: None,
        }
    }

    /// Transitions per iteration (envs × rollout steps).
    pub fn batch_transitions(&self) -> usize {
        self.envs * self.rollout_steps
    }

    /// The minibatch size in effect (`batch / num_minibatches` when that is set).
    pub fn minibatch_size(&self) -> usize {
        self.batch_transitions()
            .checked_div(self.num_minibatches)
            .map_or(self.minibatch, |m| m.max(1))
    }

    /// The `env.*` overrides in force at `iteration` (stages whose start has been reached, in
    /// order).
    pub fn stage_overrides(&self, iteration: u64) -> Vec<String> {
        self.stages
            .iter()
            .filter(|s| iteration >= s.from_iteration)
            .flat_map(|s| s.set.iter().cloned())
            .collect()
    }

    /// Number of iterations to reach `total_transitions` (rounded up).
    pub fn iterations(&self) -> u64 {
        self.total_transitions
            .div_ceil(self.batch_transitions().max(1) as u64)
    }

    /// Checks sizes and ranges.
    pub fn validate(&self) -> Result<(), String> {
        if self.envs == 0 || self.rollout_steps == 0 || self.epochs == 0 {
            return Err(
                "train.envs, train.rollout_steps and train.epochs must be at least 1".into(),
            );
        }
        if self.num_minibatches > self.batch_transitions() {
            return Err(format!(
                "train.num_minibatches must be at most {} (envs × rollout_steps), got {}",
                self.batch_transitions(),
                self.num_minibatches
            ));
        }
        let [lo, hi] = self.std_bounds;
        if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
            return Err(format!(
                "train.std_bounds must satisfy 0 < min <= max, got [{lo}, {hi}]"
            ));
        }
        for (k, st) in self.stages.iter().enumerate() {
            for set in &st.set {
                let key = set.split_once('=').map_or(set.as_str(), |(k, _)| k).trim();
                if !key.starts_with("env.") || key == "env.driver" {
                    return Err(format!(
                        "train.stages[{k}]: `{set}` must override an env.* key other than env.driver"
                    ));
                }
            }
        }
        if self.num_minibatches == 0
            && (self.minibatch == 0 || self.minibatch > self.batch_transitions())
        {
            return Err(format!(
                "train.minibatch must be in 1..={} (envs × rollout_steps), got {}",
                self.batch_transitions(),
                self.minibatch
            ));
        }
        if self.actor_hidden.contains(&0) || self.critic_hidden.contains(&0) {
            return Err("train.actor_hidden / critic_hidden widths must be > 0".into());
        }
        for (name, v) in [
            ("learning_rate", self.learning_rate),
            ("kl_factor", self.kl_factor),
            ("adam_eps", self.adam_eps),
            ("reward_clip", self.reward_clip),
            ("clip", self.clip),
            ("value_clip", self.value_clip),
            ("max_grad_norm", self.max_grad_norm),
            ("init_std", self.init_std),
            ("obs_clip", self.obs_clip),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("train.{name} must be finite and > 0, got {v}"));
            }
        }
        for (name, v) in [("gamma", self.gamma), ("lambda", self.lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("train.{name} must be in [0, 1], got {v}"));
            }
        }
        let [lo, hi] = self.lr_bounds;
        if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
            return Err(format!(
                "train.lr_bounds must satisfy 0 < min <= max, got [{lo}, {hi}]"
            ));
        }
        if !(self.kl_target >= 0.0 && self.entropy_coef >= 0.0 && self.value_coef >= 0.0) {
            return Err("train.kl_target, entropy_coef and value_coef must be >= 0".into());
        }
        if !(self.kl_early_stop_factor >= 0.0 && self.kl_early_stop_factor.is_finite()) {
            return Err(format!(
                "train.kl_early_stop_factor must be >= 0 (0: no early stop), got {}",
                self.kl_early_stop_factor
            ));
        }
        if self.lr_schedule == LrSchedule::Adaptive && self.kl_target <= 0.0 {
            return Err("train.lr_schedule = \"adaptive\" needs train.kl_target > 0".into());
        }
        if self.checkpoint_every == 0 {
            return Err("train.checkpoint_every must be at least 1".into());
        }
        Ok(())
    }
}

/// The whole locoref configuration (a TOML file such as `configs/paper.toml`): the sections
/// the environment reads and the training recipe. It dereferences to its [`SimConfig`], so it
/// goes wherever the environment takes one.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LocorefConfig {
    /// Backbone, initialization, termination, environment, MPC+WBIC baseline, simulator.
    pub sim: SimConfig,
    /// The PPO training recipe.
    pub train: TrainConfig,
}

impl Deref for LocorefConfig {
    type Target = SimConfig;
    fn deref(&self) -> &SimConfig {
        &self.sim
    }
}

impl DerefMut for LocorefConfig {
    fn deref_mut(&mut self) -> &mut SimConfig {
        &mut self.sim
    }
}

/// The file's layout, borrowed: its sections in the order they have always been written.
#[derive(Serialize)]
struct FlatRef<'a> {
    controller: &'a locoref_control::ControllerConfig,
    init: &'a locoref_env::config::InitConfig,
    termination: &'a locoref_env::config::TerminationConfig,
    env: &'a locoref_env::config::EnvConfig,
    mpc_baseline: &'a locoref_env::config::MpcBaselineConfig,
    train: &'a TrainConfig,
    physics: &'a locoref_model::PhysicsConfig,
    #[serde(skip_serializing_if = "locoref_env::terrain::TerrainConfig::is_default")]
    terrain: &'a locoref_env::terrain::TerrainConfig,
}

/// The file's layout, owned (missing sections take their defaults; unknown keys are errors).
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct Flat {
    controller: locoref_control::ControllerConfig,
    init: locoref_env::config::InitConfig,
    termination: locoref_env::config::TerminationConfig,
    env: locoref_env::config::EnvConfig,
    mpc_baseline: locoref_env::config::MpcBaselineConfig,
    train: TrainConfig,
    physics: locoref_model::PhysicsConfig,
    terrain: locoref_env::terrain::TerrainConfig,
}

impl Serialize for LocorefConfig {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let c = &self.sim;
        FlatRef {
            controller: &c.controller,
            init: &c.init,
            termination: &c.termination,
            env: &c.env,
            mpc_baseline: &c.mpc_baseline,
            train: &self.train,
            physics: &c.physics,
            terrain: &c.terrain,
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for LocorefConfig {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let f = Flat::deserialize(d)?;
        Ok(LocorefConfig {
            sim: SimConfig {
                controller: f.controller,
                init: f.init,
                termination: f.termination,
                env: f.env,
                mpc_baseline: f.mpc_baseline,
                physics: f.physics,
                terrain: f.terrain,
            },
            train: f.train,
        })
    }
}

/// `train.recipe=...` as an override: a recipe switch resets every part of `[train]` to that
/// recipe's preset (keeping sizes, horizon, threads and checkpointing); later values win.
fn recipe_switch(key: &str, value: &toml::Value, table: &mut toml::Table) -> Result<bool, String> {
    if key != "train.recipe" {
        return Ok(false);
    }
    let recipe: Recipe = value
        .clone()
        .try_into()
        .map_err(|e| format!("override `{key}`: {e}"))?;
    let mut preset = TrainConfig::preset(recipe);
    if let Some(Ok(cur)) = table
        .get("envs")
        .map(|_| toml::Value::Table(table.clone()).try_into::<TrainConfig>())
    {
        preset.envs = cur.envs;
        preset.rollout_steps = cur.rollout_steps;
        preset.epochs = cur.epochs;
        preset.minibatch = cur.minibatch;
        preset.total_transitions = cur.total_transitions;
        preset.checkpoint_every = cur.checkpoint_every;
        preset.keep_checkpoints = cur.keep_checkpoints;
        preset.threads = cur.threads;
    }
    if let Ok(toml::Value::Table(t)) = toml::Value::try_from(preset) {
        *table = t;
    }
    Ok(true)
}

impl LocorefConfig {
    /// Parses a TOML configuration; unknown keys are errors that name the key.
    ///
    /// `[train] recipe = "..."` makes that recipe's preset the defaults of the other `[train]`
    /// keys (those given explicitly still win).
    pub fn from_toml_str(text: &str) -> Result<Self, String> {
        let mut root: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        if let Some(toml::Value::Table(train)) = root.get_mut("train") {
            if let Some(r) = train.get("recipe") {
                let recipe: Recipe = r
                    .clone()
                    .try_into()
                    .map_err(|e| format!("train.recipe: {e}"))?;
                let mut merged = match toml::Value::try_from(TrainConfig::preset(recipe)) {
                    Ok(toml::Value::Table(t)) => t,
                    _ => return Err("cannot serialize the train preset".into()),
                };
                merged.extend(std::mem::take(train));
                *train = merged;
            }
        }
        let cfg: Self = root
            .try_into()
            .map_err(|e: toml::de::Error| e.to_string())?;
        cfg.controller.gait.validate()?;
        cfg.controller.ground.validate()?;
        cfg.env.validate()?;
        cfg.mpc_baseline.mpc.validate()?;
        cfg.train.validate()?;
        cfg.physics.validate()?;
        cfg.terrain.validate()?;
        if !cfg.train.stages.is_empty() {
            // every stage's overrides must name real keys and give valid values
            let mut plain = cfg.clone();
            plain.train.stages.clear();
            plain
                .with_overrides(&cfg.train.stage_overrides(u64::MAX))
                .map_err(|e| format!("train.stages: {e}"))?;
        }
        Ok(cfg)
    }

    /// Applies `key.path=value` overrides (TOML values; a bare word is read as a string),
    /// e.g. `train.envs=64` or `env.ablations=["force"]`, and re-validates. Errors name the key.
    pub fn with_overrides(&self, sets: &[String]) -> Result<Self, String> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let text = overridden_toml(self, sets, &recipe_switch)?;
        Self::from_toml_str(&text).map_err(|e| format!("after overrides {sets:?}: {e}"))
    }

    /// The joint-space RL baseline's recipe (`configs/jointspace.toml`, built in).
    pub fn jointspace_recipe() -> Self {
        Self::from_toml_str(include_str!("../../../configs/jointspace.toml"))
            .expect("configs/jointspace.toml is valid")
    }

    /// Loads a TOML configuration file.
    pub fn load(path: &Path) -> Result<Self, String> {
        load_with(path, Self::from_toml_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use locoref_env::config::ActionGroup;

    #[test]
    fn paper_toml_equals_the_defaults_and_serializes_in_the_file_order() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper.toml");
        let cfg = LocorefConfig::load(&path).unwrap();
        assert_eq!(cfg, LocorefConfig::default());
        assert_eq!(cfg.controller.planner.p_max, 0.30);
        assert_eq!(cfg.train.envs, 256);
        let text = toml::to_string(&cfg).unwrap();
        let order: Vec<usize> = [
            "[controller",
            "[init]",
            "[termination]",
            "[env",
            "[mpc_baseline",
            "[train]",
            "[physics]",
        ]
        .iter()
        .map(|h| text.find(h).unwrap_or_else(|| panic!("{h} missing")))
        .collect();
        assert!(order.windows(2).all(|w| w[0] < w[1]), "{order:?}");
        assert_eq!(LocorefConfig::from_toml_str(&text).unwrap(), cfg);
        let json = serde_json::to_value(&cfg).unwrap();
        assert_eq!(serde_json::from_value::<LocorefConfig>(json).unwrap(), cfg);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let e = LocorefConfig::from_toml_str("[controller.wbic]\nmuu = 0.4\n").unwrap_err();
        assert!(e.contains("muu"), "{e}");
        let e = LocorefConfig::from_toml_str("[train]\nenvz = 4\n").unwrap_err();
        assert!(e.contains("envz"), "{e}");
        let e = LocorefConfig::from_toml_str("[bogus]\nx = 1\n").unwrap_err();
        assert!(e.contains("bogus"), "{e}");
    }

    #[test]
    fn overrides_set_values_and_name_bad_keys() {
        let base = LocorefConfig::default();
        let c = base
            .with_overrides(&[
                "train.envs=64".into(),
                "train.learning_rate = 3e-4".into(),
                "env.ablations=[\"force\"]".into(),
            ])
            .unwrap();
        assert_eq!(c.train.envs, 64);
        assert_eq!(c.train.learning_rate, 3e-4);
        assert_eq!(c.env.ablations, vec![ActionGroup::Force]);
        let e = base.with_overrides(&["train.envz=3".into()]).unwrap_err();
        assert!(e.contains("envz"), "{e}");
        let e = base.with_overrides(&["train.envs=0".into()]).unwrap_err();
        assert!(e.contains("train.envs"), "{e}");
        let e = base.with_overrides(&["nonsense".into()]).unwrap_err();
        assert!(e.contains("key.path=value"), "{e}");
        assert_eq!(base.train.iterations(), 649);
        let r = base
            .with_overrides(&["train.recipe=\"rsl_rl\"".into()])
            .unwrap();
        assert_eq!(r.train, {
            let mut p = TrainConfig::preset(Recipe::RslRl);
            p.envs = 256;
            p.rollout_steps = 512;
            p.epochs = 10;
            p.minibatch = base.train.minibatch;
            p.total_transitions = base.train.total_transitions;
            p.checkpoint_every = base.train.checkpoint_every;
            p.keep_checkpoints = base.train.keep_checkpoints;
            p.threads = base.train.threads;
            p
        });
    }

    #[test]
    fn the_joint_space_file_is_its_recipe() {
        let t = &LocorefConfig::jointspace_recipe().train;
        assert_eq!(
            (t.envs, t.rollout_steps, t.epochs, t.num_minibatches),
            (4096, 24, 5, 4)
        );
        assert_eq!(t.minibatch_size(), 24576);
        assert_eq!(t.iterations(), 2000);
        assert_eq!(t.actor_hidden, vec![512, 256, 128]);
        assert!(!t.bound_std && !t.obs_normalization);
        assert_eq!(t.stage_overrides(1499), Vec::<String>::new());
        assert_eq!(t.stage_overrides(1500).len(), 2);
    }
}
