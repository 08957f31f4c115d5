//! `locoref reproduce`: a resumable runner for an experiment plan of train, eval and report jobs.
//!
//! A plan is a TOML file with `[[job]]` tables (see `configs/reproduce-paper.toml`). Every job
//! writes into `OUT/<job>/`; its state is derived from the files there, so a rerun after a crash
//! or `kill -9` continues the first unfinished job and never redoes a finished one:
//! - train: done when `final.safetensors` exists, `metrics.jsonl` reached the horizon and the
//!   progress evaluation of the newest checkpoint (if due) is done; else it resumes from its
//!   newest checkpoint,
//! - eval: done when `results.json` and `report.md` exist; else it reruns, and its cell cache
//!   skips the finished cells,
//! - report: done when `comparison.md` exists.
//!
//! `OUT/<job>/job.json` records the job's inputs (its spec, the effective configuration without
//! `train.threads` / `train.keep_checkpoints`, and for evals and reports the fingerprints of the
//! policies or results they read); a rerun whose inputs differ is refused, naming what changed.

use crate::log;
use locoref_env::config::{ActionGroup, DisturbanceMode};
use locoref_env::LocorefConfig;
use locoref_eval::controller::{ControllerRef, RefForm};
use locoref_eval::grid::GridSpec;
use locoref_eval::job::{fnv64, grid_preset, EvalJob};
use locoref_eval::runner::Shard;
use locoref_rl::run::{latest_checkpoint, TrainObserver, TrainRun, TrainStart};
use locoref_rl::IterationStats;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Format tag of `job.json`.
const JOB_FORMAT: &str = "locoref-reproduce-job-v1";
/// Lock file naming the process that runs the plan and its current job.
const LOCK_FILE: &str = "reproduce.lock";
/// Default transitions between progress evaluations of a train job.
const DEFAULT_PROGRESS_EVERY: u64 = 10_000_000;
/// Default episodes per cell of a progress evaluation (quick grid).
const DEFAULT_PROGRESS_EPISODES: u32 = 20;

/// Arguments of `locoref reproduce`.
pub struct ReproduceArgs {
    /// The plan (TOML with `[[job]]` tables).
    pub plan: PathBuf,
    /// Output folder: one subfolder per job.
    pub out: PathBuf,
    /// Worker threads for training (`train.threads`) and evaluation.
    pub threads: Option<usize>,
    /// Lower the process priority to nice 19 first.
    pub nice: bool,
    /// Only print the status table; run nothing.
    pub status: bool,
    /// Write the status (or, after a run, the final status) as JSON.
    pub json: Option<PathBuf>,
    /// Run only this job (its dependencies must be finished).
    pub only: Option<String>,
}

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobKind {
    /// PPO training (`locoref train`).
    Train,
    /// A disturbance-survival grid (`locoref eval`).
    Eval,
    /// A side-by-side comparison of eval results (`locoref report`).
    Report,
}

impl JobKind {
    /// The kind's plan spelling.
    fn name(self) -> &'static str {
        match self {
            JobKind::Train => "train",
            JobKind::Eval => "eval",
            JobKind::Report => "report",
        }
    }
}

/// One `[[job]]` table of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    /// Unique name ([a-z0-9_-]); also the job's folder.
    pub name: String,
    /// train, eval or report.
    pub kind: JobKind,
    /// Jobs that must finish first (eval and report jobs also depend on what they read).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub after: Vec<String>,
    /// train/eval: configuration file, relative to the working directory (default: built-in).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<PathBuf>,
    /// train: seed of the run; eval: base seed of the episode seeds (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// train/eval: `key=value` configuration overrides.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sets: Vec<String>,
    /// train: an action group held neutral (foothold, body_velocity, force, height, cadence).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ablation: Option<String>,
    /// train: transitions between progress evaluations (default 10 M; 0 turns them off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress_every: Option<u64>,
    /// train: episodes per cell of the progress evaluations' quick grid (default 20).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress_episodes: Option<u32>,
    /// eval: backbone, mpc or train:JOB (several train jobs: instances of one result set).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controllers: Option<Vec<String>>,
    /// eval: name of the result set (default: the controller's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set_name: Option<String>,
    /// eval: grid preset, paper or quick (default paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<String>,
    /// eval: episodes per cell (default: the preset's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episodes: Option<u32>,
    /// eval: velocity_jump (default) or force_pulse.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<DisturbanceMode>,
    /// eval: skip the c50 extension beyond the largest magnitude.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_extension: Option<bool>,
    /// eval: undisturbed full trajectories for the nominal characteristics (default 5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal: Option<u32>,
    /// report: eval jobs to compare (the first is the reference of the c50 deltas).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub results: Option<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanFile {
    #[serde(default)]
    job: Vec<JobSpec>,
}

/// A validated plan: jobs in file order and the indices each depends on.
pub struct Plan {
    /// Jobs in file order.
    pub jobs: Vec<JobSpec>,
    /// Dependencies of each job (explicit `after` plus what it reads), as job indices.
    pub deps: Vec<Vec<usize>>,
}

/// A controller string of an eval job: backbone, mpc or train:JOB.
fn parse_controller(s: &str) -> Result<ControllerRef, String> {
    ControllerRef::parse_accepting(s, RefForm::PLAN)
}

fn parse_ablation(s: &str) -> Result<ActionGroup, String> {
    toml::Value::String(s.replace('-', "_"))
        .try_into::<ActionGroup>()
        .map_err(|_| {
            format!("ablation `{s}` must be one of foothold, body_velocity, force, height, cadence")
        })
}

