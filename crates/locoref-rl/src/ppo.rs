//! Pure PPO math: GAE with terminated / truncated handling, a diagonal Gaussian
//! policy with bounded state-independent std, clipped surrogate and value losses
//! with gradients w.r.t. network outputs, Gaussian KL, and the adaptive-LR rule.
//!
//! Nothing here depends on a network implementation: callers forward their
//! actor / critic, call [`ppo_loss`], and backpropagate the returned output
//! gradients through [`crate::Network::backward`].

use crate::config::ValueLoss;
use serde::{Deserialize, Serialize};

/// ln(2π)/2.
const HALF_LN_2PI: f32 = 0.918_938_5;

/// Lower bound on the policy std (issue recipe).
pub const STD_MIN: f32 = 0.05;
/// Upper bound on the policy std (issue recipe).
pub const STD_MAX: f32 = 0.30;

/// One rollout of `T` steps × `N` envs, all buffers row-major `[T × N]` (index `t·N + i`).
#[derive(Clone, Copy, Debug)]
pub struct Rollout<'a> {
    /// Number of steps `T`.
    pub steps: usize,
    /// Number of environments `N`.
    pub envs: usize,
    /// Reward received after the action at `(t, i)`.
    pub rewards: &'a [f32],
    /// Critic value `V(s_t)` of the observation the action was taken from.
    pub values: &'a [f32],
    /// Episode ended by a true termination (fall): no bootstrap.
    pub terminated: &'a [bool],
    /// Episode ended by the time limit: bootstrap from `final_values`.
    pub truncated: &'a [bool],
    /// `V(s_final)` of the pre-reset final observation; only read where `truncated`
    /// is set (and `terminated` is not).
    pub final_values: &'a [f32],
    /// `V(s_T)` of the observation after the last step, length `N` (bootstraps
    /// episodes that are still running at the end of the rollout).
    pub last_values: &'a [f32],
}

/// Generalized advantage estimation; writes `advantages` and `returns` (= adv + V), `[T × N]`.
///
/// Per step: terminated → `δ = r − V` and the trace is cut; truncated →
/// `δ = r + γ·V(s_final) − V` and the trace is cut (the next row belongs to a new
/// episode); otherwise `δ = r + γ·V_next − V` and `A = δ + γλ·A_next`.
pub fn gae(ro: &Rollout<'_>, gamma: f32, lambda: f32, advantages: &mut [f32], returns: &mut [f32]) {
    let (t_n, n) = (ro.steps, ro.envs);
    let len = t_n * n;
    for (name, l) in [
        ("rewards", ro.rewards.len()),
        ("values", ro.values.len()),
        ("terminated", ro.terminated.len()),
        ("truncated", ro.truncated.len()),
        ("final_values", ro.final_values.len()),
        ("advantages", advantages.len()),
        ("returns", returns.len()),
    ] {
        assert_eq!(l, len, "{name} must have T·N = {len} entries");
    }
    assert_eq!(ro.last_values.len(), n, "last_values must have N entries");
    for i in 0..n {
        let mut next_adv = 0.0f32;
        let mut next_value = ro.last_values[i];
        for t in (0..t_n).rev() {
            let k = t * n + i;
            let v = ro.values[k];
            let adv = if ro.terminated[k] {
                ro.rewards[k] - v
            } else if ro.truncated[k] {
                ro.rewards[k] + gamma * ro.final_values[k] - v
            } else {
                ro.rewards[k] + gamma * next_value - v + gamma * lambda * next_adv
            };
            advantages[k] = adv;
            returns[k] = adv + v;
            next_adv = adv;
            next_value = v;
        }
    }
}

/// Normalize advantages in place to zero mean and unit (population) std (+1e-8).
pub fn normalize_advantages(adv: &mut [f32]) {
    if adv.is_empty() {
        return;
    }
    let n = adv.len() as f64;
    let mean = adv.iter().map(|&a| a as f64).sum::<f64>() / n;
    let var = adv.iter().map(|&a| (a as f64 - mean).powi(2)).sum::<f64>() / n;
    let inv = 1.0 / (var.sqrt() + 1e-8);
    for a in adv.iter_mut() {
        *a = ((*a as f64 - mean) * inv) as f32;
    }
}

/// The band the policy std is held in, as [ln σ_min, ln σ_max]: the paper's [0.05, 0.30], or
/// unbounded (the joint-space recipe's init std 1.0 without bounds).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StdBand {
    /// ln σ_min.
    pub ln_min: f32,
    /// ln σ_max.
    pub ln_max: f32,
}

impl StdBand {
    /// The paper's band [0.05, 0.30].
    pub fn paper() -> Self {
        Self::new(STD_MIN, STD_MAX)
    }

    /// No bound (ln σ ∈ ℝ).
    pub fn unbounded() -> Self {
        StdBand {
            ln_min: f32::NEG_INFINITY,
            ln_max: f32::INFINITY,
        }
    }

    /// The band [min, max] (std, not log).
    pub fn new(min: f32, max: f32) -> Self {
        StdBand {
            ln_min: min.ln(),
            ln_max: max.ln(),
        }
    }

    /// Effective log-std: the raw parameter hard-clamped into the band. The gradient w.r.t.
    /// the raw parameter is zero outside it ([`StdBand::grad_mask`]); pair it with
    /// [`StdBand::project`] after each optimizer step so the raw parameter never drifts out
    /// (and stalls).
    pub fn effective(&self, raw: f32) -> f32 {
        raw.clamp(self.ln_min, self.ln_max)
    }

    /// d effective / d raw: 1 inside the band (inclusive), 0 outside.
    pub fn grad_mask(&self, raw: f32) -> f32 {
        if (self.ln_min..=self.ln_max).contains(&raw) {
            1.0
        } else {
            0.0
        }
    }

    /// Clamps raw log-std parameters into the band in place.
    pub fn project(&self, raw: &mut [f32]) {
        for r in raw.iter_mut() {
            *r = self.effective(*r);
        }
    }
}

impl Default for StdBand {
    fn default() -> Self {
        Self::paper()
    }
}

/// Effective log-std in the paper's band ([`StdBand::effective`] of [`StdBand::paper`]).
pub fn effective_log_std(raw: f32) -> f32 {
    StdBand::paper().effective(raw)
}

/// d effective_log_std / d raw in the paper's band: 1 inside (inclusive), 0 outside.
pub fn log_std_grad_mask(raw: f32) -> f32 {
    StdBand::paper().grad_mask(raw)
}

