//! `locoref._native`: the Python extension behind the `locoref` package — the vectorized
//! controller-in-the-loop pool (the paper's EnvPool), single controller episodes, the
//! evaluation protocol and trained policies. The Python layer (`locoref/`) wraps these in the
//! gymnasium APIs; every error here is a Python exception (a Rust panic included).

use locoref::{ControllerRef, EpisodeOptions, RefForm};
use locoref_env::env::reward_term_names;
use locoref_env::episode::FallReason;
use locoref_env::pool::EnvPool;
use locoref_model::Go2Model;
use locoref_rl::LocorefConfig;
use numpy::{
    PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1,
    PyReadwriteArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use std::path::PathBuf;
use std::sync::OnceLock;

/// The Go2 model, loaded once per process.
fn model() -> PyResult<&'static Go2Model> {
    static MODEL: OnceLock<Result<Go2Model, String>> = OnceLock::new();
    MODEL
        .get_or_init(|| Go2Model::load_default().map_err(|e| e.to_string()))
        .as_ref()
        .map_err(|e| PyRuntimeError::new_err(format!("cannot load the Go2 model: {e}")))
}

/// Runs `f`, turning a Rust panic into a `RuntimeError` (nothing unwinds into Python).
fn guarded<T>(what: &str, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!(
                "locoref internal error in {what}: {msg}"
            )))
        }
    }
}

fn value_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The configuration: a TOML file (or the paper's defaults) with `key=value` overrides.
fn load_config(config: Option<PathBuf>, overrides: &[String]) -> PyResult<LocorefConfig> {
    let base = match &config {
        Some(p) => LocorefConfig::load(p).map_err(value_err)?,
        None => LocorefConfig::default(),
    };
    base.with_overrides(overrides).map_err(value_err)
}

/// Fall criterion code of a batch row: 0 none, 1 base contact, 2 roll, 3 pitch, 4 non-finite.
fn fall_code(r: Option<FallReason>) -> u8 {
    match r {
        None => 0,
        Some(FallReason::BaseContact) => 1,
        Some(FallReason::Roll) => 2,
        Some(FallReason::Pitch) => 3,
        Some(FallReason::NonFinite) => 4,
    }
}

/// Checks that every action entry is finite; the error names the environment and channel.
fn check_finite(actions: &[f32], action_dim: usize, env_ids: Option<&[usize]>) -> PyResult<()> {
    if let Some(i) = actions.iter().position(|a| !a.is_finite()) {
        let row = i / action_dim;
        let env = env_ids.map_or(row, |ids| ids[row]);
        return Err(PyValueError::new_err(format!(
            "non-finite action {} for environment {env} (channel {}); nothing was stepped",
            actions[i],
            i % action_dim
        )));
    }
    Ok(())
}

/// Output buffers of a step, borrowed from NumPy arrays for the duration of one call.
struct Outs<'py> {
    obs: PyReadwriteArray2<'py, f32>,
    reward: PyReadwriteArray1<'py, f32>,
    terminated: PyReadwriteArray1<'py, bool>,
    truncated: PyReadwriteArray1<'py, bool>,
    final_obs: PyReadwriteArray2<'py, f32>,
    reward_terms: PyReadwriteArray2<'py, f32>,
    fall: PyReadwriteArray1<'py, u8>,
    disturbed: PyReadwriteArray1<'py, bool>,
    dv_b: PyReadwriteArray2<'py, f32>,
    episode_length: PyReadwriteArray1<'py, u32>,
    episode_return: PyReadwriteArray1<'py, f32>,
}

/// The 11 output arrays of a step, in `_Buffers.args()` order, borrowed for writing.
fn outs<'py>(t: &Bound<'py, PyTuple>) -> PyResult<Outs<'py>> {
    if t.len() != 11 {
        return Err(PyValueError::new_err(format!(
            "expected 11 output buffers, got {}",
            t.len()
        )));
    }
    let g = |i: usize| t.get_item(i);
    Ok(Outs {
        obs: g(0)?.extract()?,
        reward: g(1)?.extract()?,
        terminated: g(2)?.extract()?,
        truncated: g(3)?.extract()?,
        final_obs: g(4)?.extract()?,
        reward_terms: g(5)?.extract()?,
        fall: g(6)?.extract()?,
        disturbed: g(7)?.extract()?,
        dv_b: g(8)?.extract()?,
        episode_length: g(9)?.extract()?,
        episode_return: g(10)?.extract()?,
    })
}