impl Plan {
    /// Reads and validates a plan file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read plan {}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| format!("plan {}: {e}", path.display()))
    }

    /// Parses and validates a plan: keys, kinds, names, references, dependencies and cycles.
    pub fn parse(text: &str) -> Result<Self, String> {
        let file: PlanFile = toml::from_str(text).map_err(|e| e.to_string())?;
        let jobs = file.job;
        if jobs.is_empty() {
            return Err("the plan has no [[job]] tables".into());
        }
        let index: BTreeMap<&str, usize> = {
            let mut m = BTreeMap::new();
            for (i, j) in jobs.iter().enumerate() {
                if j.name.is_empty()
                    || !j.name.chars().all(|c| {
                        c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-'
                    })
                {
                    return Err(format!(
                        "job name `{}` must be non-empty and use only a-z, 0-9, _ and -",
                        j.name
                    ));
                }
                if m.insert(j.name.as_str(), i).is_some() {
                    return Err(format!("job name `{}` is used twice", j.name));
                }
            }
            m
        };
        let mut deps = Vec::with_capacity(jobs.len());
        for j in &jobs {
            let what = format!("job `{}` ({})", j.name, j.kind.name());
            // keys that belong to other kinds
            let keys: [(&str, bool, &[JobKind]); 14] = [
                (
                    "config",
                    j.config.is_some(),
                    &[JobKind::Train, JobKind::Eval],
                ),
                ("seed", j.seed.is_some(), &[JobKind::Train, JobKind::Eval]),
                ("sets", !j.sets.is_empty(), &[JobKind::Train, JobKind::Eval]),
                ("ablation", j.ablation.is_some(), &[JobKind::Train]),
                (
                    "progress_every",
                    j.progress_every.is_some(),
                    &[JobKind::Train],
                ),
                (
                    "progress_episodes",
                    j.progress_episodes.is_some(),
                    &[JobKind::Train],
                ),
                ("controllers", j.controllers.is_some(), &[JobKind::Eval]),
                ("set_name", j.set_name.is_some(), &[JobKind::Eval]),
                ("grid", j.grid.is_some(), &[JobKind::Eval]),
                ("episodes", j.episodes.is_some(), &[JobKind::Eval]),
                ("disturbance", j.disturbance.is_some(), &[JobKind::Eval]),
                ("no_extension", j.no_extension.is_some(), &[JobKind::Eval]),
                ("nominal", j.nominal.is_some(), &[JobKind::Eval]),
                ("results", j.results.is_some(), &[JobKind::Report]),
            ];
            for (key, set, kinds) in keys {
                if set && !kinds.contains(&j.kind) {
                    let names: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
                    return Err(format!(
                        "{what}: key `{key}` applies only to {} jobs",
                        names.join("/")
                    ));
                }
            }
            let mut d: Vec<usize> = Vec::new();
            for a in &j.after {
                let &k = index.get(a.as_str()).ok_or_else(|| {
                    format!("{what}: after = [..., \"{a}\"]: there is no job named `{a}`")
                })?;
                if a == &j.name {
                    return Err(format!("{what}: after names the job itself"));
                }
                d.push(k);
            }
            match j.kind {
                JobKind::Train => {
                    if let Some(a) = &j.ablation {
                        parse_ablation(a).map_err(|e| format!("{what}: {e}"))?;
                    }
                    if j.progress_episodes == Some(0) {
                        return Err(format!("{what}: progress_episodes must be at least 1"));
                    }
                }
                JobKind::Eval => {
                    let cs = j
                        .controllers
                        .as_ref()
                        .filter(|c| !c.is_empty())
                        .ok_or_else(|| format!("{what}: needs controllers = [...]"))?;
                    let mut trains = 0;
                    for c in cs {
                        if let ControllerRef::TrainJob(t) =
                            parse_controller(c).map_err(|e| format!("{what}: {e}"))?
                        {
                            trains += 1;
                            let &k = index.get(t.as_str()).ok_or_else(|| {
                                format!("{what}: controller `{c}`: there is no job named `{t}`")
                            })?;
                            if jobs[k].kind != JobKind::Train {
                                return Err(format!(
                                        "{what}: controller `{c}`: job `{t}` is a {} job, not a train job",
                                        jobs[k].kind.name()
                                    ));
                            }
                            // an eval depends on the policies it reads (implicit `after`)
                            d.push(k);
                        }
                    }
                    if cs.len() > 1 && trains != cs.len() {
                        return Err(format!(
                            "{what}: several controllers are instances of one result set: all must be train:JOB"
                        ));
                    }
                    if let Some(g) = &j.grid {
                        if g != "paper" && g != "quick" {
                            return Err(format!(
                                "{what}: grid must be \"paper\" or \"quick\", got \"{g}\""
                            ));
                        }
                    }
                    if j.episodes == Some(0) {
                        return Err(format!("{what}: episodes must be at least 1"));
                    }
                }
                JobKind::Report => {
                    let rs = j
                        .results
                        .as_ref()
                        .filter(|r| !r.is_empty())
                        .ok_or_else(|| format!("{what}: needs results = [eval jobs]"))?;
                    for r in rs {
                        let &k = index.get(r.as_str()).ok_or_else(|| {
                            format!("{what}: results: there is no job named `{r}`")
                        })?;
                        if jobs[k].kind != JobKind::Eval {
                            return Err(format!(
                                "{what}: results: job `{r}` is a {} job, not an eval job",
                                jobs[k].kind.name()
                            ));
                        }
                        d.push(k);
                    }
                }
            }
            d.sort_unstable();
            d.dedup();
            deps.push(d);
        }
        let plan = Plan { jobs, deps };
        plan.check_cycles()?;
        Ok(plan)
    }

    /// Refuses dependency cycles, naming the jobs on the cycle.
    fn check_cycles(&self) -> Result<(), String> {
        // 0 unvisited, 1 on the stack, 2 finished
        fn visit(
            p: &Plan,
            i: usize,
            mark: &mut [u8],
            stack: &mut Vec<usize>,
        ) -> Result<(), String> {
            mark[i] = 1;
            stack.push(i);
            for &d in &p.deps[i] {
                if mark[d] == 1 {
                    let from = stack.iter().position(|&s| s == d).unwrap_or(0);
                    let mut names: Vec<&str> = stack[from..]
                        .iter()
                        .map(|&s| p.jobs[s].name.as_str())
                        .collect();
                    names.push(&p.jobs[d].name);
                    return Err(format!("dependency cycle: {}", names.join(" -> ")));
                }
                if mark[d] == 0 {
                    visit(p, d, mark, stack)?;
                }
            }
            stack.pop();
            mark[i] = 2;
            Ok(())
        }
        let mut mark = vec![0u8; self.jobs.len()];
        for i in 0..self.jobs.len() {
            if mark[i] == 0 {
                visit(self, i, &mut mark, &mut Vec::new())?;
            }
        }
        Ok(())
    }
}

fn e2s(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    locoref_eval::io::atomic_write(path, bytes).map_err(e2s)
}

fn create_dir(path: &Path) -> Result<(), String> {
    std::fs::create_dir_all(path).map_err(|e| format!("cannot create {}: {e}", path.display()))
}

/// The key of a `key=value` override.
fn set_key(s: &str) -> &str {
    s.split_once('=').map_or(s, |(k, _)| k).trim()
}

/// The configuration without the keys that do not change results.
fn canonical(cfg: &LocorefConfig) -> LocorefConfig {
    let mut c = cfg.clone();
    c.train.threads = 0;
    c.train.keep_checkpoints = 0;
    c
}