/// Clamp raw log-std parameters into the paper's band in place.
pub fn project_log_std(raw: &mut [f32]) {
    StdBand::paper().project(raw)
}

/// Log-density of `action` under the diagonal Gaussian `N(mean, exp(log_std)²)`.
pub fn gaussian_log_prob(action: &[f32], mean: &[f32], log_std: &[f32]) -> f32 {
    assert!(action.len() == mean.len() && mean.len() == log_std.len());
    let mut s = 0.0f32;
    for ((&a, &m), &ls) in action.iter().zip(mean).zip(log_std) {
        let z = (a - m) * (-ls).exp();
        s += -0.5 * z * z - ls - HALF_LN_2PI;
    }
    s
}

/// Sample `[B × A]` actions from `N(mean, σ²)` with σ = exp(effective log-std)
/// (Box–Muller normals), writing per-row log-probs into `log_prob` (`[B]`).
/// Actions are not clamped to [-1, 1]; the environment decodes / clamps them.
pub fn sample_gaussian<R: rand::Rng + ?Sized>(
    mean: &[f32],
    log_std_raw: &[f32],
    rng: &mut R,
    actions: &mut [f32],
    log_prob: &mut [f32],
) {
    sample_gaussian_in(StdBand::paper(), mean, log_std_raw, rng, actions, log_prob)
}

/// [`sample_gaussian`] with the std held in `band`.
pub fn sample_gaussian_in<R: rand::Rng + ?Sized>(
    band: StdBand,
    mean: &[f32],
    log_std_raw: &[f32],
    rng: &mut R,
    actions: &mut [f32],
    log_prob: &mut [f32],
) {
    let a = log_std_raw.len();
    assert!(a > 0 && mean.len() % a == 0, "mean must be [B × A]");
    assert_eq!(actions.len(), mean.len(), "actions");
    assert_eq!(log_prob.len(), mean.len() / a, "log_prob");
    let ls: Vec<f32> = log_std_raw.iter().map(|&r| band.effective(r)).collect();
    let norm_const: f32 = ls.iter().map(|&l| -l - HALF_LN_2PI).sum();
    for ((mu, act), lp) in mean
        .chunks_exact(a)
        .zip(actions.chunks_exact_mut(a))
        .zip(log_prob.iter_mut())
    {
        let mut quad = 0.0f32;
        let mut j = 0;
        while j < a {
            // Box–Muller: two independent standard normals per pair of uniforms
            let u1: f32 = 1.0 - rng.random::<f32>(); // (0, 1]
            let u2: f32 = rng.random::<f32>();
            let r = (-2.0 * u1.ln()).sqrt();
            let th = 2.0 * std::f32::consts::PI * u2;
            for z in [r * th.cos(), r * th.sin()] {
                if j < a {
                    act[j] = mu[j] + z * ls[j].exp();
                    quad += z * z;
                    j += 1;
                }
            }
        }
        *lp = norm_const - 0.5 * quad;
    }
}

/// Entropy of a diagonal Gaussian with the given log-stds: Σ (½ + ½ln2π + log σ).
pub fn gaussian_entropy(log_std: &[f32]) -> f32 {
    log_std.iter().map(|&ls| 0.5 + HALF_LN_2PI + ls).sum()
}

/// Mean over the batch of KL(old ‖ new) for diagonal Gaussians, rows `[B × A]`.
///
/// Per dim: `ln(σn/σo) + (σo² − σn²) / (2σn²) + (μo − μn)² / (2σn²)`, accumulated in f64. This
/// form (rather than `(σo² + Δμ²)/(2σn²) − ½`) keeps tiny mean changes visible: in f32,
/// `σo² + Δμ²` rounds to `σo²` once |Δμ| < 1e-4·σ, the KL came out exactly 0 and the
/// adaptive rate could never grow again.
pub fn gaussian_kl_mean(
    old_mean: &[f32],
    old_log_std: &[f32],
    new_mean: &[f32],
    new_log_std: &[f32],
) -> f32 {
    let a = old_log_std.len();
    assert_eq!(new_log_std.len(), a);
    assert_eq!(old_mean.len(), new_mean.len());
    assert!(a > 0 && old_mean.len() % a == 0);
    let b = old_mean.len() / a;
    if b == 0 {
        return 0.0;
    }
    // the std part does not depend on the row
    let mut std_part = 0.0f64;
    let mut inv_2vn = vec![0.0f64; a];
    for j in 0..a {
        let (lo, ln) = (old_log_std[j] as f64, new_log_std[j] as f64);
        let (vo, vn) = ((2.0 * lo).exp(), (2.0 * ln).exp());
        std_part += ln - lo + (vo - vn) / (2.0 * vn);
        inv_2vn[j] = 1.0 / (2.0 * vn);
    }
    let mut total = std_part * b as f64;
    for (om, nm) in old_mean.chunks_exact(a).zip(new_mean.chunks_exact(a)) {
        for j in 0..a {
            let d = (om[j] - nm[j]) as f64;
            total += d * d * inv_2vn[j];
        }
    }
    (total / b as f64) as f32
}

/// PPO loss coefficients.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct PpoCoefs {
    /// Surrogate ratio clip ε (recipe 0.1).
    pub clip: f32,
    /// Value clip around the old value (recipe 0.2; `f32::INFINITY` disables it).
    pub value_clip: f32,
    /// Weight of the value loss in the total loss (rsl_rl default 1.0).
    pub value_coef: f32,
    /// Weight of the entropy bonus (recipe 0.05).
    pub entropy_coef: f32,
    /// Form of the clipped value loss (SB3's clipped prediction or rsl_rl's max).
    pub value_loss: ValueLoss,
    /// The band the policy std is held in.
    pub std_band: StdBand,
}

impl Default for PpoCoefs {
    /// The issue recipe: clip 0.1, value clip 0.2, value coef 1.0, entropy coef 0.05.
    fn default() -> Self {
        PpoCoefs {
            clip: 0.1,
            value_clip: 0.2,
            value_coef: 1.0,
            entropy_coef: 0.05,
            value_loss: ValueLoss::MaxClipped,
            std_band: StdBand::paper(),
        }
    }
}

