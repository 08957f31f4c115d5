//! The vectorized pool (the paper's EnvPool): N environments stepped by T worker threads.
//!
//! Semantics follow EnvPool: a synchronous [`EnvPool::step`] over the whole batch, and an
//! asynchronous [`EnvPool::send`] / [`EnvPool::recv`] pair where `recv` returns the first
//! `batch_size` environments to finish. Episodes auto-reset: the returned observation of an
//! ended episode is the next episode's first, and the final observation is in
//! [`Batch::final_obs`]. Every environment has its own seed-derived RNG, so with a fixed seed
//! the synchronous rollout is bit-identical whatever the thread count. After construction a
//! step allocates nothing: queues are fixed-capacity rings and outputs are reused buffers.

use crate::config::SimConfig;
use crate::env::{action_dim, obs_dim, reward_term_names, EnvError, LocoEnv, StepOutput};
use crate::episode::FallReason;
use locoref_model::Go2Model;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

/// Seed of environment `env` in a pool seeded with `seed` (SplitMix64 of both).
pub fn env_seed(seed: u64, env: usize) -> u64 {
    let mut z = seed ^ (env as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Errors of pool use.
#[derive(Debug, Clone, PartialEq)]
pub enum PoolError {
    /// Slice or id arguments of the wrong size or range; says which.
    Argument(String),
    /// An environment was sent an action while its previous step is still in flight.
    InFlight(usize),
    /// A worker thread panicked.
    WorkerPanicked,
}

impl std::fmt::Display for PoolError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PoolError::Argument(m) => write!(f, "{m}"),
            PoolError::InFlight(e) => write!(f, "env {e} already has a step in flight"),
            PoolError::WorkerPanicked => write!(f, "a pool worker thread panicked"),
        }
    }
}

impl std::error::Error for PoolError {}

/// Contiguous f32 outputs of a batch (row `k` belongs to `env_ids[k]`).
#[derive(Debug, Clone)]
pub struct Batch {
    /// Observation width (54 structured, 48 joint-space).
    pub obs_dim: usize,
    /// Reward terms per row.
    pub n_terms: usize,
    /// Environment index of each row.
    pub env_ids: Vec<usize>,
    /// Observations, rows × obs_dim.
    pub obs: Vec<f32>,
    /// Rewards.
    pub reward: Vec<f32>,
    /// Fall terminations.
    pub terminated: Vec<bool>,
    /// Time-limit (or refused-step) truncations.
    pub truncated: Vec<bool>,
    /// Final observation of an ended episode, rows × obs_dim (valid where terminated or
    /// truncated).
    pub final_obs: Vec<f32>,
    /// Weighted reward terms, rows × n_terms.
    pub reward_terms: Vec<f32>,
    /// Length of an ended episode (policy steps), else 0.
    pub episode_length: Vec<u32>,
    /// Return of an ended episode, else 0.
    pub episode_return: Vec<f32>,
    /// Errors of refused steps (non-finite actions), per row.
    pub errors: Vec<Option<EnvError>>,
    /// The fall criterion of a terminated row.
    pub fall_reason: Vec<Option<FallReason>>,
    /// Whether a disturbance fired during the step, per row.
    pub disturbed: Vec<bool>,
    /// Its body-frame Δv_b (m/s), rows × 3 (zero where none fired).
    pub disturbance_dv_b: Vec<f32>,
}

impl Batch {
    fn new(rows: usize, obs_dim: usize, n_terms: usize) -> Self {
        Self {
            obs_dim,
            n_terms,
            env_ids: vec![0; rows],
            obs: vec![0.0; rows * obs_dim],
            reward: vec![0.0; rows],
            terminated: vec![false; rows],
            truncated: vec![false; rows],
            final_obs: vec![0.0; rows * obs_dim],
            reward_terms: vec![0.0; rows * n_terms],
            episode_length: vec![0; rows],
            episode_return: vec![0.0; rows],
            errors: vec![None; rows],
            fall_reason: vec![None; rows],
            disturbed: vec![false; rows],
            disturbance_dv_b: vec![0.0; rows * 3],
        }
    }