/// Transitions as millions for folder names: 10000000 → "10M", 1024 → "0.001024M".
fn millions_label(t: u64) -> String {
    let (whole, frac) = (t / 1_000_000, t % 1_000_000);
    if frac == 0 {
        format!("{whole}M")
    } else {
        let f = format!("{frac:06}");
        format!("{whole}.{}M", f.trim_end_matches('0'))
    }
}

fn fmt_duration(s: f64) -> String {
    let s = s.max(0.0) as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

fn file_fingerprint(path: &Path) -> Result<String, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    Ok(format!("{:016x}", fnv64(&bytes)))
}

/// Flattens JSON objects into `a.b.c` paths with printed leaf values.
fn flatten(prefix: &str, v: &Value, out: &mut BTreeMap<String, String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&p, x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// Human-readable differences `path: old -> new` between two JSON values (at most 8).
fn json_diff(prefix: &str, old: &Value, new: &Value) -> Vec<String> {
    let (mut a, mut b) = (BTreeMap::new(), BTreeMap::new());
    flatten(prefix, old, &mut a);
    flatten(prefix, new, &mut b);
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let unset = "(unset)".to_string();
    let diffs: Vec<String> = keys
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| {
            format!(
                "{k}: {} -> {}",
                a.get(k).unwrap_or(&unset),
                b.get(k).unwrap_or(&unset)
            )
        })
        .collect();
    let n = diffs.len();
    let mut out: Vec<String> = diffs.into_iter().take(8).collect();
    if n > 8 {
        out.push(format!("and {} more", n - 8));
    }
    out
}

/// The plan runner's view of one output folder.
struct Runner<'a> {
    plan: &'a Plan,
    out: PathBuf,
    threads: Option<usize>,
}

/// Why a job cannot run: its recorded inputs differ from the plan's.
struct Mismatch(String);