/// The actions as a slice of `rows` × `action_dim` finite values; errors name the expected
/// shape, or the environment and channel of a non-finite entry.
fn action_slice<'a>(
    actions: &'a PyReadonlyArray2<'_, f32>,
    rows: usize,
    action_dim: usize,
    env_ids: Option<&[usize]>,
) -> PyResult<&'a [f32]> {
    let a = actions
        .as_slice()
        .map_err(|_| PyValueError::new_err("actions must be a C-contiguous float32 array"))?;
    if a.len() != rows * action_dim {
        return Err(PyValueError::new_err(format!(
            "actions must have shape ({rows}, {action_dim}), got {} entries",
            a.len()
        )));
    }
    check_finite(a, action_dim, env_ids)?;
    Ok(a)
}

fn slice_mut<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a mut numpy::PyReadwriteArray<'_, T, D>,
    name: &str,
    len: usize,
) -> PyResult<&'a mut [T]> {
    let s = a
        .as_slice_mut()
        .map_err(|_| PyValueError::new_err(format!("{name} buffer must be C-contiguous")))?;
    if s.len() != len {
        return Err(PyValueError::new_err(format!(
            "{name} buffer must have {len} entries, got {}",
            s.len()
        )));
    }
    Ok(s)
}

/// The vectorized pool: N controller-in-the-loop environments stepped by worker threads,
/// auto-resetting in the same step (the final observation is returned beside the next
/// episode's first).
#[pyclass(module = "locoref._native")]
struct VecEnv {
    pool: EnvPool,
    cfg: LocorefConfig,
    batch_size: usize,
}

impl VecEnv {
    /// Copies batch rows `rows` into the same rows of the buffers (no allocation per step).
    fn write_rows(
        b: &locoref_env::pool::Batch,
        rows: impl IntoIterator<Item = usize>,
        o: &mut Outs<'_>,
        ad_rows: usize,
    ) -> PyResult<()> {
        let (od, nt) = (b.obs_dim, b.n_terms);
        let obs = slice_mut(&mut o.obs, "obs", ad_rows * od)?;
        let final_obs = slice_mut(&mut o.final_obs, "final_obs", ad_rows * od)?;
        let terms = slice_mut(&mut o.reward_terms, "reward_terms", ad_rows * nt)?;
        let dv = slice_mut(&mut o.dv_b, "disturbance_dv_b", ad_rows * 3)?;
        let reward = slice_mut(&mut o.reward, "reward", ad_rows)?;
        let term = slice_mut(&mut o.terminated, "terminated", ad_rows)?;
        let trunc = slice_mut(&mut o.truncated, "truncated", ad_rows)?;
        let fall = slice_mut(&mut o.fall, "fall_reason", ad_rows)?;
        let dist = slice_mut(&mut o.disturbed, "disturbed", ad_rows)?;
        let len = slice_mut(&mut o.episode_length, "episode_length", ad_rows)?;
        let ret = slice_mut(&mut o.episode_return, "episode_return", ad_rows)?;
        for r in rows {
            let k = r;
            obs[r * od..(r + 1) * od].copy_from_slice(&b.obs[k * od..(k + 1) * od]);
            let ended = b.terminated[k] || b.truncated[k];
            if ended {
                final_obs[r * od..(r + 1) * od].copy_from_slice(&b.final_obs[k * od..(k + 1) * od]);
            }
            terms[r * nt..(r + 1) * nt].copy_from_slice(&b.reward_terms[k * nt..(k + 1) * nt]);
            dv[3 * r..3 * r + 3].copy_from_slice(&b.disturbance_dv_b[3 * k..3 * k + 3]);
            reward[r] = b.reward[k];
            term[r] = b.terminated[k];
            trunc[r] = b.truncated[k];
            fall[r] = fall_code(b.fall_reason[k]);
            dist[r] = b.disturbed[k];
            len[r] = b.episode_length[k];
            ret[r] = b.episode_return[k];
        }
        Ok(())
    }
}