/// One minibatch of stored rollout data plus fresh network outputs (rows `[B × A]`).
#[derive(Clone, Copy, Debug)]
pub struct PpoBatch<'a> {
    /// Actor output means `[B × A]` from the current network.
    pub mean: &'a [f32],
    /// Raw (unclamped) log-std parameters `[A]`.
    pub log_std_raw: &'a [f32],
    /// Critic outputs `[B]` from the current network.
    pub values: &'a [f32],
    /// Actions taken `[B × A]` (as sampled, before any env-side clamping).
    pub actions: &'a [f32],
    /// Log-probs of `actions` under the rollout policy `[B]`.
    pub old_log_prob: &'a [f32],
    /// Critic values at rollout time `[B]`.
    pub old_values: &'a [f32],
    /// Advantages `[B]` (normalized by the caller if desired).
    pub advantages: &'a [f32],
    /// GAE returns `[B]`.
    pub returns: &'a [f32],
}

/// Gradient buffers written by [`ppo_loss`] (gradients of the *total* loss).
#[derive(Debug)]
pub struct PpoGrads<'a> {
    /// d loss / d mean, `[B × A]`.
    pub mean: &'a mut [f32],
    /// d loss / d raw log-std, `[A]` (already masked by the clamp).
    pub log_std: &'a mut [f32],
    /// d loss / d value, `[B]`.
    pub values: &'a mut [f32],
}

/// Scalar diagnostics of one [`ppo_loss`] evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PpoLossStats {
    /// Clipped surrogate loss `−mean(min(rA, clip(r)A))`.
    pub surrogate: f32,
    /// Clipped value loss `mean(max((v−R)², (v_clip−R)²))`.
    pub value: f32,
    /// Mean policy entropy.
    pub entropy: f32,
    /// `surrogate + value_coef·value − entropy_coef·entropy`.
    pub total: f32,
    /// Fraction of samples whose ratio lies outside `[1−ε, 1+ε]`.
    pub clip_fraction: f32,
    /// SB3's approximate KL(old ‖ new): mean of `(r − 1) − ln r` over the samples.
    pub approx_kl: f32,
    /// Fraction of samples whose value change `|v − v_old|` exceeds the value clip.
    pub value_clip_fraction: f32,
}

/// Clipped-surrogate PPO loss and its gradients w.r.t. the actor means, the raw log-std
/// parameters and the critic values; the value loss in the form `c.value_loss` selects.
pub fn ppo_loss(b: &PpoBatch<'_>, c: &PpoCoefs, g: &mut PpoGrads<'_>) -> PpoLossStats {
    let a = b.log_std_raw.len();
    let n = b.values.len();
    assert!(a > 0 && n > 0);
    assert_eq!(b.mean.len(), n * a, "mean");
    assert_eq!(b.actions.len(), n * a, "actions");
    for (name, l) in [
        ("old_log_prob", b.old_log_prob.len()),
        ("old_values", b.old_values.len()),
        ("advantages", b.advantages.len()),
        ("returns", b.returns.len()),
        ("grad values", g.values.len()),
    ] {
        assert_eq!(l, n, "{name} must have B = {n} entries");
    }
    assert_eq!(g.mean.len(), n * a, "grad mean");
    assert_eq!(g.log_std.len(), a, "grad log_std");

    let ls: Vec<f32> = b
        .log_std_raw
        .iter()
        .map(|&r| c.std_band.effective(r))
        .collect();
    let inv_var: Vec<f32> = ls.iter().map(|&l| (-2.0 * l).exp()).collect();
    let inv_n = 1.0 / n as f32;
    g.log_std.fill(0.0);
    let (mut surr, mut vloss, mut clipped) = (0.0f64, 0.0f64, 0usize);
    let (mut approx_kl, mut v_clipped) = (0.0f64, 0usize);
    for k in 0..n {
        let mu = &b.mean[k * a..(k + 1) * a];
        let act = &b.actions[k * a..(k + 1) * a];
        let logp = gaussian_log_prob(act, mu, &ls);
        let log_ratio = logp - b.old_log_prob[k];
        let ratio = log_ratio.exp();
        approx_kl += (ratio as f64 - 1.0) - log_ratio as f64;
        let adv = b.advantages[k];
        let s1 = ratio * adv;
        let s2 = ratio.clamp(1.0 - c.clip, 1.0 + c.clip) * adv;
        if ratio < 1.0 - c.clip || ratio > 1.0 + c.clip {
            clipped += 1;
        }
        surr -= s1.min(s2) as f64;
        // d(−min)/d logp: −r·A when the unclipped branch is active, else 0.
        let dlogp = if s1 <= s2 { -adv * ratio * inv_n } else { 0.0 };
        let gm = &mut g.mean[k * a..(k + 1) * a];
        for j in 0..a {
            let d = act[j] - mu[j];
            gm[j] = dlogp * d * inv_var[j];
            g.log_std[j] += dlogp * (d * d * inv_var[j] - 1.0);
        }
        // value loss
        let (v, vo, ret) = (b.values[k], b.old_values[k], b.returns[k]);
        let dv = (v - vo).clamp(-c.value_clip, c.value_clip);
        let vc = vo + dv;
        let inside = (v - vo).abs() <= c.value_clip;
        if !inside {
            v_clipped += 1;
        }
        let dval = match c.value_loss {
            ValueLoss::MaxClipped => {
                let (l1, l2) = ((v - ret).powi(2), (vc - ret).powi(2));
                vloss += l1.max(l2) as f64;
                if l1 >= l2 || inside {
                    2.0 * (v - ret) * inv_n
                } else {
                    0.0
                }
            }
            ValueLoss::ClippedPrediction => {
                // SB3: mse(R, v_old + clip(v − v_old)); no gradient once the change is clipped
                vloss += ((vc - ret) as f64).powi(2);
                if inside {
                    2.0 * (vc - ret) * inv_n
                } else {
                    0.0
                }
            }
        };
        g.values[k] = c.value_coef * dval;
    }
    // entropy bonus: d(−coef·H)/d ls_j = −coef (state-independent std)
    for j in 0..a {
        g.log_std[j] = (g.log_std[j] - c.entropy_coef) * c.std_band.grad_mask(b.log_std_raw[j]);
    }
    let surrogate = (surr / n as f64) as f32;
    let value = (vloss / n as f64) as f32;
    let entropy = gaussian_entropy(&ls);
    PpoLossStats {
        surrogate,
        value,
        entropy,
        total: surrogate + c.value_coef * value - c.entropy_coef * entropy,
        clip_fraction: clipped as f32 / n as f32,
        approx_kl: (approx_kl / n as f64) as f32,
        value_clip_fraction: v_clipped as f32 / n as f32,
    }
}