impl Runner<'_> {
    fn dir(&self, i: usize) -> PathBuf {
        self.out.join(&self.plan.jobs[i].name)
    }

    fn job_index(&self, name: &str) -> usize {
        self.plan
            .jobs
            .iter()
            .position(|j| j.name == name)
            .expect("validated job name")
    }

    /// The effective training configuration of a train job.
    fn train_config(&self, i: usize) -> Result<LocorefConfig, String> {
        let j = &self.plan.jobs[i];
        let base = match &j.config {
            Some(p) => LocorefConfig::load(p)?,
            None => LocorefConfig::default(),
        };
        let mut sets = j.sets.clone();
        if !sets.iter().any(|s| set_key(s) == "train.keep_checkpoints") {
            sets.push("train.keep_checkpoints=1".into());
        }
        if let Some(n) = self.threads {
            sets.push(format!("train.threads={n}"));
        }
        let mut cfg = base
            .with_overrides(&sets)
            .map_err(|e| format!("job `{}`: {e}", j.name))?;
        if let Some(a) = &j.ablation {
            let g = parse_ablation(a).map_err(|e| format!("job `{}`: {e}", j.name))?;
            if !cfg.env.ablations.contains(&g) {
                cfg.env.ablations.push(g);
            }
        }
        Ok(cfg)
    }

    /// The configuration an eval job passes: `config`, `sets` and the disturbance mode.
    #[allow(clippy::type_complexity)]
    fn eval_config(
        &self,
        i: usize,
    ) -> Result<(Option<LocorefConfig>, Vec<String>, DisturbanceMode), String> {
        let j = &self.plan.jobs[i];
        let cfg = match &j.config {
            Some(p) => Some(LocorefConfig::load(p)?),
            None => None,
        };
        let mode = j.disturbance.unwrap_or(DisturbanceMode::VelocityJump);
        // validate now so a bad key fails before any job runs
        Self::effective_eval_config(&cfg, &j.sets, mode)
            .map_err(|e| format!("job `{}`: {e}", j.name))?;
        Ok((cfg, j.sets.clone(), mode))
    }

    /// The configuration an eval job's fixed controllers run with.
    fn effective_eval_config(
        cfg: &Option<LocorefConfig>,
        sets: &[String],
        mode: DisturbanceMode,
    ) -> Result<LocorefConfig, String> {
        let mut c = cfg.clone().unwrap_or_default().with_overrides(sets)?;
        c.env.disturbance.mode = mode;
        Ok(c)
    }

    /// The job's input record (`job.json` content); `None` while its inputs do not exist yet.
    fn record(&self, i: usize) -> Result<Option<Value>, String> {
        let j = &self.plan.jobs[i];
        let mut spec = j.clone();
        spec.after.clear(); // ordering only, not an input
        spec.sets
            .retain(|s| !matches!(set_key(s), "train.threads" | "train.keep_checkpoints"));
        let (config, inputs) = match j.kind {
            JobKind::Train => (
                serde_json::to_value(canonical(&self.train_config(i)?)).map_err(e2s)?,
                json!({}),
            ),
            JobKind::Eval => {
                let (cfg, sets, mode) = self.eval_config(i)?;
                let cfg = Self::effective_eval_config(&cfg, &sets, mode)?;
                let mut inputs = serde_json::Map::new();
                for c in j.controllers.iter().flatten() {
                    if let Ok(ControllerRef::TrainJob(t)) = parse_controller(c) {
                        let p = self.out.join(&t).join("final.safetensors");
                        if !p.exists() {
                            return Ok(None);
                        }
                        inputs.insert(t.clone(), file_fingerprint(&p)?.into());
                    }
                }
                (
                    serde_json::to_value(canonical(&cfg)).map_err(e2s)?,
                    Value::Object(inputs),
                )
            }
            JobKind::Report => {
                let mut inputs = serde_json::Map::new();
                for r in j.results.iter().flatten() {
                    let p = self.out.join(r).join(locoref_eval::report::RESULTS_FILE);
                    if !p.exists() {
                        return Ok(None);
                    }
                    inputs.insert(r.clone(), file_fingerprint(&p)?.into());
                }
                (Value::Null, Value::Object(inputs))
            }
        };
        let spec = serde_json::to_value(&spec).map_err(e2s)?;
        let body = json!({"spec": spec, "config": config, "inputs": inputs});
        let fp = format!(
            "{:016x}",
            fnv64(serde_json::to_string(&body).map_err(e2s)?.as_bytes())
        );
        Ok(Some(json!({
            "format": JOB_FORMAT,
            "job": j.name,
            "kind": j.kind.name(),
            "spec": body["spec"],
            "config": body["config"],
            "inputs": body["inputs"],
            "fingerprint": fp,
        })))
    }

    /// Compares the job folder with the plan: `Ok(Err(..))` when they disagree.
    fn check(&self, i: usize) -> Result<Result<(), Mismatch>, String> {
        let j = &self.plan.jobs[i];
        let dir = self.dir(i);
        let Some(rec) = self.record(i)? else {
            return Ok(Ok(()));
        };
        let job_json = dir.join("job.json");
        if job_json.exists() {
            let old: Value = serde_json::from_str(
                &std::fs::read_to_string(&job_json)
                    .map_err(|e| format!("cannot read {}: {e}", job_json.display()))?,
            )
            .map_err(|e| format!("{}: {e}", job_json.display()))?;
            if old["fingerprint"] == rec["fingerprint"] {
                return Ok(Ok(()));
            }
            // The recorded configuration as this build reads it: keys added to the schema
            // after the job started take their defaults, exactly as `train --resume` of the
            // run's own config.toml would. Only a difference in a key both know is a change.
            let old_config = if old["config"].is_object() {
                serde_json::from_value::<LocorefConfig>(old["config"].clone())
                    .ok()
                    .and_then(|c| serde_json::to_value(canonical(&c)).ok())
                    .unwrap_or_else(|| old["config"].clone())
            } else {
                old["config"].clone()
            };
            let mut diffs = Vec::new();
            diffs.extend(json_diff("spec", &old["spec"], &rec["spec"]));
            diffs.extend(json_diff("config", &old_config, &rec["config"]));
            diffs.extend(json_diff("inputs", &old["inputs"], &rec["inputs"]));
            if diffs.is_empty() {
                // same inputs under the newer schema: record them in its form
                println!(
                    "job `{}`: recorded inputs carried over to this build's configuration keys",
                    j.name
                );
                crate::write_json_atomic(&job_json, &rec)?;
                return Ok(Ok(()));
            }
            return Ok(Err(Mismatch(format!(
                "job `{}`: its inputs changed since {} was started ({}); refusing to mix results: \
                 restore the plan, or move that folder away to redo the job",
                j.name,
                dir.display(),
                diffs.join("; ")
            ))));
        }
        if j.kind == JobKind::Train {
            let cfg_path = dir.join("config.toml");
            if cfg_path.exists() {
                let found = canonical(&LocorefConfig::load(&cfg_path)?);
                let found = serde_json::to_value(found).map_err(e2s)?;
                let diffs = json_diff("config", &found, &rec["config"]);
                if !diffs.is_empty() {
                    return Ok(Err(Mismatch(format!(
                        "job `{}`: {} holds a training run with another configuration ({}); \
                         refusing to adopt it: fix the plan or move the folder away",
                        j.name,
                        dir.display(),
                        diffs.join("; ")
                    ))));
                }
                if let Some((_, ck)) = latest_checkpoint(&dir) {
                    let side = ck.with_extension("json");
                    let seed = std::fs::read_to_string(&side)
                        .ok()
                        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
                        .and_then(|v| v["seed"].as_u64());
                    let want = j.seed.unwrap_or(0);
                    if let Some(s) = seed.filter(|&s| s != want) {
                        return Ok(Err(Mismatch(format!(
                            "job `{}`: {} holds a training run with seed {s}, the plan says seed {want}; \
                             refusing to adopt it",
                            j.name,
                            dir.display()
                        ))));
                    }
                }
            }
        }
        Ok(Ok(()))
    }

    /// Writes `job.json` if absent (after [`Runner::check`] accepted the folder).
    fn record_inputs(&self, i: usize) -> Result<(), String> {
        let dir = self.dir(i);
        let p = dir.join("job.json");
        if p.exists() {
            return Ok(());
        }
        let rec = self.record(i)?.ok_or_else(|| {
            format!(
                "job `{}`: its inputs are not there yet",
                self.plan.jobs[i].name
            )
        })?;
        if dir.join("config.toml").exists() || dir.join("cache").exists() {
            println!(
                "adopting the existing {} for job `{}`",
                dir.display(),
                self.plan.jobs[i].name
            );
        }
        create_dir(&dir)?;
        crate::write_json_atomic(&p, &rec)
    }

    fn progress_every(&self, i: usize) -> u64 {
        self.plan.jobs[i]
            .progress_every
            .unwrap_or(DEFAULT_PROGRESS_EVERY)
    }

    /// Whether the checkpoint at `iteration` is the first at or past a multiple of progress_every.
    fn is_progress_point(&self, i: usize, cfg: &LocorefConfig, iteration: u64) -> bool {
        let p = self.progress_every(i);
        if p == 0 || iteration == 0 {
            return false;
        }
        let batch = cfg.train.batch_transitions() as u64;
        let every = cfg.train.checkpoint_every as u64;
        let prev = if iteration.is_multiple_of(every) {
            iteration - every
        } else {
            iteration - iteration % every
        };
        iteration * batch / p > prev * batch / p
    }

    /// The progress evaluation folder of a checkpoint.
    fn progress_dir(&self, i: usize, cfg: &LocorefConfig, iteration: u64) -> PathBuf {
        let t = iteration * cfg.train.batch_transitions() as u64;
        self.dir(i).join("progress").join(millions_label(t))
    }

    /// Whether the newest checkpoint still owes its progress evaluation.
    fn progress_pending(&self, i: usize, cfg: &LocorefConfig) -> bool {
        latest_checkpoint(&self.dir(i)).is_some_and(|(it, _)| {
            self.is_progress_point(i, cfg, it) && !eval_done(&self.progress_dir(i, cfg, it))
        })
    }

    /// Runs the progress evaluation of the checkpoint at `iteration` if it is due and not done.
    fn progress_eval(
        &self,
        i: usize,
        cfg: &LocorefConfig,
        iteration: u64,
        ck: &Path,
    ) -> Result<(), String> {
        if !self.is_progress_point(i, cfg, iteration) {
            return Ok(());
        }
        let pdir = self.progress_dir(i, cfg, iteration);
        if eval_done(&pdir) {
            return Ok(());
        }
        let j = &self.plan.jobs[i];
        let t = iteration * cfg.train.batch_transitions() as u64;
        println!(
            "== progress evaluation of job `{}` at {} transitions (iteration {iteration}) into {}",
            j.name,
            t,
            pdir.display()
        );
        create_dir(&pdir)?;
        // a copy of the checkpoint, so that pruning does not remove the evaluated policy
        let policy = pdir.join("policy.safetensors");
        for (from, to) in [
            (ck.to_path_buf(), policy.clone()),
            (ck.with_extension("json"), policy.with_extension("json")),
        ] {
            let bytes =
                std::fs::read(&from).map_err(|e| format!("cannot read {}: {e}", from.display()))?;
            atomic_write(&to, &bytes)?;
        }
        crate::write_json_atomic(
            &pdir.join("point.json"),
            &json!({"iteration": iteration, "transitions": t}),
        )?;
        let mut job = EvalJob::new(
            vec![ControllerRef::Policy(policy)],
            grid_preset(
                "quick",
                Some(j.progress_episodes.unwrap_or(DEFAULT_PROGRESS_EPISODES)),
                false,
            )?,
            pdir,
        );
        job.name = Some(j.name.clone());
        job.threads = self.threads;
        job.nominal = 0;
        log::run_eval(&job, None)?;
        write_progress_table(&self.dir(i))
    }

    fn run_train(&self, i: usize) -> Result<(), String> {
        let j = &self.plan.jobs[i];
        let dir = self.dir(i);
        let cfg = self.train_config(i)?;
        create_dir(&dir)?;
        // a progress evaluation interrupted by the last session
        if let Some((it, ck)) = latest_checkpoint(&dir) {
            self.progress_eval(i, &cfg, it, &ck)?;
        }
        let start = if latest_checkpoint(&dir).is_some() {
            TrainStart::Resume {
                sets: Vec::new(),
                threads: Some(cfg.train.threads),
                keep_checkpoints: Some(cfg.train.keep_checkpoints),
            }
        } else {
            let cfg_path = dir.join("config.toml");
            atomic_write(&cfg_path, toml::to_string(&cfg).map_err(e2s)?.as_bytes())?;
            TrainStart::New(LocorefConfig::load(&cfg_path)?)
        };
        let run = TrainRun {
            out: dir.clone(),
            seed: j.seed.unwrap_or(0),
            start,
        };
        let mut obs = ProgressEvals {
            runner: self,
            job: i,
            cfg: &cfg,
        };
        let outcome = locoref_rl::run::train_run(&run, &mut obs)?;
        print!("{}", outcome.text());
        Ok(())
    }

    fn run_eval(
        &self,
        i: usize,
        shard: Option<Shard>,
        shard_json: Option<PathBuf>,
    ) -> Result<(), String> {
        let j = &self.plan.jobs[i];
        let (config, sets, disturbance) = self.eval_config(i)?;
        let mut controllers = Vec::new();
        for c in j.controllers.iter().flatten() {
            controllers.push(match parse_controller(c)? {
                ControllerRef::TrainJob(t) => {
                    ControllerRef::Policy(self.out.join(&t).join("final.safetensors"))
                }
                fixed => fixed,
            });
        }
        let job = EvalJob {
            controllers,
            name: j.set_name.clone(),
            grid: grid_preset(
                j.grid.as_deref().unwrap_or("paper"),
                j.episodes,
                j.no_extension.unwrap_or(false),
            )?,
            out: self.dir(i),
            instance: None,
            seed: j.seed.unwrap_or(0),
            threads: self.threads,
            nominal: j.nominal.unwrap_or(5),
            config,
            sets,
            disturbance,
            shard,
            merge: Vec::new(),
        };
        let json = shard_json.unwrap_or_else(|| self.dir(i).join("summary.json"));
        log::run_eval(&job, Some(&json)).map(|_| ())
    }

    fn run_report(&self, i: usize) -> Result<(), String> {
        let paths: Vec<PathBuf> = self.plan.jobs[i]
            .results
            .iter()
            .flatten()
            .map(|r| self.out.join(r))
            .collect();
        let md = locoref_eval::job::compare_results(&paths, Some(&self.dir(i)))?;
        println!("{md}");
        Ok(())
    }

    /// Whether the job's outputs are complete.
    fn done(&self, i: usize) -> Result<bool, String> {
        let dir = self.dir(i);
        Ok(match self.plan.jobs[i].kind {
            JobKind::Train => {
                if !dir.join("final.safetensors").exists() {
                    return Ok(false);
                }
                let cfg = self.train_config(i)?;
                let reached = last_transitions(&dir) >= cfg.train.total_transitions;
                reached && !self.progress_pending(i, &cfg)
            }
            JobKind::Eval => eval_done(&dir),
            JobKind::Report => dir.join("comparison.md").exists(),
        })
    }

    fn run_job(&self, i: usize) -> Result<(), String> {
        match self.plan.jobs[i].kind {
            JobKind::Train => self.run_train(i),
            JobKind::Eval => self.run_eval(i, None, None),
            JobKind::Report => self.run_report(i),
        }
    }
}