#[pymethods]
impl VecEnv {
    /// Creates `num_envs` environments seeded from `seed` with `threads` workers; `config` is a
    /// TOML file (default: the paper's values) and `overrides` are `key=value` strings.
    #[new]
    #[pyo3(signature = (num_envs, seed=0, config=None, overrides=Vec::new(), threads=1, batch_size=None))]
    fn new(
        num_envs: usize,
        seed: u64,
        config: Option<PathBuf>,
        overrides: Vec<String>,
        threads: usize,
        batch_size: Option<usize>,
    ) -> PyResult<Self> {
        guarded("VecEnv()", || {
            let cfg = load_config(config, &overrides)?;
            let batch_size = batch_size.unwrap_or(num_envs);
            let pool = EnvPool::new(model()?, &cfg, num_envs, threads, batch_size, seed)
                .map_err(value_err)?;
            Ok(VecEnv {
                pool,
                cfg,
                batch_size,
            })
        })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.pool.num_envs()
    }

    /// Observation width of the driver.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.pool.obs_dim()
    }

    /// Action width of the driver.
    #[getter]
    fn action_dim(&self) -> usize {
        self.pool.action_dim()
    }

    /// Rows `recv` returns.
    #[getter]
    fn batch_size(&self) -> usize {
        self.batch_size
    }

    /// The driver's name (structured, mpc, joint).
    #[getter]
    fn driver(&self) -> String {
        format!("{:?}", self.cfg.env.driver).to_lowercase()
    }

    /// Names of the reward terms, in `reward_terms` column order.
    #[getter]
    fn reward_term_names(&self) -> Vec<String> {
        reward_term_names(self.cfg.env.driver)
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    /// The bound of the action box (±): 1 for the structured action, the recipe's
    /// `clip_actions` for joint offsets.
    #[getter]
    fn action_bound(&self) -> f64 {
        match self.cfg.env.driver {
            locoref_env::config::Driver::Joint => self.cfg.env.joint.clip_actions,
            _ => 1.0,
        }
    }

    /// Policy period (s).
    #[getter]
    fn policy_dt(&self) -> f64 {
        self.cfg.controller.gait.dt * self.cfg.env.ticks_per_step as f64
    }

    /// Episode time limit (s).
    #[getter]
    fn time_limit(&self) -> f64 {
        self.cfg.env.time_limit
    }

    /// The full configuration as TOML.
    fn config_toml(&self) -> PyResult<String> {
        toml::to_string(&self.cfg).map_err(value_err)
    }

    /// Transitions stepped so far (the disturbance curriculum's clock).
    #[getter]
    fn global_transitions(&self) -> u64 {
        self.pool.global_transitions()
    }

    /// Starts every environment afresh (re-seeded when `seed` is given) and writes the first
    /// observations into `obs` (num_envs × obs_dim).
    #[pyo3(signature = (obs, seed=None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        mut obs: PyReadwriteArray2<'_, f32>,
        seed: Option<u64>,
    ) -> PyResult<()> {
        guarded("VecEnv.reset", || {
            let n = self.pool.num_envs() * self.pool.obs_dim();
            let out = slice_mut(&mut obs, "obs", n)?;
            let pool = &mut self.pool;
            py.detach(|| {
                pool.reset(seed)?;
                pool.observations(out)
            })
            .map_err(value_err)
        })
    }

    /// Steps every environment with `actions` (num_envs × action_dim, float32) and writes
    /// the outputs into the given buffers (`_Buffers.args()`); the GIL is released while the
    /// pool steps.
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        buffers: &Bound<'_, PyTuple>,
    ) -> PyResult<()> {
        guarded("VecEnv.step", || {
            let (n, ad) = (self.pool.num_envs(), self.pool.action_dim());
            let a = action_slice(&actions, n, ad, None)?;
            let mut o = outs(buffers)?;
            let pool = &mut self.pool;
            let b = py.detach(|| pool.step(a)).map_err(value_err)?;
            Self::write_rows(b, 0..n, &mut o, n)
        })
    }

    /// Steps only `env_ids` (k distinct ids, actions k × action_dim) and writes their rows
    /// (at their env index) into full-size buffers; the other rows are left as they were.
    fn step_envs(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f32>,
        env_ids: PyReadonlyArray1<'_, i64>,
        buffers: &Bound<'_, PyTuple>,
    ) -> PyResult<()> {
        guarded("VecEnv.step_envs", || {
            let (n, ad) = (self.pool.num_envs(), self.pool.action_dim());
            let ids = env_ids_vec(&env_ids, n)?;
            let a = action_slice(&actions, ids.len(), ad, Some(&ids))?;
            let mut o = outs(buffers)?;
            let pool = &mut self.pool;
            let b = py.detach(|| pool.step_envs(a, &ids)).map_err(value_err)?;
            Self::write_rows(b, ids.iter().copied(), &mut o, n)
        })
    }

    /// Queues actions (k × action_dim) for `env_ids` without waiting (EnvPool's `send`).
    fn send(
        &mut self,
        actions: PyReadonlyArray2<'_, f32>,
        env_ids: PyReadonlyArray1<'_, i64>,
    ) -> PyResult<()> {
        guarded("VecEnv.send", || {
            let (n, ad) = (self.pool.num_envs(), self.pool.action_dim());
            let ids = env_ids_vec(&env_ids, n)?;
            let a = action_slice(&actions, ids.len(), ad, Some(&ids))?;
            self.pool.send(a, &ids).map_err(value_err)
        })
    }

    /// Waits for the first `batch_size` finished environments and writes their rows (in
    /// finishing order, ids into `env_ids`) into batch-size buffers; GIL released while waiting.
    fn recv(
        &mut self,
        py: Python<'_>,
        mut env_ids: PyReadwriteArray1<'_, i64>,
        buffers: &Bound<'_, PyTuple>,
    ) -> PyResult<()> {
        guarded("VecEnv.recv", || {
            let bs = self.batch_size;
            let mut o = outs(buffers)?;
            let pool = &mut self.pool;
            let b = py.detach(|| pool.recv()).map_err(value_err)?;
            let ids = slice_mut(&mut env_ids, "env_ids", bs)?;
            for (k, id) in ids.iter_mut().enumerate() {
                *id = b.env_ids[k] as i64;
            }
            Self::write_rows(b, 0..bs, &mut o, bs)
        })
    }
}

