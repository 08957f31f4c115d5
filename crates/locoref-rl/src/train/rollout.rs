//! The rollout: policy inference, pool steps, reward and episode bookkeeping, bootstrap
//! values and GAE.

use super::*;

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

impl Trainer {
    pub(super) fn rollout(&mut self) -> Result<IterationStats, String> {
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
}
