//! The PPO update: shuffled minibatches split across the learners, gradient sums in a fixed
//! order, the global norm clip, Adam and the KL rule.

use super::*;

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

impl Trainer {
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

    pub(super) fn update(&mut self, st: &mut IterationStats) {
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
}