fn env_ids_vec(ids: &PyReadonlyArray1<'_, i64>, n: usize) -> PyResult<Vec<usize>> {
    let mut out = Vec::with_capacity(ids.len());
    let mut seen = vec![false; n];
    for &e in ids.as_array().iter() {
        if e < 0 || e as usize >= n {
            return Err(PyValueError::new_err(format!(
                "env id {e} out of range 0..{n}"
            )));
        }
        if std::mem::replace(&mut seen[e as usize], true) {
            return Err(PyValueError::new_err(format!("env id {e} given twice")));
        }
        out.push(e as usize);
    }
    Ok(out)
}

/// Runs one `locoref run` episode and returns its figures as JSON text (the same figures
/// `locoref run --json` writes).
#[pyfunction]
#[pyo3(signature = (controller, vx=0.8, vy=0.0, yaw_rate=0.0, duration=20.0, seed=0, push=None, push_time=1.2, config=None, overrides=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn run_episode(
    py: Python<'_>,
    controller: &str,
    vx: f64,
    vy: f64,
    yaw_rate: f64,
    duration: f64,
    seed: u64,
    push: Option<[f64; 3]>,
    push_time: f64,
    config: Option<PathBuf>,
    overrides: Vec<String>,
) -> PyResult<String> {
    guarded("run_episode", || {
        let controller =
            ControllerRef::parse_accepting(controller, RefForm::EPISODE).map_err(value_err)?;
        let episode = EpisodeOptions {
            controller: Some(controller),
            vx,
            vy,
            yaw_rate,
            duration,
            seed,
            push,
            push_time,
            config,
            sets: overrides,
        };
        let model = model()?;
        let v = py
            .detach(|| locoref::run_figures(model, &episode))
            .map_err(value_err)?;
        Ok(v.to_string())
    })
}

