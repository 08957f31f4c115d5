//! One thread's share of the networks: the rollout's split inference and the minibatch
//! share's forward, loss and backward passes.

use super::*;

/// Rows per thread when the rollout's inference over `rows` observations is split across
/// `threads` network copies (at least 64, below which a thread costs more than it saves).
pub(super) fn inference_rows_per_thread(rows: usize, threads: usize) -> usize {
    rows.div_ceil(threads.max(1)).max(64)
}

/// Actor means and critic values of `rows` observation rows, split across the learners'
/// network copies (which hold the same parameters), one thread each. Each row's result does
/// not depend on the split (the products are row-independent), so this equals one
/// whole-batch forward bit for bit.
pub(super) fn infer(
    learners: &mut [Learner],
    obs: &[f32],
    rows: usize,
    mean: &mut [f32],
    values: &mut [f32],
) {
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

/// SB3's orthogonal-initialization gains for layer widths `sizes`: √2 on hidden layers,
/// `head` on the output layer.
pub(super) fn orthogonal_gains(sizes: &[usize], head: f32) -> Vec<f32> {
    let mut g = vec![std::f32::consts::SQRT_2; sizes.len() - 1];
    if let Some(last) = g.last_mut() {
        *last = head;
    }
    g
}

impl Learner {
    pub(super) fn new(actor: &Mlp, critic: &Mlp, rows: usize) -> Self {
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
    pub(super) fn compute(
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