/// A train job's observer: its log lines, and the progress evaluation of each checkpoint
/// that is due one.
struct ProgressEvals<'a, 'p> {
    runner: &'a Runner<'p>,
    job: usize,
    cfg: &'a LocorefConfig,
}

impl TrainObserver for ProgressEvals<'_, '_> {
    fn started(&mut self, s: &locoref_rl::run::SessionStart) {
        print!("{}", s.text());
    }
    fn iteration(&mut self, s: &IterationStats, _total: u64) {
        println!("{}", locoref_rl::run::iteration_line(s));
    }
    fn checkpoint(&mut self, iteration: u64, path: &Path) -> Result<(), String> {
        self.runner
            .progress_eval(self.job, self.cfg, iteration, path)
    }
}

fn eval_done(dir: &Path) -> bool {
    dir.join(locoref_eval::report::RESULTS_FILE).exists()
        && dir.join(locoref_eval::report::REPORT_FILE).exists()
}

fn read_metrics_lenient(dir: &Path) -> Vec<IterationStats> {
    let p = dir.join("metrics.jsonl");
    let Ok(text) = std::fs::read_to_string(&p) else {
        return Vec::new();
    };
    // a killed run may leave a torn last line: status reads what parses
    text.lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

fn last_transitions(dir: &Path) -> u64 {
    read_metrics_lenient(dir)
        .last()
        .map_or(0, |s| s.transitions)
}

/// Rewrites `progress.json` and `progress.csv` from the finished progress evaluations.
fn write_progress_table(dir: &Path) -> Result<(), String> {
    let rows = progress_rows(dir);
    crate::write_json_atomic(&dir.join("progress.json"), &Value::Array(rows.clone()))?;
    let dirs: Vec<String> = rows
        .first()
        .and_then(|r| r["c50"].as_object())
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    let mut csv =
        String::from("transitions,iteration,grid_survival_percent,undisturbed_survival_percent");
    for d in &dirs {
        csv.push_str(&format!(",c50_{d}"));
    }
    csv.push('\n');
    let num = |v: &Value| v.as_f64().map_or(String::new(), |x| format!("{x}"));
    for r in &rows {
        csv.push_str(&format!(
            "{},{},{},{}",
            r["transitions"],
            r["iteration"],
            num(&r["grid_survival_percent"]),
            num(&r["undisturbed_survival_percent"])
        ));
        for d in &dirs {
            csv.push_str(&format!(",{}", num(&r["c50"][d])));
        }
        csv.push('\n');
    }
    atomic_write(&dir.join("progress.csv"), csv.as_bytes())
}

/// One row per finished progress evaluation, by transitions.
fn progress_rows(dir: &Path) -> Vec<Value> {
    let Ok(rd) = std::fs::read_dir(dir.join("progress")) else {
        return Vec::new();
    };
    let mut rows: Vec<Value> = rd
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let p = e.path();
            if !eval_done(&p) {
                return None;
            }
            let point: Value =
                serde_json::from_str(&std::fs::read_to_string(p.join("point.json")).ok()?).ok()?;
            let set = locoref_eval::report::load_result_set(&p).ok()?;
            let g = set.grid_score().ok()?;
            let c50: serde_json::Map<String, Value> = set
                .c50_by_direction()
                .ok()?
                .into_iter()
                .map(|d| (d.direction.name().to_string(), d.c50.value.into()))
                .collect();
            Some(json!({
                "transitions": point["transitions"],
                "iteration": point["iteration"],
                "grid_survival_percent": g.mean,
                "undisturbed_survival_percent": set.undisturbed_survival().map(|m| m.mean),
                "c50": c50,
            }))
        })
        .collect();
    rows.sort_by_key(|r| r["transitions"].as_u64().unwrap_or(0));
    rows
}