/// Compares result folders side by side (`locoref report`): the comparison's JSON text (per
/// set and per instance, plain keys) with its Markdown under "markdown"; with `out`,
/// comparison.{md,json} and the figures are written there.
#[pyfunction]
#[pyo3(signature = (results, out=None))]
fn report(py: Python<'_>, results: Vec<PathBuf>, out: Option<PathBuf>) -> PyResult<String> {
    guarded("report", || {
        if results.is_empty() {
            return Err(PyValueError::new_err("results must not be empty"));
        }
        let (md, mut json) = py
            .detach(|| locoref_eval::job::compare_results(&results, out.as_deref()))
            .map_err(value_err)?;
        json["markdown"] = md.into();
        Ok(json.to_string())
    })
}

/// Runs the evaluation protocol (`locoref eval`) for `controllers` into `out` and returns the
/// summary JSON text (the figures `locoref eval --json` writes). Prints nothing on stdout;
/// with `progress`, the CLI's progress lines go to stderr.
#[pyfunction]
#[pyo3(signature = (controllers, out, grid="quick", episodes=None, no_extension=false, name=None, instance=None, seed=0, threads=None, nominal=5, config=None, overrides=Vec::new(), disturbance="velocity_jump", directions=None, durations=Vec::new(), recovery=false, shard=None, merge=Vec::new(), progress=true, terrain=None))]
#[allow(clippy::too_many_arguments)]
fn evaluate(
    py: Python<'_>,
    controllers: Vec<String>,
    out: PathBuf,
    grid: &str,
    episodes: Option<u32>,
    no_extension: bool,
    name: Option<String>,
    instance: Option<String>,
    seed: u64,
    threads: Option<usize>,
    nominal: u32,
    config: Option<PathBuf>,
    overrides: Vec<String>,
    disturbance: &str,
    directions: Option<String>,
    durations: Vec<f64>,
    recovery: bool,
    shard: Option<String>,
    merge: Vec<PathBuf>,
    progress: bool,
    terrain: Option<String>,
) -> PyResult<String> {
    guarded("evaluate", || {
        let shard = shard
            .map(|s| s.parse::<locoref_eval::Shard>())
            .transpose()
            .map_err(value_err)?;
        let controllers = controllers
            .iter()
            .map(|c| ControllerRef::parse_accepting(c, RefForm::EVAL))
            .collect::<Result<Vec<_>, _>>()
            .map_err(value_err)?;
        let request = locoref::eval::EvalRequest {
            controllers,
            name,
            grid: grid.to_string(),
            episodes,
            no_extension,
            out: out.clone(),
            instance,
            seed,
            threads,
            nominal,
            disturbance: locoref::eval::parse_disturbance(disturbance).map_err(value_err)?,
            directions,
            durations,
            recovery,
            terrain,
            sets: overrides,
            config,
            shard,
            merge,
        };
        let job = request.job().map_err(value_err)?;
        std::fs::create_dir_all(&out)
            .map_err(|e| PyValueError::new_err(format!("cannot create {}: {e}", out.display())))?;
        // the figures are also left beside the results, as `locoref eval --json` would
        let json = match shard {
            None => out.join("summary.json"),
            Some(sh) => out
                .join("cache")
                .join(locoref_eval::runner::SHARDS_DIR)
                .join(format!("status-{}-of-{}.json", sh.index, sh.count)),
        };
        let quiet = |_: &locoref_eval::job::EvalEvent| {};
        let on_event: &(dyn Fn(&locoref_eval::job::EvalEvent) + Sync) = if progress {
            &locoref::cli::print::print_eval_event
        } else {
            &quiet
        };
        let outcome = py
            .detach(|| locoref::eval::run_eval(&job, Some(&json), on_event))
            .map_err(value_err)?;
        Ok(outcome.summary_json().to_string())
    })
}