    fn write_row(&mut self, k: usize, env: usize, o: &StepOutput) {
        let (od, nt) = (self.obs_dim, self.n_terms);
        self.env_ids[k] = env;
        self.obs[k * od..(k + 1) * od].copy_from_slice(&o.obs);
        self.reward[k] = o.reward;
        self.terminated[k] = o.terminated;
        self.truncated[k] = o.truncated;
        let ended = o.terminated || o.truncated;
        if ended {
            self.final_obs[k * od..(k + 1) * od].copy_from_slice(&o.final_obs);
        }
        self.reward_terms[k * nt..(k + 1) * nt].copy_from_slice(&o.reward_terms);
        self.episode_length[k] = if ended { o.episode_length } else { 0 };
        self.episode_return[k] = if ended { o.episode_return } else { 0.0 };
        self.errors[k].clone_from(&o.error);
        self.fall_reason[k] = o.fall_reason;
        self.disturbed[k] = o.disturbance_dv_b.is_some();
        self.disturbance_dv_b[3 * k..3 * k + 3]
            .copy_from_slice(&o.disturbance_dv_b.unwrap_or([0.0; 3]));
    }
}

struct Slot {
    env: LocoEnv,
    action: Vec<f32>,
    global: u64,
    out: StepOutput,
}

struct Queues {
    todo: VecDeque<usize>,
    done: VecDeque<usize>,
    in_flight: Vec<bool>,
    /// How many finished environments the waiting caller needs (0: nobody waits), so workers
    /// wake it once instead of after every environment.
    waiting_for: usize,
}

struct Shared {
    slots: Vec<Mutex<Slot>>,
    queues: Mutex<Queues>,
    work: Condvar,
    finished: Condvar,
    shutdown: AtomicBool,
    panicked: AtomicBool,
}

/// N controller-in-the-loop environments stepped by worker threads.
pub struct EnvPool {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    num_envs: usize,
    batch_size: usize,
    obs_dim: usize,
    action_dim: usize,
    global_transitions: AtomicU64,
    batch: Batch,
    full: Batch,
    all_ids: Vec<usize>,
    /// Scratch flags of `step_envs`' duplicate check.
    seen: Vec<bool>,
}

impl EnvPool {
    /// Creates `num_envs` environments (seeds derived from `seed`), `threads` workers, and an
    /// asynchronous batch size (`recv` returns that many; `step` always returns all).
    pub fn new(
        model: &Go2Model,
        cfg: &SimConfig,
        num_envs: usize,
        threads: usize,
        batch_size: usize,
        seed: u64,
    ) -> Result<Self, PoolError> {
        if num_envs == 0 {
            return Err(PoolError::Argument("num_envs must be at least 1".into()));
        }
        if threads == 0 {
            return Err(PoolError::Argument("threads must be at least 1".into()));
        }
        if batch_size == 0 || batch_size > num_envs {
            return Err(PoolError::Argument(format!(
                "batch_size must be in 1..={num_envs}, got {batch_size}"
            )));
        }
        let driver = cfg.env.driver;
        let (od, ad, nt) = (
            obs_dim(driver),
            action_dim(driver),
            reward_term_names(driver).len(),
        );
        let slots = (0..num_envs)
            .map(|i| {
                Mutex::new(Slot {
                    env: LocoEnv::new(model, cfg, i, env_seed(seed, i)),
                    action: vec![0.0; ad],
                    global: 0,
                    out: StepOutput::for_driver(driver),
                })
            })
            .collect();
        let shared = Arc::new(Shared {
            slots,
            queues: Mutex::new(Queues {
                todo: VecDeque::with_capacity(num_envs),
                done: VecDeque::with_capacity(num_envs),
                in_flight: vec![false; num_envs],
                waiting_for: 0,
            }),
            work: Condvar::new(),
            finished: Condvar::new(),
            shutdown: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
        });
        let workers = (0..threads)
            .map(|_| {
                let sh = shared.clone();
                std::thread::spawn(move || worker(&sh))
            })
            .collect();
        Ok(Self {
            shared,
            workers,
            num_envs,
            batch_size,
            obs_dim: od,
            action_dim: ad,
            global_transitions: AtomicU64::new(0),
            batch: Batch::new(batch_size, od, nt),
            full: Batch::new(num_envs, od, nt),
            all_ids: (0..num_envs).collect(),
            seen: vec![false; num_envs],
        })
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Observation width of the driver.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action width of the driver.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Transitions stepped so far by this pool (drives the disturbance curriculum).
    pub fn global_transitions(&self) -> u64 {
        self.global_transitions.load(Ordering::SeqCst)
    }

    /// Sets the global transition count (e.g. when resuming training).
    pub fn set_global_transitions(&self, n: u64) {
        self.global_transitions.store(n, Ordering::SeqCst);
    }

    /// Replaces every environment's per-step parameters (see [`LocoEnv::set_env_config`]);
    /// call between steps.
    pub fn set_env_config(&self, env: &crate::config::EnvConfig) -> Result<(), PoolError> {
        for slot in &self.shared.slots {
            let mut s = slot.lock().map_err(|_| PoolError::WorkerPanicked)?;
            s.env.set_env_config(env).map_err(PoolError::Argument)?;
        }
        Ok(())
    }

    /// Errs with the first environment that still has a step in flight.
    fn check_idle(&self) -> Result<(), PoolError> {
        let q = self
            .shared
            .queues
            .lock()
            .map_err(|_| PoolError::WorkerPanicked)?;
        match q.in_flight.iter().position(|&f| f) {
            Some(e) => Err(PoolError::InFlight(e)),
            None => Ok(()),
        }
    }

    /// Starts every environment afresh (no step may be in flight): with `seed`, each is
    /// re-seeded exactly as a pool constructed with that seed ([`env_seed`]) and the curriculum's
    /// transition count restarts at zero, so the rollout that follows equals a new pool's;
    /// without a seed each environment continues its own random stream.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(), PoolError> {
        self.check_idle()?;
        for (i, slot) in self.shared.slots.iter().enumerate() {
            let mut s = slot.lock().map_err(|_| PoolError::WorkerPanicked)?;
            if let Some(seed) = seed {
                s.env.reseed(env_seed(seed, i));
            }
            s.env.restart();
        }
        if seed.is_some() {
            self.global_transitions.store(0, Ordering::SeqCst);
        }
        Ok(())
    }