/// Normalizes the advantages of one minibatch in place to zero mean and unit sample std
/// (`(A − mean) / (std + 1e-8)`, std with n − 1 as PyTorch's `Tensor.std`: SB3's per-minibatch
/// normalization). A single sample is only centred.
pub fn normalize_minibatch_advantages(adv: &mut [f32]) {
    let (mean, inv) = minibatch_advantage_moments(adv.iter().copied());
    for a in adv.iter_mut() {
        *a = ((*a as f64 - mean) * inv) as f32;
    }
}

/// Mean and `1 / (sample std + 1e-8)` of a minibatch's advantages (1 for fewer than two).
pub fn minibatch_advantage_moments(adv: impl Iterator<Item = f32> + Clone) -> (f64, f64) {
    let (mut n, mut sum) = (0usize, 0.0f64);
    for a in adv.clone() {
        n += 1;
        sum += a as f64;
    }
    if n == 0 {
        return (0.0, 1.0);
    }
    let mean = sum / n as f64;
    if n < 2 {
        return (mean, 1.0);
    }
    let var = adv.map(|a| (a as f64 - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, 1.0 / (var.sqrt() + 1e-8))
}

/// SB3's early-stop rule for `target_kl`: true when a minibatch's approximate KL exceeds
/// `factor`·`target` (the minibatch's step and the update's remaining epochs are skipped).
/// `factor` or `target` 0 disables it; a non-finite KL always stops.
pub fn kl_early_stop(approx_kl: f32, target: f32, factor: f32) -> bool {
    if target <= 0.0 || factor <= 0.0 {
        return false;
    }
    !approx_kl.is_finite() || approx_kl > factor * target
}

/// Explained variance of the critic over a rollout: `1 − Var(R − V) / Var(R)` (SB3's
/// diagnostic; 1 is a perfect critic, 0 no better than the mean, `None` when `Var(R)` = 0).
pub fn explained_variance(values: &[f32], returns: &[f32]) -> Option<f64> {
    assert_eq!(values.len(), returns.len());
    let n = returns.len();
    if n == 0 {
        return None;
    }
    let mean = |it: &mut dyn Iterator<Item = f64>| it.sum::<f64>() / n as f64;
    let mr = mean(&mut returns.iter().map(|&r| r as f64));
    let vr = mean(&mut returns.iter().map(|&r| (r as f64 - mr).powi(2)));
    let md = mean(&mut returns.iter().zip(values).map(|(&r, &v)| (r - v) as f64));
    let vd = mean(
        &mut returns
            .iter()
            .zip(values)
            .map(|(&r, &v)| ((r - v) as f64 - md).powi(2)),
    );
    (vr > 0.0).then(|| 1.0 - vd / vr)
}

/// SB3 `VecNormalize`'s reward scaling: the running variance of each environment's discounted
/// return `G ← γ·G + r` (reset at episode ends) scales rewards to `clip(r / √(Var G + ε), ±c)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardNormalizer {
    /// Running statistics of the discounted returns of all environments.
    pub stats: crate::normalize::RunningMeanStd,
    /// Discount γ of the tracked return.
    pub gamma: f64,
    /// Clip of the normalized reward.
    pub clip: f64,
    /// Per-environment discounted return so far (not checkpointed: episodes restart).
    #[serde(skip)]
    returns: Vec<f64>,
}

impl RewardNormalizer {
    /// Fresh statistics for `envs` environments.
    pub fn new(envs: usize, gamma: f64, clip: f64) -> Self {
        RewardNormalizer {
            stats: crate::normalize::RunningMeanStd::new(1, f32::MAX),
            gamma,
            clip,
            returns: vec![0.0; envs],
        }
    }

    /// Resizes the per-environment returns (after loading statistics from a checkpoint).
    pub fn with_envs(mut self, envs: usize) -> Self {
        self.returns = vec![0.0; envs];
        self
    }

    /// The scale `1 / √(Var G + 1e-8)` applied to rewards.
    pub fn scale(&self) -> f64 {
        1.0 / (self.stats.variance()[0] + 1e-8).sqrt()
    }

    /// One step of all environments: updates the returns and their statistics with the raw
    /// `rewards`, writes the normalized rewards to `out`, and resets the returns of the
    /// environments whose episode ended (`done`).
    pub fn step(&mut self, rewards: &[f32], done: &[bool], out: &mut [f32]) {
        assert_eq!(
            rewards.len(),
            self.returns.len(),
            "one reward per environment"
        );
        assert!(done.len() == rewards.len() && out.len() == rewards.len());
        // batch moments of the updated returns, merged into the running statistics (Chan)
        let n = rewards.len() as f64;
        let mut sum = 0.0;
        for (g, &r) in self.returns.iter_mut().zip(rewards) {
            *g = self.gamma * *g + r as f64;
            sum += *g;
        }
        let mean = sum / n.max(1.0);
        let m2: f64 = self.returns.iter().map(|g| (g - mean).powi(2)).sum();
        let st = &mut self.stats;
        if n > 0.0 {
            let tot = st.count + n;
            let d = mean - st.mean[0];
            st.mean[0] += d * n / tot;
            st.m2[0] += m2 + d * d * st.count * n / tot;
            st.count = tot;
        }
        let s = self.scale();
        for ((o, &r), (g, &d)) in out
            .iter_mut()
            .zip(rewards)
            .zip(self.returns.iter_mut().zip(done))
        {
            *o = (r as f64 * s).clamp(-self.clip, self.clip) as f32;
            if d {
                *g = 0.0;
            }
        }
    }
}

/// rsl_rl-style adaptive learning-rate rule driven by the mean KL.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct KlSchedule {
    /// Desired KL (recipe 0.01).
    pub target: f32,
    /// Multiplicative step (1.5).
    pub factor: f32,
    /// Lower LR bound (rsl_rl: 1e-5, the recipe's starting rate).
    pub min_lr: f32,
    /// Upper LR bound (1e-2, as in rsl_rl).
    pub max_lr: f32,
}

impl Default for KlSchedule {
    /// Target 0.01, factor 1.5, LR bounded to rsl_rl's [1e-5, 1e-2].
    fn default() -> Self {
        KlSchedule {
            target: 0.01,
            factor: 1.5,
            min_lr: 1e-5,
            max_lr: 1e-2,
        }
    }
}