/// A controller string in the one grammar every front end shares ([`ControllerRef`]): its
/// canonical spelling among the forms `form` accepts ("episode": run, replay, DeployStack;
/// "eval": the protocol); a path to an existing file is read as `policy:PATH`. With
/// `absolute`, a policy's path is made absolute and must name a file (for workers that run in
/// another directory).
#[pyfunction]
#[pyo3(signature = (controller, form="episode", absolute=false))]
fn controller_arg(controller: &str, form: &str, absolute: bool) -> PyResult<String> {
    guarded("controller_arg", || {
        let accepted = match form {
            "episode" => RefForm::EPISODE,
            "eval" => RefForm::EVAL,
            other => {
                return Err(PyValueError::new_err(format!(
                    "form must be 'episode' or 'eval', got '{other}'"
                )))
            }
        };
        let r = match ControllerRef::parse_accepting(controller, accepted) {
            Ok(r) => r,
            Err(_) if !controller.is_empty() && std::path::Path::new(controller).is_file() => {
                ControllerRef::Policy(PathBuf::from(controller))
            }
            Err(e) => {
                return Err(PyValueError::new_err(format!(
                    "{e} (or the path of a checkpoint: no file '{controller}')"
                )))
            }
        };
        match r {
            ControllerRef::Policy(p) if absolute => {
                let abs = std::path::absolute(&p).map_err(|e| {
                    PyValueError::new_err(format!("controller '{controller}': {e}"))
                })?;
                if !abs.is_file() {
                    return Err(PyValueError::new_err(format!(
                        "controller '{controller}': no checkpoint at {}",
                        abs.display()
                    )));
                }
                Ok(ControllerRef::Policy(abs).to_string())
            }
            r => Ok(r.to_string()),
        }
    })
}

/// The status of a reproduction plan's jobs in `out` as JSON text (`locoref reproduce
/// --status --json`: per job name, kind, state, `after`, progress, result).
#[pyfunction]
fn plan_status(py: Python<'_>, plan: PathBuf, out: PathBuf) -> PyResult<String> {
    guarded("plan_status", || {
        let v = py
            .detach(|| locoref::plan::plan_status(&plan, &out))
            .map_err(value_err)?;
        Ok(v.to_string())
    })
}

/// Runs one job of a reproduction plan (an eval job optionally as shard "K/N") in `out`;
/// returns `{"job", "done", "complete"}` as JSON text (the cluster driver's unit of work).
#[pyfunction]
#[pyo3(signature = (plan, out, job, threads=None, shard=None))]
fn run_plan_job(
    py: Python<'_>,
    plan: PathBuf,
    out: PathBuf,
    job: String,
    threads: Option<usize>,
    shard: Option<String>,
) -> PyResult<String> {
    guarded("run_plan_job", || {
        let shard = shard
            .map(|s| s.parse::<locoref_eval::Shard>())
            .transpose()
            .map_err(value_err)?;
        let v = py
            .detach(|| {
                locoref::plan::run_single_job(
                    &plan,
                    &out,
                    &job,
                    threads,
                    shard,
                    &locoref::cli::print::print_plan_event,
                )
            })
            .map_err(value_err)?;
        Ok(v.to_string())
    })
}

/// The live runner holding a plan folder's `reproduce.lock` other than this process, as JSON
/// text `{"pid", "jobs", "stopped"}`, or None (the check `locoref reproduce` makes).
#[pyfunction]
fn plan_lock_holder(out: PathBuf) -> Option<String> {
    locoref::plan::other_holder(&out).map(|locoref::plan::LiveLock { pid, jobs, stopped }| {
        serde_json::json!({"pid": pid, "jobs": jobs, "stopped": stopped}).to_string()
    })
}

/// Writes a plan folder's `reproduce.lock` for this process running `jobs` (a driver that runs
/// several jobs at once), with the fields of the JSON object `extra` beside them.
#[pyfunction]
fn write_plan_lock(out: PathBuf, jobs: Vec<String>, extra: &str) -> PyResult<()> {
    let extra: serde_json::Value = serde_json::from_str(extra).map_err(value_err)?;
    locoref::plan::write_driver_lock(&out, &jobs, &extra).map_err(value_err)
}