    /// Current observations of all environments, rows in env order.
    pub fn observations(&self, out: &mut [f32]) -> Result<(), PoolError> {
        let od = self.obs_dim;
        if out.len() != self.num_envs * od {
            return Err(PoolError::Argument(format!(
                "observation buffer must have {} entries, got {}",
                self.num_envs * od,
                out.len()
            )));
        }
        for (i, slot) in self.shared.slots.iter().enumerate() {
            let s = slot.lock().map_err(|_| PoolError::WorkerPanicked)?;
            out[i * od..(i + 1) * od].copy_from_slice(s.env.observation());
        }
        Ok(())
    }

    /// Summed wall time the environments spent inside `mj_step` (s) and the step count: the
    /// in-situ physics share of the pool's work (see `locoref bench env`).
    pub fn physics_time(&self) -> Result<(f64, u64), PoolError> {
        let (mut t, mut n) = (0.0, 0);
        for slot in &self.shared.slots {
            let s = slot.lock().map_err(|_| PoolError::WorkerPanicked)?;
            let (dt, dn) = s.env.plant().sim.physics_time();
            t += dt;
            n += dn;
        }
        Ok((t, n))
    }

    /// Queues actions (rows × action_dim, row `k` for `env_ids[k]`) without waiting.
    pub fn send(&self, actions: &[f32], env_ids: &[usize]) -> Result<(), PoolError> {
        let ad = self.action_dim;
        if actions.len() != env_ids.len() * ad {
            return Err(PoolError::Argument(format!(
                "actions must have {} × {ad} = {} entries, got {}",
                env_ids.len(),
                env_ids.len() * ad,
                actions.len()
            )));
        }
        let global = self
            .global_transitions
            .fetch_add(env_ids.len() as u64, Ordering::SeqCst);
        {
            let q = self
                .shared
                .queues
                .lock()
                .map_err(|_| PoolError::WorkerPanicked)?;
            for &e in env_ids {
                if e >= self.num_envs {
                    return Err(PoolError::Argument(format!(
                        "env id {e} out of range 0..{}",
                        self.num_envs
                    )));
                }
                if q.in_flight[e] {
                    return Err(PoolError::InFlight(e));
                }
            }
        }
        for (k, &e) in env_ids.iter().enumerate() {
            let mut s = self.shared.slots[e]
                .lock()
                .map_err(|_| PoolError::WorkerPanicked)?;
            s.action.copy_from_slice(&actions[k * ad..(k + 1) * ad]);
            s.global = global;
        }
        let mut q = self
            .shared
            .queues
            .lock()
            .map_err(|_| PoolError::WorkerPanicked)?;
        for &e in env_ids {
            q.in_flight[e] = true;
            q.todo.push_back(e);
        }
        drop(q);
        self.shared.work.notify_all();
        Ok(())
    }

    fn wait_done(&self, n: usize) -> Result<(), PoolError> {
        let mut q = self
            .shared
            .queues
            .lock()
            .map_err(|_| PoolError::WorkerPanicked)?;
        q.waiting_for = n;
        while q.done.len() < n {
            if self.shared.panicked.load(Ordering::SeqCst) {
                return Err(PoolError::WorkerPanicked);
            }
            q = self
                .shared
                .finished
                .wait(q)
                .map_err(|_| PoolError::WorkerPanicked)?;
        }
        q.waiting_for = 0;
        Ok(())
    }