/// The lock file's process, if it is alive: (pid, current jobs, stopped by SIGSTOP). A Ray
/// driver's lock lists every job its tasks run (`jobs`); `locoref reproduce`'s names one (`job`).
/// A lock with the process's `start_time` is live while that very process runs; an older
/// lock without it, while its pid runs a command line naming locoref.
fn live_lock(out: &Path) -> Option<(u32, Vec<String>, bool)> {
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join(LOCK_FILE)).ok()?).ok()?;
    let pid = v["pid"].as_u64()? as u32;
    match v["start_time"].as_u64() {
        // the process's start time tells a reused pid apart (locks of this build on)
        Some(t) => {
            if proc_start_time(pid)? != t {
                return None;
            }
        }
        None => {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
            if !String::from_utf8_lossy(&cmdline).contains("locoref") {
                return None; // a stale lock whose pid was reused
            }
        }
    }
    let stopped = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .map(|(_, r)| r.trim_start().starts_with('T'))
        })
        .unwrap_or(false);
    let mut jobs: Vec<String> = v["jobs"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|j| j.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    if let Some(j) = v["job"].as_str().filter(|j| !j.is_empty()) {
        jobs.insert(0, j.to_string());
    }
    Some((pid, jobs, stopped))
}

/// A process's start time (clock ticks after boot, field 22 of `/proc/PID/stat`).
fn proc_start_time(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, rest) = stat.rsplit_once(')')?;
    // fields after the command: state is field 3, so start time (22) is the 20th here
    rest.split_whitespace().nth(19)?.parse().ok()
}

fn write_lock(out: &Path, job: &str) -> Result<(), String> {
    let pid = std::process::id();
    crate::write_json_atomic(
        &out.join(LOCK_FILE),
        &json!({"pid": pid, "job": job, "start_time": proc_start_time(pid)}),
    )
}

/// Cells done and in total of an eval folder's grid (extension cells not counted).
fn eval_cells(dir: &Path, j: &JobSpec) -> (usize, usize) {
    let grid = if j.grid.as_deref() == Some("quick") {
        GridSpec::quick()
    } else {
        GridSpec::paper()
    };
    let mut stems: Vec<String> = grid.grid_cells().iter().map(|c| c.file_stem()).collect();
    stems.extend(grid.undisturbed_cell().map(|c| c.file_stem()));
    let instances = j.controllers.as_ref().map_or(1, |c| c.len().max(1));
    let total = stems.len() * instances;
    let done = std::fs::read_dir(dir.join("cache"))
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().to_string();
                    stems.iter().any(|s| n.ends_with(&format!("__{s}.json")))
                })
                .count()
        })
        .unwrap_or(0);
    (done.min(total), total)
}