/// A trained policy: normalized observation → deterministic actor mean (frozen normalizer).
#[pyclass(module = "locoref._native")]
struct NativePolicy {
    policy: locoref_rl::Policy,
    max_batch: usize,
    metadata: String,
    /// The checkpoint without its optimizer state, for `export_onnx`.
    checkpoint: locoref_rl::Checkpoint,
    path: PathBuf,
}

#[pymethods]
impl NativePolicy {
    /// Loads a `locoref train` checkpoint (safetensors) for batches up to `max_batch`.
    #[new]
    #[pyo3(signature = (path, max_batch=4096))]
    fn new(path: PathBuf, max_batch: usize) -> PyResult<Self> {
        guarded("Policy.load", || {
            let mut ck = locoref_rl::Checkpoint::load(&path)
                .map_err(|e| PyValueError::new_err(format!("{}: {e}", path.display())))?;
            let policy = locoref_rl::Policy::from_checkpoint(&ck, max_batch.max(1))
                .map_err(|e| PyValueError::new_err(format!("{}: {e}", path.display())))?;
            let metadata = serde_json::to_string(&ck.metadata).map_err(value_err)?;
            ck.extra.clear();
            Ok(NativePolicy {
                policy,
                max_batch: max_batch.max(1),
                metadata,
                checkpoint: ck,
                path,
            })
        })
    }

    /// Observation width.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.policy.obs_dim()
    }

    /// Action width.
    #[getter]
    fn action_dim(&self) -> usize {
        self.policy.act_dim()
    }

    /// The bound actions are clipped to (±).
    #[getter]
    fn action_bound(&self) -> f32 {
        self.policy.action_bound()
    }

    /// The checkpoint's metadata (training config, seed, transitions) as JSON text.
    #[getter]
    fn metadata_json(&self) -> String {
        self.metadata.clone()
    }

    /// Writes the policy as an ONNX model to `out` (atomically; what `locoref export` writes);
    /// returns the model's metadata_props as JSON text.
    fn export_onnx(&self, out: PathBuf) -> PyResult<String> {
        guarded("Policy.export_onnx", || {
            let m = locoref_rl::onnx::export_checkpoint(&self.checkpoint, &self.path, &out)
                .map_err(value_err)?;
            let props: serde_json::Map<String, serde_json::Value> = m
                .metadata
                .into_iter()
                .map(|(k, v)| (k, serde_json::Value::String(v)))
                .collect();
            Ok(serde_json::Value::Object(props).to_string())
        })
    }

    /// Deterministic actions for a batch of raw observations (rows × obs_dim, float32).
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
        guarded("Policy.act", || {
            let (od, ad) = (self.policy.obs_dim(), self.policy.act_dim());
            let shape = obs.as_array().shape().to_vec();
            if shape.len() != 2 || shape[1] != od {
                return Err(PyValueError::new_err(format!(
                    "observations must have shape (rows, {od}), got {shape:?}"
                )));
            }
            let o = obs.as_slice().map_err(|_| {
                PyValueError::new_err("observations must be a C-contiguous float32 array")
            })?;
            let rows = shape[0];
            let mut actions = vec![0.0f32; rows * ad];
            for (oc, ac) in o
                .chunks(self.max_batch * od)
                .zip(actions.chunks_mut(self.max_batch * ad))
            {
                self.policy.act(oc, ac);
            }
            PyArray1::from_vec(py, actions)
                .reshape([rows, ad])
                .map_err(value_err)
        })
    }
}

/// The deployable 500 Hz stack: IMU and encoder readings and a command in, a joint command
/// out (see `locoref_deploy`).
#[pyclass(module = "locoref._native", unsendable)]
struct NativeDeployStack {
    stack: locoref_deploy::DeployStack,
}

fn array_n<const N: usize>(what: &str, v: &[f64]) -> PyResult<[f64; N]> {
    v.try_into().map_err(|_| {
        PyValueError::new_err(format!("{what} must have {N} entries, got {}", v.len()))
    })
}