impl KlSchedule {
    /// New LR: `lr/factor` if `kl > 2·target`, `lr·factor` if `0 < kl < target/2`,
    /// else unchanged; always clamped to `[min_lr, max_lr]`. Non-finite KL divides.
    pub fn update(&self, lr: f32, kl: f32) -> f32 {
        let new = if !kl.is_finite() || kl > 2.0 * self.target {
            lr / self.factor
        } else if kl > 0.0 && kl < 0.5 * self.target {
            lr * self.factor
        } else {
            lr
        };
        new.clamp(self.min_lr, self.max_lr)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    #[test]
    fn gae_hand_computed_with_termination_and_truncation() {
        // N = 2 envs, T = 4. γ = 0.5, λ = 0.5 for easy arithmetic.
        // env 0: step 1 terminated; env 1: step 2 truncated (V_final = 10).
        let (t, n) = (4, 2);
        let rewards = [1.0, 2.0, 1.0, 2.0, 1.0, 2.0, 1.0, 2.0];
        let values = [0.5, 1.0, 0.5, 1.0, 0.5, 1.0, 0.5, 1.0];
        let mut terminated = [false; 8];
        let mut truncated = [false; 8];
        terminated[2] = true; // (t=1, i=0)
        truncated[5] = true; // (t=2, i=1)
        let mut final_values = [0.0; 8];
        final_values[5] = 10.0;
        let last_values = [4.0, 6.0];
        let ro = Rollout {
            steps: t,
            envs: n,
            rewards: &rewards,
            values: &values,
            terminated: &terminated,
            truncated: &truncated,
            final_values: &final_values,
            last_values: &last_values,
        };
        let (mut adv, mut ret) = ([0.0f32; 8], [0.0f32; 8]);
        gae(&ro, 0.5, 0.5, &mut adv, &mut ret);
        // env 0 (r=1, V=0.5):
        // t3: δ = 1 + 0.5·4 − 0.5 = 2.5; A3 = 2.5
        // t2: δ = 1 + 0.5·0.5 − 0.5 = 0.75; A2 = 0.75 + 0.25·2.5 = 1.375
        // t1: terminated: A1 = 1 − 0.5 = 0.5
        // t0: δ = 1 + 0.25 − 0.5 = 0.75; A0 = 0.75 + 0.25·0.5 = 0.875
        // env 1 (r=2, V=1):
        // t3: δ = 2 + 3 − 1 = 4; A3 = 4
        // t2: truncated: A2 = 2 + 0.5·10 − 1 = 6
        // t1: δ = 2 + 0.5 − 1 = 1.5; A1 = 1.5 + 0.25·6 = 3
        // t0: δ = 1.5; A0 = 1.5 + 0.25·3 = 2.25
        let expect = [0.875, 2.25, 0.5, 3.0, 1.375, 6.0, 2.5, 4.0];
        for k in 0..8 {
            assert!(
                close(adv[k], expect[k], 1e-6),
                "adv[{k}] {} vs {}",
                adv[k],
                expect[k]
            );
            assert!(close(ret[k], expect[k] + values[k], 1e-6));
        }
    }

    #[test]
    fn gae_terminated_wins_over_truncated() {
        let ro = Rollout {
            steps: 1,
            envs: 1,
            rewards: &[1.0],
            values: &[0.25],
            terminated: &[true],
            truncated: &[true],
            final_values: &[100.0],
            last_values: &[100.0],
        };
        let (mut a, mut r) = ([0.0], [0.0]);
        gae(&ro, 0.995, 0.97, &mut a, &mut r);
        assert_eq!(a[0], 0.75);
        assert_eq!(r[0], 1.0);
    }

    #[test]
    fn normalize_advantages_zero_mean_unit_std() {
        let mut a = [1.0f32, 2.0, 3.0, 4.0];
        normalize_advantages(&mut a);
        let m: f32 = a.iter().sum::<f32>() / 4.0;
        let v: f32 = a.iter().map(|x| x * x).sum::<f32>() / 4.0;
        assert!(m.abs() < 1e-6 && (v - 1.0).abs() < 1e-5);
    }

    #[test]
    fn log_prob_and_entropy_closed_forms() {
        // 1-D: N(0.3 | 0.1, 0.2²): −½(1)² − ln 0.2 − ½ln2π
        let lp = gaussian_log_prob(&[0.3], &[0.1], &[0.2f32.ln()]);
        let expect = -0.5 - 0.2f64.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((lp as f64 - expect).abs() < 1e-6);
        // 2-D sums per dim
        let ls = [0.1f32.ln(), 0.25f32.ln()];
        let lp2 = gaussian_log_prob(&[0.0, 1.0], &[0.2, 0.5], &ls);
        let e2 =
            -0.5 * 4.0 - 0.1f64.ln() - 0.5 * 4.0 - 0.25f64.ln() - (2.0 * std::f64::consts::PI).ln();
        assert!((lp2 as f64 - e2).abs() < 1e-5, "{lp2} vs {e2}");
        // entropy: ½ ln(2πe σ²) per dim
        let h = gaussian_entropy(&ls);
        let eh: f64 = [0.1f64, 0.25]
            .iter()
            .map(|s| 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E * s * s).ln())
            .sum();
        assert!((h as f64 - eh).abs() < 1e-6);
    }