/// The status of every job (never runs anything).
fn status(r: &Runner) -> Result<Value, String> {
    let lock = live_lock(&r.out);
    let mut rows: Vec<Value> = Vec::new();
    let mut states: Vec<String> = Vec::new();
    for (i, j) in r.plan.jobs.iter().enumerate() {
        let dir = r.dir(i);
        let done = r.done(i)?;
        let mismatch = match r.check(i)? {
            Ok(()) => None,
            Err(Mismatch(m)) => Some(m),
        };
        let dep_blocked = r.plan.deps[i]
            .iter()
            .find(|&&d| states.get(d).is_some_and(|s| s == "blocked"))
            .map(|&d| r.plan.jobs[d].name.clone());
        let running = lock
            .as_ref()
            .filter(|(_, jobs, _)| jobs.contains(&j.name))
            .map(|l| l.2);
        let mut row =
            json!({"name": j.name, "kind": j.kind.name(), "folder": dir.display().to_string()});
        let mut note = String::new();
        let (mut progress_text, mut rate_text, mut eta_text, mut result_text) = (
            "-".to_string(),
            "-".to_string(),
            "-".to_string(),
            "-".to_string(),
        );
        let mut started = false;
        match j.kind {
            JobKind::Train => {
                let cfg = r.train_config(i)?;
                let metrics = read_metrics_lenient(&dir);
                let total = cfg.train.total_transitions;
                let done_t = metrics.last().map_or(0, |s| s.transitions).min(total);
                started = !metrics.is_empty() || latest_checkpoint(&dir).is_some();
                let pct = 100.0 * done_t as f64 / total.max(1) as f64;
                progress_text = format!("{done_t}/{total} ({pct:.1}%)");
                row["progress"] =
                    json!({"transitions": done_t, "total_transitions": total, "percent": pct});
                let tail = &metrics[metrics.len().saturating_sub(10)..];
                let batch = cfg.train.batch_transitions() as f64;
                let secs: f64 = tail.iter().map(|s| s.rollout_s + s.update_s).sum();
                let rate = (secs > 0.0).then(|| tail.len() as f64 * batch / secs);
                row["transitions_per_second"] = json!(rate);
                if let Some(v) = rate {
                    rate_text = format!("{v:.0} tr/s");
                    if !done {
                        let eta = (total - done_t) as f64 / v;
                        row["eta_seconds"] = json!(eta);
                        eta_text = fmt_duration(eta);
                    }
                }
                let falls = (!tail.is_empty()).then(|| {
                    1000.0 * tail.iter().map(|s| s.falls).sum::<u64>() as f64
                        / (tail.len() as f64 * batch)
                });
                let prog = progress_rows(&dir);
                let last = prog.last();
                row["result"] = json!({
                    "falls_per_1000_transitions_last_10": falls,
                    "progress_evaluations": prog.len(),
                    "latest_progress_transitions": last.map(|p| p["transitions"].clone()),
                    "latest_progress_survival_percent": last.map(|p| p["grid_survival_percent"].clone()),
                });
                let mut parts = Vec::new();
                if let Some(f) = falls {
                    parts.push(format!("falls/1k {f:.2}"));
                }
                if let Some(p) = last {
                    parts.push(format!(
                        "quick grid {:.1}% @ {}",
                        p["grid_survival_percent"].as_f64().unwrap_or(f64::NAN),
                        millions_label(p["transitions"].as_u64().unwrap_or(0))
                    ));
                }
                if !parts.is_empty() {
                    result_text = parts.join(", ");
                }
            }
            JobKind::Eval => {
                let (d, t) = eval_cells(&dir, j);
                started = d > 0;
                progress_text = format!("{d}/{t} cells");
                row["progress"] = json!({"cells": d, "total_cells": t});
                if done {
                    if let Ok(set) = locoref_eval::report::load_result_set(&dir) {
                        if let Ok(g) = set.grid_score() {
                            row["result"] = json!({"grid_survival_percent": g.mean, "grid_survival_sd_percent": g.sd});
                            result_text = format!("grid survival {:.1}%", g.mean);
                        }
                    }
                }
            }
            JobKind::Report => {
                if done {
                    result_text = dir.join("comparison.md").display().to_string();
                }
            }
        }
        let state = if done {
            "done"
        } else if running.is_some() {
            if running == Some(true) {
                note = "stopped (SIGSTOP); kill -CONT to continue".into();
            }
            "running"
        } else if let Some(m) = mismatch {
            note = m;
            "blocked"
        } else if let Some(d) = dep_blocked {
            note = format!("dependency `{d}` is blocked");
            "blocked"
        } else if started {
            "partial"
        } else {
            "waiting"
        };
        row["state"] = state.into();
        row["after"] = json!(r.plan.deps[i]
            .iter()
            .map(|&d| r.plan.jobs[d].name.clone())
            .collect::<Vec<_>>());
        if !note.is_empty() {
            row["note"] = note.into();
        }
        row["text"] = json!({"progress": progress_text, "rate": rate_text, "eta": eta_text, "result": result_text});
        states.push(state.to_string());
        rows.push(row);
    }
    Ok(json!({
        "out": r.out.display().to_string(),
        "runner_pid": lock.as_ref().map(|l| l.0),
        "jobs": rows,
    }))
}

fn print_status(s: &Value) {
    let jobs = s["jobs"].as_array().cloned().unwrap_or_default();
    let w = jobs
        .iter()
        .map(|j| j["name"].as_str().unwrap_or("").len())
        .max()
        .unwrap_or(3)
        .max(3);
    println!(
        "{:<w$}  {:<6}  {:<8}  {:<28}  {:>12}  {:>9}  result",
        "job", "kind", "state", "progress", "rate", "eta"
    );
    for j in &jobs {
        let t = &j["text"];
        println!(
            "{:<w$}  {:<6}  {:<8}  {:<28}  {:>12}  {:>9}  {}",
            j["name"].as_str().unwrap_or(""),
            j["kind"].as_str().unwrap_or(""),
            j["state"].as_str().unwrap_or(""),
            t["progress"].as_str().unwrap_or(""),
            t["rate"].as_str().unwrap_or(""),
            t["eta"].as_str().unwrap_or(""),
            t["result"].as_str().unwrap_or("")
        );
        if let Some(n) = j["note"].as_str() {
            println!("{:<w$}  ^ {n}", "");
        }
    }
}

/// `locoref reproduce`: runs (or reports the status of) a plan in `--out`.
pub fn reproduce(a: ReproduceArgs) -> Result<(), String> {
    if a.threads == Some(0) {
        return Err("--threads must be at least 1".into());
    }
    let plan = Plan::load(&a.plan)?;
    if let Some(o) = &a.only {
        if !plan.jobs.iter().any(|j| &j.name == o) {
            return Err(format!("--only {o}: the plan has no job named `{o}`"));
        }
    }
    let r = Runner {
        plan: &plan,
        out: a.out.clone(),
        threads: a.threads,
    };
    if a.status {
        let s = status(&r)?;
        print_status(&s);
        if let Some(p) = &a.json {
            crate::write_json_atomic(p, &s)?;
        }
        return Ok(());
    }
    if a.nice {
        // SAFETY: nice(2) only changes this thread's priority; threads started later inherit it.
        let rc = unsafe { libc::nice(19) };
        if rc == -1 {
            eprintln!("warning: --nice: nice(19) failed");
        }
    }
    create_dir(&a.out)?;
    if let Some((pid, jobs, _)) = live_lock(&a.out).filter(|l| l.0 != std::process::id()) {
        return Err(format!(
            "another locoref reproduce (pid {pid}, job(s) `{}`) is running in {}",
            jobs.join("`, `"),
            a.out.display()
        ));
    }
    prepare_out(&a.out)?;
    write_lock(&a.out, "")?;
    let result = run_plan(&r, a.only.as_deref());
    let _ = std::fs::remove_file(a.out.join(LOCK_FILE));
    let s = status(&r);
    if let Ok(s) = &s {
        println!("\nlocoref reproduce: status of {}", a.out.display());
        print_status(s);
        if let Some(p) = &a.json {
            crate::write_json_atomic(p, s)?;
        }
    }
    result?;
    s.map(|_| ())
}