#[pymethods]
impl NativeDeployStack {
    /// A stack for `controller` (backbone, proposed:robot, proposed, proposed:s<seed>, proposed:local or
    /// policy:PATH).
    #[new]
    #[pyo3(signature = (controller, config=None, overrides=Vec::new()))]
    fn new(controller: &str, config: Option<PathBuf>, overrides: Vec<String>) -> PyResult<Self> {
        guarded("DeployStack", || {
            let c =
                ControllerRef::parse_accepting(controller, RefForm::EPISODE).map_err(value_err)?;
            let stack = locoref::episode::deploy_stack(model()?, &c, config.as_deref(), &overrides)
                .map_err(value_err)?;
            Ok(NativeDeployStack { stack })
        })
    }

    /// One 2 ms tick: readings (quat w,x,y,z; gyro; accel; 12 q; 12 qd, paper joint order)
    /// and the command (vx, vy, yaw rate), optionally the four foot forces (N) → (tau_ff,
    /// q_des, qd_des, kp, kd, controlled).
    #[allow(clippy::type_complexity, clippy::too_many_arguments)]
    fn step(
        &mut self,
        quat: Vec<f64>,
        gyro: Vec<f64>,
        accel: Vec<f64>,
        q: Vec<f64>,
        qd: Vec<f64>,
        command: Vec<f64>,
        foot_force: Option<Vec<f64>>,
    ) -> PyResult<([f64; 12], [f64; 12], [f64; 12], [f64; 12], [f64; 12], bool)> {
        guarded("DeployStack.step", || {
            let qw: [f64; 4] = array_n("quat", &quat)?;
            let g: [f64; 3] = array_n("gyro", &gyro)?;
            let a: [f64; 3] = array_n("accel", &accel)?;
            let c: [f64; 3] = array_n("command", &command)?;
            let r = locoref_control::SensorReadings {
                imu_quat_wb: nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    qw[0], qw[1], qw[2], qw[3],
                )),
                gyro_b: nalgebra::Vector3::from(g),
                accel_b: nalgebra::Vector3::from(a),
                q: array_n("q", &q)?,
                qd: array_n("qd", &qd)?,
                foot_force: foot_force
                    .map(|f| array_n::<4>("foot_force", &f))
                    .transpose()?,
            };
            let cmd = locoref_control::Command {
                vx: c[0],
                vy: c[1],
                yaw_rate: c[2],
            };
            let out = *self.stack.step(&r, &cmd);
            let ok = self.stack.status() == locoref_deploy::StepStatus::Controlled;
            Ok((out.tau_ff, out.q_des, out.qd_des, out.kp, out.kd, ok))
        })
    }

    /// Starts over (gait phase 0; the estimator restarts from the next readings).
    fn reset(&mut self) {
        self.stack.reset();
    }

    /// The estimated base state: (position_w, velocity_w, quat w,x,y,z, omega_b).
    #[getter]
    fn state(&self) -> ([f64; 3], [f64; 3], [f64; 4], [f64; 3]) {
        let s = self.stack.state();
        let q = s.quat_wb.quaternion();
        (
            s.pos_w.into(),
            s.vel_w.into(),
            [q.w, q.i, q.j, q.k],
            s.omega_b.into(),
        )
    }

    /// Whether a learned policy supervises the backbone.
    #[getter]
    fn has_policy(&self) -> bool {
        self.stack.has_policy()
    }

    /// Steps whose readings were rejected (non-finite) since construction.
    #[getter]
    fn rejected_steps(&self) -> u64 {
        self.stack.rejected_steps()
    }
}

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<VecEnv>()?;
    m.add_class::<NativePolicy>()?;
    m.add_class::<NativeDeployStack>()?;
    m.add_function(wrap_pyfunction!(run_episode, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(controller_arg, m)?)?;
    m.add_function(wrap_pyfunction!(report, m)?)?;
    m.add_function(wrap_pyfunction!(plan_status, m)?)?;
    m.add_function(wrap_pyfunction!(run_plan_job, m)?)?;
    m.add_function(wrap_pyfunction!(plan_lock_holder, m)?)?;
    m.add_function(wrap_pyfunction!(write_plan_lock, m)?)?;
    m.add(
        "FALL_REASONS",
        vec!["", "base_contact", "roll", "pitch", "non_finite"],
    )?;
    Ok(())
}