    /// Waits for the first `batch_size` finished environments and returns their outputs.
    pub fn recv(&mut self) -> Result<&Batch, PoolError> {
        self.wait_done(self.batch_size)?;
        let mut q = self
            .shared
            .queues
            .lock()
            .map_err(|_| PoolError::WorkerPanicked)?;
        for k in 0..self.batch_size {
            let e = q.done.pop_front().expect("waited for enough");
            q.in_flight[e] = false;
            let s = self.shared.slots[e]
                .lock()
                .map_err(|_| PoolError::WorkerPanicked)?;
            self.batch.write_row(k, e, &s.out);
        }
        Ok(&self.batch)
    }

    /// Steps only the environments `env_ids` (distinct; actions row `k` for `env_ids[k]`) and
    /// waits for all of them; returns the full-size batch in env order, where only their rows
    /// are updated (the others keep their previous contents). Used for gymnasium's
    /// next-step autoreset, where just-ended environments sit out one step.
    pub fn step_envs(&mut self, actions: &[f32], env_ids: &[usize]) -> Result<&Batch, PoolError> {
        self.check_idle()?;
        self.seen.fill(false);
        for &e in env_ids {
            if e < self.num_envs && std::mem::replace(&mut self.seen[e], true) {
                return Err(PoolError::Argument(format!("env id {e} given twice")));
            }
        }
        self.send(actions, env_ids)?;
        self.wait_done(env_ids.len())?;
        self.collect_full(env_ids)
    }

    /// Takes the finished outputs of `env_ids` (all in the done queue) into the full batch.
    fn collect_full(&mut self, env_ids: &[usize]) -> Result<&Batch, PoolError> {
        let mut q = self
            .shared
            .queues
            .lock()
            .map_err(|_| PoolError::WorkerPanicked)?;
        q.done.clear();
        for &e in env_ids {
            q.in_flight[e] = false;
            let s = self.shared.slots[e]
                .lock()
                .map_err(|_| PoolError::WorkerPanicked)?;
            self.full.write_row(e, e, &s.out);
        }
        Ok(&self.full)
    }

    /// Steps every environment once with `actions` (num_envs × action_dim, env order) and
    /// returns all outputs in env order. Every environment sees the same curriculum count (the
    /// count before the step), so the result does not depend on the thread count.
    pub fn step(&mut self, actions: &[f32]) -> Result<&Batch, PoolError> {
        let ad = self.action_dim;
        if actions.len() != self.num_envs * ad {
            return Err(PoolError::Argument(format!(
                "actions must have {} × {ad} = {} entries, got {}",
                self.num_envs,
                self.num_envs * ad,
                actions.len()
            )));
        }
        self.check_idle()?;
        let ids = std::mem::take(&mut self.all_ids);
        let r = self.send(actions, &ids);
        self.all_ids = ids;
        r?;
        self.wait_done(self.num_envs)?;
        let ids = std::mem::take(&mut self.all_ids);
        let r = self.collect_full(&ids).map(|_| ());
        self.all_ids = ids;
        r.map(|()| &self.full)
    }
}

fn worker(sh: &Shared) {
    loop {
        let e = {
            let mut q = match sh.queues.lock() {
                Ok(q) => q,
                Err(_) => return,
            };
            loop {
                if sh.shutdown.load(Ordering::SeqCst) {
                    return;
                }
                if let Some(e) = q.todo.pop_front() {
                    break e;
                }
                q = match sh.work.wait(q) {
                    Ok(q) => q,
                    Err(_) => return,
                };
            }
        };
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let mut guard = sh.slots[e].lock().expect("slot lock");
            let s = &mut *guard;
            s.env.step(&s.action, s.global, &mut s.out);
        }));
        if result.is_err() {
            sh.panicked.store(true, Ordering::SeqCst);
            sh.finished.notify_all();
            return;
        }
        let wake = match sh.queues.lock() {
            Ok(mut q) => {
                q.done.push_back(e);
                q.waiting_for > 0 && q.done.len() >= q.waiting_for
            }
            Err(_) => true,
        };
        if wake {
            sh.finished.notify_all();
        }
    }
}

impl Drop for EnvPool {
    fn drop(&mut self) {
        self.shared.shutdown.store(true, Ordering::SeqCst);
        self.shared.work.notify_all();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}