/// Creates the output folder and its `.gitignore` (caches, logs, temporaries and the lock
/// stay out of git).
fn prepare_out(out: &Path) -> Result<(), String> {
    create_dir(out)?;
    atomic_write(
        &out.join(".gitignore"),
        b"# written by locoref reproduce: caches, logs and temporaries stay out of git\n*/cache/\n**/cache/\n*.log\n*.tmp\nreproduce.lock\n.ray/\n",
    )
}

/// The status of a plan's jobs in `out` (what `locoref reproduce --status --json` writes):
/// per job its name, kind, state, dependencies (`after`), progress and result.
pub fn plan_status(plan: &Path, out: &Path) -> Result<Value, String> {
    let plan = Plan::load(plan)?;
    let r = Runner {
        plan: &plan,
        out: out.to_path_buf(),
        threads: None,
    };
    status(&r)
}

/// Runs one job of a plan (or, for an eval job, one shard of its grid) in `out` — the unit of
/// work a cluster driver schedules. Refuses a job whose recorded inputs changed or whose
/// dependencies are unfinished. It takes no folder lock: the caller (e.g. the Ray driver,
/// which holds `reproduce.lock`) makes sure no two processes run the same job at once.
/// Returns `{"job", "done", "complete"}`: `complete` is false when a shard's cells wait for
/// the other shards (run the shards again, then the job once without a shard).
pub fn run_single_job(
    plan: &Path,
    out: &Path,
    job: &str,
    threads: Option<usize>,
    shard: Option<Shard>,
) -> Result<Value, String> {
    if threads == Some(0) {
        return Err("threads must be at least 1".into());
    }
    let plan = Plan::load(plan)?;
    let r = Runner {
        plan: &plan,
        out: out.to_path_buf(),
        threads,
    };
    let i = plan
        .jobs
        .iter()
        .position(|j| j.name == job)
        .ok_or_else(|| format!("the plan has no job named `{job}`"))?;
    if let Some(&d) = plan.deps[i].iter().find(|&&d| !r.done(d).unwrap_or(false)) {
        return Err(format!(
            "job `{job}`: its dependency `{}` is not finished",
            plan.jobs[d].name
        ));
    }
    if let Err(Mismatch(m)) = r.check(i)? {
        return Err(m);
    }
    prepare_out(out)?;
    if r.done(i)? {
        return Ok(json!({"job": job, "done": true, "complete": true}));
    }
    r.record_inputs(i)?;
    let mut complete = true;
    match (plan.jobs[i].kind, shard) {
        (JobKind::Eval, Some(sh)) => {
            let st = r
                .dir(i)
                .join("cache")
                .join(locoref_eval::runner::SHARDS_DIR)
                .join(format!("status-{}-of-{}.json", sh.index, sh.count));
            r.run_eval(i, Some(sh), Some(st.clone()))
                .map_err(|e| format!("job `{job}` shard {sh}: {e}"))?;
            let v: Value = serde_json::from_str(
                &std::fs::read_to_string(&st)
                    .map_err(|e| format!("cannot read {}: {e}", st.display()))?,
            )
            .map_err(|e| format!("{}: {e}", st.display()))?;
            complete = v["complete"].as_bool().unwrap_or(false);
        }
        (_, Some(_)) => {
            return Err(format!(
                "job `{job}` is a {} job: only eval jobs run in shards",
                plan.jobs[i].kind.name()
            ))
        }
        (_, None) => r.run_job(i).map_err(|e| format!("job `{job}`: {e}"))?,
    }
    Ok(json!({"job": job, "done": r.done(i)?, "complete": complete}))
}

fn run_plan(r: &Runner, only: Option<&str>) -> Result<(), String> {
    let n = r.plan.jobs.len();
    // refuse changed inputs up front, before hours of work
    for i in 0..n {
        if let Err(Mismatch(m)) = r.check(i)? {
            return Err(m);
        }
    }
    let mut done: Vec<bool> = (0..n).map(|i| r.done(i)).collect::<Result<_, _>>()?;
    let todo: Vec<usize> = match only {
        Some(o) => {
            let i = r.job_index(o);
            if let Some(&d) = r.plan.deps[i].iter().find(|&&d| !done[d]) {
                return Err(format!(
                    "--only {o}: its dependency `{}` is not finished; run it first (or drop --only)",
                    r.plan.jobs[d].name
                ));
            }
            vec![i]
        }
        None => (0..n).collect(),
    };
    let total = todo.len();
    let already = todo.iter().filter(|&&i| done[i]).count();
    println!(
        "locoref reproduce: {total} job(s) in {}, {already} already done",
        r.out.display()
    );
    let t0 = Instant::now();
    let mut ran = 0usize;
    // the first unfinished job in file order whose dependencies are done
    while let Some(i) = todo
        .iter()
        .copied()
        .find(|&i| !done[i] && r.plan.deps[i].iter().all(|&d| done[d]))
    {
        let j = &r.plan.jobs[i];
        if let Err(Mismatch(m)) = r.check(i)? {
            return Err(m);
        }
        r.record_inputs(i)?;
        write_lock(&r.out, &j.name)?;
        let k = done.iter().filter(|&&d| d).count() + 1;
        println!(
            "\n== [{k}/{n}] {} job `{}` starts ({})",
            j.kind.name(),
            j.name,
            r.dir(i).display()
        );
        let tj = Instant::now();
        r.run_job(i).map_err(|e| format!("job `{}`: {e}", j.name))?;
        if !r.done(i)? {
            return Err(format!(
                "job `{}` returned but its outputs in {} are incomplete",
                j.name,
                r.dir(i).display()
            ));
        }
        done[i] = true;
        ran += 1;
        println!(
            "== {} job `{}` done in {}",
            j.kind.name(),
            j.name,
            fmt_duration(tj.elapsed().as_secs_f64())
        );
    }
    println!(
        "\nlocoref reproduce: ran {ran} job(s) in {}; {}/{total} done",
        fmt_duration(t0.elapsed().as_secs_f64()),
        todo.iter().filter(|&&i| done[i]).count()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn millions_labels_are_exact() {
        assert_eq!(millions_label(10_000_000), "10M");
        assert_eq!(millions_label(1024), "0.001024M");
        assert_eq!(millions_label(10_027_008), "10.027008M");
    }

    #[test]
    fn cycles_are_named() {
        let e = Plan::parse(
            "[[job]]\nname='a'\nkind='report'\nresults=['b']\n[[job]]\nname='b'\nkind='eval'\ncontrollers=['backbone']\nafter=['a']\n",
        )
        .err()
        .unwrap();
        assert!(e.contains("cycle") && e.contains("a -> b -> a"), "{e}");
    }
}