    #[test]
    fn sampling_moments_and_log_prob_consistent() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (b, a) = (20_000usize, 3usize);
        let mut mean = vec![0.0f32; b * a];
        for row in mean.chunks_exact_mut(a) {
            row.copy_from_slice(&[0.2, -0.1, 0.0]);
        }
        let raw = [0.1f32.ln(), 0.25f32.ln(), 5.0]; // last clamps to σ = 0.30
        let (mut act, mut lp) = (vec![0.0; b * a], vec![0.0; b]);
        sample_gaussian(&mean, &raw, &mut rng, &mut act, &mut lp);
        for (j, (&m, &s)) in [0.2f32, -0.1, 0.0]
            .iter()
            .zip(&[0.1f32, 0.25, 0.30])
            .enumerate()
        {
            let col: Vec<f64> = (0..b).map(|k| act[k * a + j] as f64).collect();
            let em = col.iter().sum::<f64>() / b as f64;
            let es = (col.iter().map(|c| (c - em).powi(2)).sum::<f64>() / b as f64).sqrt();
            assert!(
                (em - m as f64).abs() < 4.0 * s as f64 / (b as f64).sqrt(),
                "mean {j}: {em}"
            );
            assert!((es / s as f64 - 1.0).abs() < 0.03, "std {j}: {es}");
        }
        let ls: Vec<f32> = raw.iter().map(|&r| effective_log_std(r)).collect();
        for k in 0..10 {
            let e = gaussian_log_prob(&act[k * a..(k + 1) * a], &mean[k * a..(k + 1) * a], &ls);
            assert!((lp[k] - e).abs() < 1e-4, "{} vs {e}", lp[k]);
        }
    }

    #[test]
    fn log_std_band_clamp_mask_and_projection() {
        assert!(close(effective_log_std(0.0).exp(), 0.30, 1e-6));
        assert!(close(effective_log_std(-10.0).exp(), 0.05, 1e-6));
        assert_eq!(effective_log_std(-2.0), -2.0);
        assert_eq!(log_std_grad_mask(-2.0), 1.0);
        assert_eq!(log_std_grad_mask(0.0), 0.0);
        assert_eq!(log_std_grad_mask(-5.0), 0.0);
        let mut raw = [1.0, -2.0, -9.0];
        project_log_std(&mut raw);
        assert_eq!(raw, [STD_MAX.ln(), -2.0, STD_MIN.ln()]);
    }

    #[test]
    fn kl_closed_form_and_zero_for_identical() {
        let m = [0.1, -0.2, 0.3, 0.0];
        let ls = [-2.0, -1.5];
        assert!(gaussian_kl_mean(&m, &ls, &m, &ls).abs() < 1e-7);
        // 1-D, B = 1: σo = 0.1, σn = 0.2, Δμ = 0.1 → ln2 + (0.01+0.01)/(0.08) − ½
        let kl = gaussian_kl_mean(&[0.0], &[0.1f32.ln()], &[0.1], &[0.2f32.ln()]);
        let e = 2f64.ln() + 0.02 / 0.08 - 0.5;
        assert!((kl as f64 - e).abs() < 1e-6, "{kl} vs {e}");
        // mean over batch of two identical rows equals single-row value
        let kl2 = gaussian_kl_mean(&[0.0, 0.0], &[0.1f32.ln()], &[0.1, 0.1], &[0.2f32.ln()]);
        assert!((kl2 - kl).abs() < 1e-7);
    }

    #[test]
    fn kl_sees_tiny_mean_changes() {
        // |Δμ| = 1e-5 at σ = 0.3: f32 `σo² + Δμ²` would round away the change
        let ls = [0.3f32.ln(); 25];
        let old = vec![0.1f32; 50];
        let new: Vec<f32> = old.iter().map(|m| m + 1e-5).collect();
        let kl = gaussian_kl_mean(&old, &ls, &new, &ls);
        let want = 25.0 * (1e-5f64).powi(2) / (2.0 * 0.09);
        assert!(kl > 0.0, "{kl}");
        assert!((kl as f64 - want).abs() < 0.05 * want, "{kl} vs {want}");
    }

    #[test]
    fn kl_schedule_rule_and_bounds() {
        let s = KlSchedule::default();
        assert!(close(s.update(1e-3, 0.05), 1e-3 / 1.5, 1e-6));
        assert!(close(s.update(1e-3, 0.001), 1.5e-3, 1e-6));
        assert_eq!(s.update(1e-3, 0.01), 1e-3);
        assert_eq!(s.update(1e-3, 0.0), 1e-3);
        assert_eq!(s.update(1e-5, 1.0), 1e-5);
        assert_eq!(s.update(1e-2, 1e-9), 1e-2);
        assert!(close(s.update(1e-3, f32::NAN), 1e-3 / 1.5, 1e-6));
    }

    /// Hand-built batch: A = 1, three samples that hit (unclipped, ratio clipped
    /// with positive advantage, ratio clipped with negative advantage).
    #[test]
    fn surrogate_hand_built_cases() {
        let ls = 0.2f32.ln();
        let mean = [0.0f32, 0.0, 0.0];
        let actions = [0.1f32, 0.1, 0.1];
        let logp = gaussian_log_prob(&[0.1], &[0.0], &[ls]);
        // ratios: 1.05 (inside), 1.5 (clipped, A>0 → clip term wins), 0.5 (clipped, A<0 → clip wins)
        let old = [logp - 1.05f32.ln(), logp - 1.5f32.ln(), logp - 0.5f32.ln()];
        let adv = [2.0f32, 1.0, -1.0];
        let zeros = [0.0f32; 3];
        let b = PpoBatch {
            mean: &mean,
            log_std_raw: &[ls],
            values: &zeros,
            actions: &actions,
            old_log_prob: &old,
            old_values: &zeros,
            advantages: &adv,
            returns: &zeros,
        };
        let c = PpoCoefs {
            entropy_coef: 0.0,
            ..Default::default()
        };
        let (mut gm, mut gl, mut gv) = ([0.0f32; 3], [0.0f32; 1], [0.0f32; 3]);
        let st = ppo_loss(
            &b,
            &c,
            &mut PpoGrads {
                mean: &mut gm,
                log_std: &mut gl,
                values: &mut gv,
            },
        );
        // −mean(1.05·2, 1.1·1, 0.9·(−1)) = −(2.1 + 1.1 − 0.9)/3
        assert!(
            close(st.surrogate, -(2.1 + 1.1 - 0.9) / 3.0, 1e-5),
            "{}",
            st.surrogate
        );
        assert!(close(st.clip_fraction, 2.0 / 3.0, 1e-6));
        // only sample 0 has gradient: d/dμ = −A·r/B · (a−μ)/σ² = −2·1.05/3 · 0.1/0.04
        assert!(close(gm[0], -2.0 * 1.05 / 3.0 * 2.5, 1e-5), "{}", gm[0]);
        assert_eq!(gm[1], 0.0);
        assert_eq!(gm[2], 0.0);
        // d/dls = −A·r/B · ((a−μ)²/σ² − 1) = −0.7·(0.25 − 1)
        assert!(close(gl[0], -0.7 * (0.25 - 1.0), 1e-5), "{}", gl[0]);
        assert_eq!(st.value, 0.0);
    }

    #[test]
    fn value_loss_hand_built_cases() {
        // old v = 0; returns 1. v = 0.1 (inside clip): loss 0.81, grad 2(v−R)
        // v = 0.5 (outside, clipped 0.2 → (0.2−1)²=0.64 > (0.5−1)²=0.25): loss 0.64, grad 0
        // v = −0.5 with R = −2 : clipped −0.2 → 3.24 > 2.25 → grad 0; v = 1.5, R = 0:
        //   clipped 0.2 → 0.04 < 2.25 → unclipped wins: loss 2.25, grad 2·1.5
        let values = [0.1f32, 0.5, 1.5];
        let returns = [1.0f32, 1.0, 0.0];
        let zeros = [0.0f32; 3];
        let b = PpoBatch {
            mean: &zeros,
            log_std_raw: &[-2.0],
            values: &values,
            actions: &zeros,
            old_log_prob: &[gaussian_log_prob(&[0.0], &[0.0], &[-2.0]); 3],
            old_values: &zeros,
            advantages: &zeros,
            returns: &returns,
        };
        let c = PpoCoefs {
            entropy_coef: 0.0,
            value_coef: 0.5,
            ..Default::default()
        };
        let (mut gm, mut gl, mut gv) = ([0.0f32; 3], [0.0f32; 1], [0.0f32; 3]);
        let st = ppo_loss(
            &b,
            &c,
            &mut PpoGrads {
                mean: &mut gm,
                log_std: &mut gl,
                values: &mut gv,
            },
        );
        assert!(
            close(st.value, (0.81 + 0.64 + 2.25) / 3.0, 1e-5),
            "{}",
            st.value
        );
        assert!(close(gv[0], 0.5 * 2.0 * (0.1 - 1.0) / 3.0, 1e-5));
        assert_eq!(gv[1], 0.0);
        assert!(close(gv[2], 0.5 * 2.0 * 1.5 / 3.0, 1e-5));
        assert!(close(st.total, st.surrogate + 0.5 * st.value, 1e-6));
    }

    /// Full-loss gradients agree with central differences on a generic batch.
    #[test]
    fn ppo_loss_gradients_match_finite_differences() {
        let (n, a) = (6usize, 3usize);
        let mean: Vec<f32> = (0..n * a)
            .map(|k| ((k * 7 % 5) as f32 - 2.0) * 0.03)
            .collect();
        let actions: Vec<f32> = (0..n * a)
            .map(|k| ((k * 3 % 7) as f32 - 3.0) * 0.05)
            .collect();
        let ls_raw = vec![-1.6f32, -2.0, -2.5];
        // ratios chosen away from the clip kinks: inside, clipped, and "clipped but
        // unclipped branch wins" for both advantage signs
        let ratios = [1.03f32, 1.25, 0.8, 0.97, 1.2, 0.75];
        let old_lp: Vec<f32> = (0..n)
            .map(|k| {
                gaussian_log_prob(
                    &actions[k * a..(k + 1) * a],
                    &mean[k * a..(k + 1) * a],
                    &ls_raw,
                ) - ratios[k].ln()
            })
            .collect();
        let values: Vec<f32> = (0..n).map(|k| 0.3 * k as f32 - 0.5).collect();
        let old_values: Vec<f32> = values
            .iter()
            .enumerate()
            .map(|(k, v)| v + if k % 2 == 0 { 0.05 } else { 0.5 })
            .collect();
        let returns: Vec<f32> = (0..n).map(|k| 0.1 * k as f32).collect();
        let adv: Vec<f32> = (0..n)
            .map(|k| if k % 2 == 0 { 1.0 } else { -0.7 })
            .collect();
        let c = PpoCoefs::default();
        let total = |m: &[f32], l: &[f32], v: &[f32]| {
            let b = PpoBatch {
                mean: m,
                log_std_raw: l,
                values: v,
                actions: &actions,
                old_log_prob: &old_lp,
                old_values: &old_values,
                advantages: &adv,
                returns: &returns,
            };
            let (mut gm, mut gl, mut gv) = (vec![0.0; n * a], vec![0.0; a], vec![0.0; n]);
            let st = ppo_loss(
                &b,
                &c,
                &mut PpoGrads {
                    mean: &mut gm,
                    log_std: &mut gl,
                    values: &mut gv,
                },
            );
            (st.total, gm, gl, gv)
        };
        let (_, gm, gl, gv) = total(&mean, &ls_raw, &values);
        let h = 1e-3f32;
        let fd = |f: &dyn Fn(f32) -> f32| (f(h) - f(-h)) / (2.0 * h);
        for k in 0..n * a {
            let d = fd(&|e| {
                let mut m = mean.clone();
                m[k] += e;
                total(&m, &ls_raw, &values).0
            });
            assert!((d - gm[k]).abs() < 2e-3, "mean[{k}] fd {d} vs {}", gm[k]);
        }
        for j in 0..a {
            let d = fd(&|e| {
                let mut l = ls_raw.clone();
                l[j] += e;
                total(&mean, &l, &values).0
            });
            assert!((d - gl[j]).abs() < 2e-3, "ls[{j}] fd {d} vs {}", gl[j]);
        }
        for k in 0..n {
            let d = fd(&|e| {
                let mut v = values.clone();
                v[k] += e;
                total(&mean, &ls_raw, &v).0
            });
            assert!((d - gv[k]).abs() < 2e-3, "v[{k}] fd {d} vs {}", gv[k]);
        }
    }

    #[test]
    fn sb3_value_loss_is_the_clipped_prediction_with_finite_difference_gradients() {
        // old v = 0, clip 0.2. v = 0.1 (inside): (0.1 − 1)²; v = 0.5 (outside): prediction
        // clipped to 0.2, loss (0.2 − 1)², no gradient; v = 1.5, R = 0: clipped to 0.2, loss
        // 0.04 (the max form would take 2.25), no gradient
        let values = [0.1f32, 0.5, 1.5];
        let returns = [1.0f32, 1.0, 0.0];
        let zeros = [0.0f32; 3];
        let lp = gaussian_log_prob(&[0.0], &[0.0], &[-2.0]);
        let old_lp = [lp; 3];
        let c = PpoCoefs {
            entropy_coef: 0.0,
            value_coef: 0.5,
            value_loss: ValueLoss::ClippedPrediction,
            ..Default::default()
        };
        let eval = |v: &[f32]| {
            let b = PpoBatch {
                mean: &zeros,
                log_std_raw: &[-2.0],
                values: v,
                actions: &zeros,
                old_log_prob: &old_lp,
                old_values: &zeros,
                advantages: &zeros,
                returns: &returns,
            };
            let (mut gm, mut gl, mut gv) = ([0.0f32; 3], [0.0f32; 1], [0.0f32; 3]);
            let st = ppo_loss(
                &b,
                &c,
                &mut PpoGrads {
                    mean: &mut gm,
                    log_std: &mut gl,
                    values: &mut gv,
                },
            );
            (st, gv)
        };
        let (st, gv) = eval(&values);
        assert!(
            close(st.value, (0.81 + 0.64 + 0.04) / 3.0, 1e-5),
            "{}",
            st.value
        );
        assert!(close(st.value_clip_fraction, 2.0 / 3.0, 1e-6));
        assert!(close(gv[0], 0.5 * 2.0 * (0.1 - 1.0) / 3.0, 1e-5));
        assert_eq!((gv[1], gv[2]), (0.0, 0.0));
        // central differences of the total loss agree everywhere away from the kinks
        let h = 1e-3f32;
        for k in 0..3 {
            let f = |e: f32| {
                let mut v = values;
                v[k] += e;
                eval(&v).0.total
            };
            let d = (f(h) - f(-h)) / (2.0 * h);
            assert!((d - gv[k]).abs() < 1e-3, "v[{k}] fd {d} vs {}", gv[k]);
        }
    }

    #[test]
    fn approx_kl_is_the_mean_of_r_minus_one_minus_log_r() {
        let ls = 0.2f32.ln();
        let logp = gaussian_log_prob(&[0.1], &[0.0], &[ls]);
        let ratios = [1.0f32, 1.2, 0.7];
        let old: Vec<f32> = ratios.iter().map(|r| logp - r.ln()).collect();
        let z = [0.0f32; 3];
        let b = PpoBatch {
            mean: &z,
            log_std_raw: &[ls],
            values: &z,
            actions: &[0.1; 3],
            old_log_prob: &old,
            old_values: &z,
            advantages: &[1.0; 3],
            returns: &z,
        };
        let (mut gm, mut gl, mut gv) = ([0.0f32; 3], [0.0f32; 1], [0.0f32; 3]);
        let st = ppo_loss(
            &b,
            &PpoCoefs::default(),
            &mut PpoGrads {
                mean: &mut gm,
                log_std: &mut gl,
                values: &mut gv,
            },
        );
        let want: f64 = ratios
            .iter()
            .map(|&r| (r as f64 - 1.0) - (r as f64).ln())
            .sum::<f64>()
            / 3.0;
        assert!(
            (st.approx_kl as f64 - want).abs() < 1e-5,
            "{} vs {want}",
            st.approx_kl
        );
    }

    #[test]
    fn kl_early_stop_rule() {
        assert!(!kl_early_stop(0.0149, 0.01, 1.5));
        assert!(kl_early_stop(0.0151, 0.01, 1.5));
        assert!(kl_early_stop(f32::NAN, 0.01, 1.5));
        assert!(!kl_early_stop(1.0, 0.0, 1.5), "target 0 disables");
        assert!(!kl_early_stop(1.0, 0.01, 0.0), "factor 0 disables");
    }

    #[test]
    fn minibatch_advantages_use_their_own_mean_and_sample_std() {
        let mut a = [1.0f32, 2.0, 3.0, 6.0];
        normalize_minibatch_advantages(&mut a);
        let m: f64 = a.iter().map(|&x| x as f64).sum::<f64>() / 4.0;
        let v: f64 = a.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / 3.0;
        assert!(m.abs() < 1e-6, "{m}");
        assert!((v - 1.0).abs() < 1e-5, "sample variance {v}");
        // mean 3, sample std √(14/3): the first entry is (1 − 3)/√(14/3)
        assert!((a[0] as f64 + 2.0 / (14.0f64 / 3.0).sqrt()).abs() < 1e-5);
        // the moments of a sub-slice are that slice's, not the rollout's
        let (mean, inv) = minibatch_advantage_moments([10.0f32, 12.0].into_iter());
        assert!((mean - 11.0).abs() < 1e-12 && (inv - 1.0 / (2.0f64.sqrt() + 1e-8)).abs() < 1e-9);
        let mut one = [5.0f32];
        normalize_minibatch_advantages(&mut one);
        assert_eq!(one, [0.0]);
    }

    #[test]
    fn explained_variance_of_perfect_constant_and_noisy_critics() {
        let r = [1.0f32, 2.0, 3.0, 4.0];
        assert!((explained_variance(&r, &r).unwrap() - 1.0).abs() < 1e-12);
        assert!(explained_variance(&[2.5; 4], &r).unwrap().abs() < 1e-12);
        let v = [1.5f32, 1.5, 3.5, 3.5];
        // Var(R − V) = 0.25, Var(R) = 1.25 → 0.8
        assert!((explained_variance(&v, &r).unwrap() - 0.8).abs() < 1e-9);
        assert_eq!(explained_variance(&[0.0; 3], &[1.0; 3]), None);
    }

    #[test]
    fn reward_normalizer_tracks_the_discounted_return_std_and_resets_at_episode_ends() {
        let (gamma, n) = (0.9, 2);
        let mut rn = RewardNormalizer::new(n, gamma, 10.0);
        assert!(
            (rn.scale() - 1.0).abs() < 1e-6,
            "unit scale before any sample"
        );
        let mut out = [0.0f32; 2];
        // env 0 gets 1 every step, env 1 gets 0 and its episode ends at step 2
        let mut seen: Vec<f64> = Vec::new();
        let mut g = [0.0f64; 2];
        for t in 0..5 {
            let rewards = [1.0f32, 0.0];
            let done = [false, t == 2];
            rn.step(&rewards, &done, &mut out);
            for i in 0..n {
                g[i] = gamma * g[i] + rewards[i] as f64;
                seen.push(g[i]);
            }
            let m = seen.iter().sum::<f64>() / seen.len() as f64;
            let var = seen.iter().map(|x| (x - m).powi(2)).sum::<f64>() / seen.len() as f64;
            let scale = 1.0 / (var + 1e-8).sqrt();
            assert!((rn.scale() - scale).abs() < 1e-9 * scale, "t {t}");
            assert!((out[0] as f64 - scale).abs() < 1e-5 * scale);
            if done[1] {
                g[1] = 0.0;
            }
        }
        assert_eq!(rn.stats.count, 10.0);
        // clip
        // returns 1, 1.99, 1001.97: std ≈ 471.8, so 1000 scales to ≈ 2.12 and clips at 2
        let mut big = RewardNormalizer::new(1, 0.99, 2.0);
        let mut o = [0.0f32];
        big.step(&[1.0], &[false], &mut o);
        big.step(&[1.0], &[false], &mut o);
        big.step(&[1000.0], &[false], &mut o);
        assert!(
            (1000.0 * big.scale() - 2.12).abs() < 0.01,
            "{}",
            big.scale()
        );
        assert_eq!(o[0], 2.0);
        // serde round trip keeps the statistics (the per-env returns restart)
        let text = serde_json::to_string(&rn).unwrap();
        let back: RewardNormalizer = serde_json::from_str::<RewardNormalizer>(&text)
            .unwrap()
            .with_envs(n);
        assert_eq!(back.stats, rn.stats);
        assert_eq!(back.scale(), rn.scale());
    }
}
