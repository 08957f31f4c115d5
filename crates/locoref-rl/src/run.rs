//! A training run folder (what `locoref train` and a plan's train job write) and the loop
//! that fills it: create or resume, the metrics log, the checkpoint cadence and pruning, the
//! final checkpoint and the run's summary figures. Printing is the caller's, through
//! [`TrainObserver`].
//!
//! Layout:
//! - `config.toml` — the effective configuration (written once; a resume reads it back),
//! - `metrics.jsonl` — one [`IterationStats`] JSON object per iteration,
//! - `checkpoints/iter_NNNNNN.safetensors` (+ `.json` with the same metadata, readable),
//! - `final.safetensors` (+ `.json`) — the last checkpoint, for evaluation.

use crate::LocorefConfig;
use crate::{Checkpoint, IterationStats, Trainer};
use locoref_model::Go2Model;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn e2s(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Writes `bytes` to `path` atomically (temp file alongside, fsync, rename).
fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    locoref_io::atomic_write(path, bytes).map_err(e2s)
}

/// The repository's git revision, if the process runs inside a checkout.
pub fn git_revision() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Every `iter_NNNNNN.safetensors` under `dir/checkpoints` with its iteration (any order).
fn checkpoints(dir: &Path) -> Vec<(u64, PathBuf)> {
    let Ok(rd) = std::fs::read_dir(dir.join("checkpoints")) else {
        return Vec::new();
    };
    rd.filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let it = name
                .strip_prefix("iter_")?
                .strip_suffix(".safetensors")?
                .parse::<u64>()
                .ok()?;
            Some((it, e.path()))
        })
        .collect()
}

/// The newest `iter_NNNNNN.safetensors` under `dir/checkpoints`, by iteration.
pub fn latest_checkpoint(dir: &Path) -> Option<(u64, PathBuf)> {
    checkpoints(dir).into_iter().max_by_key(|(it, _)| *it)
}

/// Removes all but the newest `keep` `checkpoints/iter_*` pairs (0 keeps all).
pub fn prune_checkpoints(dir: &Path, keep: usize) -> Result<(), String> {
    if keep == 0 {
        return Ok(());
    }
    let mut its = checkpoints(dir);
    its.sort_by_key(|(it, _)| std::cmp::Reverse(*it));
    for (_, p) in its.iter().skip(keep) {
        for f in [p.clone(), p.with_extension("json")] {
            if f.exists() {
                std::fs::remove_file(&f)
                    .map_err(|e| format!("cannot remove {}: {e}", f.display()))?;
            }
        }
    }
    Ok(())
}

/// Saves a checkpoint and its readable `.json` side file (metadata, normalizer, sizes).
pub fn save_checkpoint(ck: &Checkpoint, path: &Path) -> Result<(), String> {
    ck.save(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let side = path.with_extension("json");
    let mut md = ck.metadata.clone();
    md["normalizer"] = serde_json::to_value(&ck.normalizer).map_err(e2s)?;
    md["actor_sizes"] = serde_json::to_value(&ck.actor_sizes).map_err(e2s)?;
    md["critic_sizes"] = serde_json::to_value(&ck.critic_sizes).map_err(e2s)?;
    let text = serde_json::to_string_pretty(&md).map_err(e2s)? + "\n";
    atomic_write(&side, text.as_bytes())
}

/// Reads `metrics.jsonl`; lines that do not parse (a torn last line) are an error naming the line.
pub fn read_metrics(path: &Path) -> Result<Vec<IterationStats>, String> {
    let text = locoref_io::read_text_limited(path, "metrics log", locoref_io::MAX_JSON_FILE_BYTES)
        .map_err(|e| e.to_string())?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(k, l)| {
            serde_json::from_str(l).map_err(|e| format!("{} line {}: {e}", path.display(), k + 1))
        })
        .collect()
}

/// How a run starts.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // one per run
pub enum TrainStart {
    /// A new run with this configuration (written to `config.toml`); refused if the folder
    /// already holds checkpoints.
    New(LocorefConfig),
    /// Continue from the newest checkpoint with the run's own `config.toml`, changed by
    /// `sets` (`key=value`), `threads` and `keep_checkpoints` (then `config.toml` is rewritten
    /// so that it records what the run now trains with).
    Resume {
        /// `key=value` overrides (the command line's `--set`).
        sets: Vec<String>,
        /// `train.threads`, if given.
        threads: Option<usize>,
        /// `train.keep_checkpoints`, if given.
        keep_checkpoints: Option<usize>,
    },
}

/// What to train and where.
#[derive(Debug, Clone)]
pub struct TrainRun {
    /// Run folder.
    pub out: PathBuf,
    /// Seed of the networks, the sampling and the environments (a resume keeps its own).
    pub seed: u64,
    /// New or resumed.
    pub start: TrainStart,
}

/// The start of a session of a run, for the caller to report.
#[derive(Debug, Clone)]
pub struct SessionStart {
    /// The run folder.
    pub out: PathBuf,
    /// Iteration and checkpoint resumed from, if resumed.
    pub resumed_from: Option<(u64, PathBuf)>,
    /// Transitions done before this session.
    pub transitions: u64,
    /// Iterations in all.
    pub iterations: u64,
    /// Worker threads.
    pub threads: usize,
    /// The configuration trained with.
    pub config: LocorefConfig,
    /// The seed.
    pub seed: u64,
}

impl SessionStart {
    /// The lines `locoref train` prints before the first iteration.
    pub fn text(&self) -> String {
        let out = &self.out;
        let mut s = String::new();
        if let Some((it, path)) = &self.resumed_from {
            s.push_str(&format!(
                "resuming {} from iteration {it} ({} transitions, {})\n",
                out.display(),
                self.transitions,
                path.display()
            ));
        }
        let tc = &self.config.train;
        s.push_str(&format!(
            "locoref train: {} envs × {} steps = {} transitions/iteration, {} epochs × {}-sample minibatches, \
             {} iterations to {} transitions, {} threads, seed {}\n",
            tc.envs,
            tc.rollout_steps,
            tc.batch_transitions(),
            tc.epochs,
            tc.minibatch_size(),
            tc.iterations(),
            tc.total_transitions,
            self.threads,
            self.seed
        ));
        s
    }
}

/// What a training session did.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// Iterations done in all.
    pub iterations: u64,
    /// Transitions done in all.
    pub transitions: u64,
    /// Transitions of this session.
    pub session_transitions: u64,
    /// Wall time of this session (s).
    pub wall_s: f64,
    /// The final checkpoint.
    pub final_path: PathBuf,
    /// The run's figures ([`summarize`]).
    pub summary: serde_json::Value,
}

impl TrainOutcome {
    /// The lines `locoref train` prints at the end.
    pub fn text(&self) -> String {
        format!(
            "trained {} iterations / {} transitions in {} this session ({:.0} transitions/s); final checkpoint {}\n{}",
            self.iterations,
            self.transitions,
            fmt_duration(self.wall_s),
            self.session_transitions as f64 / self.wall_s.max(1e-9),
            self.final_path.display(),
            summary_text(&self.summary)
        )
    }
}

/// Hooks of a training session, called in order; printing and progress bars are the caller's.
pub trait TrainObserver {
    /// The session starts.
    fn started(&mut self, _start: &SessionStart) {}
    /// An iteration was logged.
    fn iteration(&mut self, _stats: &IterationStats, _total_transitions: u64) {}
    /// A `checkpoints/iter_*` file was saved and the old ones pruned (before training
    /// continues); an error stops the run.
    fn checkpoint(&mut self, _iteration: u64, _path: &Path) -> Result<(), String> {
        Ok(())
    }
    /// Something the caller should know that does not stop the run.
    fn warning(&mut self, _warning: &TrainWarning) {}
    /// The last iteration is done (before the final checkpoint is written).
    fn finished(&mut self) {}
}

/// A problem of a training run's files that training works around.
#[derive(Debug, Clone, PartialEq)]
pub enum TrainWarning {
    /// The metrics log lacks iterations before the resumed checkpoint.
    MissingIterations {
        /// The metrics log.
        path: PathBuf,
        /// How many iterations are missing.
        count: usize,
        /// The first missing iteration.
        first: u64,
    },
    /// The metrics log was replaced or cut short by another program and was rewritten.
    MetricsRewritten {
        /// The metrics log.
        path: PathBuf,
        /// The iterations of this session it was rewritten from.
        iterations: usize,
    },
}

impl std::fmt::Display for TrainWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrainWarning::MissingIterations { path, count, first } => write!(
                f,
                "{} lacks {count} iteration(s) before the checkpoint (first {first}): they stay \
                 missing; training is unaffected",
                path.display()
            ),
            TrainWarning::MetricsRewritten { path, iterations } => write!(
                f,
                "{} was replaced or cut short by another program (e.g. a git checkout of the \
                 run folder); rewrote it from this session's {iterations} iterations",
                path.display()
            ),
        }
    }
}

/// The one-line record of an iteration in a log.
pub fn iteration_line(s: &IterationStats) -> String {
    format!(
        "it {:>4}  transitions {:>9}  ep_len {:>6}  timeout {:>5}  falls/1k {:.3}  reward {:.4}  kl {:.4}  akl {:.4}  steps {:>4}  clip {:.3}  ev {}  lr {:.2e}  std {:.3}  fps {:.0}  rollout {:.1}s  update {:.1}s",
        s.iteration,
        s.transitions,
        s.mean_episode_length.map_or("-".into(), |v| format!("{v:.1}")),
        s.timeout_fraction.map_or("-".into(), |v| format!("{:.3}", v)),
        s.falls_per_1000_transitions,
        s.mean_reward,
        s.kl,
        s.approx_kl,
        s.minibatch_steps,
        s.clip_fraction,
        s.explained_variance.map_or("-".into(), |v| format!("{v:.3}")),
        s.learning_rate,
        s.policy_std,
        s.env_fps,
        s.rollout_s,
        s.update_s
    )
}

/// A run's session opened: the configuration, the trainer, the metrics history it keeps and
/// the checkpoint it resumed from.
type Opened = (
    LocorefConfig,
    Trainer,
    Vec<IterationStats>,
    Option<(u64, PathBuf)>,
);

/// Opens a run's session (see [`Opened`]).
fn open_run(run: &TrainRun, model: &Go2Model) -> Result<Opened, String> {
    let cfg_path = run.out.join("config.toml");
    match &run.start {
        TrainStart::Resume {
            sets,
            threads,
            keep_checkpoints,
        } => {
            let mut cfg = LocorefConfig::load(&cfg_path)?.with_overrides(sets)?;
            if let Some(n) = threads {
                cfg.train.threads = *n;
            }
            if let Some(k) = keep_checkpoints {
                cfg.train.keep_checkpoints = *k;
            }
            if !sets.is_empty() || threads.is_some() || keep_checkpoints.is_some() {
                // the run's config records what it now trains with (e.g. a longer horizon)
                let text = toml::to_string(&cfg).map_err(e2s)?;
                atomic_write(&cfg_path, text.as_bytes())?;
            }
            let (it, path) = latest_checkpoint(&run.out).ok_or_else(|| {
                format!(
                    "nothing to resume: no checkpoints/iter_*.safetensors under {}",
                    run.out.display()
                )
            })?;
            let ck = Checkpoint::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            let trainer = Trainer::resume(model, &cfg, &ck)
                .map_err(|e| format!("{}: {e}", path.display()))?;
            let metrics_path = run.out.join("metrics.jsonl");
            let mut history = if metrics_path.exists() {
                read_metrics(&metrics_path)?
            } else {
                Vec::new()
            };
            history.retain(|s| s.iteration <= it);
            Ok((cfg, trainer, history, Some((it, path))))
        }
        TrainStart::New(cfg) => {
            if latest_checkpoint(&run.out).is_some() {
                return Err(format!(
                    "{} already holds checkpoints: resume that run, or choose another output folder",
                    run.out.display()
                ));
            }
            std::fs::create_dir_all(run.out.join("checkpoints"))
                .map_err(|e| format!("cannot create {}: {e}", run.out.display()))?;
            let text = toml::to_string(cfg).map_err(e2s)?;
            atomic_write(&cfg_path, text.as_bytes())?;
            let trainer = Trainer::new(model, cfg, run.seed)?;
            Ok((cfg.clone(), trainer, Vec::new(), None))
        }
    }
}

/// Runs (or resumes) a training run into its folder, calling `obs` along the way.
pub fn train_run(run: &TrainRun, obs: &mut dyn TrainObserver) -> Result<TrainOutcome, String> {
    let metrics_path = run.out.join("metrics.jsonl");
    let model = Go2Model::load_default().map_err(e2s)?;
    let (cfg, mut trainer, mut history, resumed_from) = open_run(run, &model)?;
    // rewrite the log so it holds exactly the iterations the checkpoint contains
    let mut log = MetricsLog::create(&metrics_path, &history)?;
    if let Some(it) = resumed_from.as_ref().map(|r| r.0) {
        let gaps = lacking_iterations(&history, it);
        if !gaps.is_empty() {
            obs.warning(&TrainWarning::MissingIterations {
                path: metrics_path.clone(),
                count: gaps.len(),
                first: gaps[0],
            });
        }
    }
    let tc = &cfg.train;
    let total = tc.total_transitions;
    obs.started(&SessionStart {
        out: run.out.clone(),
        resumed_from,
        transitions: trainer.transitions(),
        iterations: tc.iterations(),
        threads: trainer.threads(),
        config: cfg.clone(),
        seed: run.seed,
    });
    let rev = git_revision();
    let extra = |cfg: &LocorefConfig| {
        serde_json::json!({
            "git_revision": rev,
            "config_toml": toml::to_string(cfg).unwrap_or_default(),
        })
    };
    let t0 = Instant::now();
    let start_transitions = trainer.transitions();
    while !trainer.done() {
        let s = trainer.iterate()?;
        history.push(s);
        if log.append(&history)? {
            obs.warning(&TrainWarning::MetricsRewritten {
                path: metrics_path.clone(),
                iterations: history.len(),
            });
        }
        let s = history.last().expect("just pushed");
        obs.iteration(s, total);
        if trainer.iteration() % tc.checkpoint_every as u64 == 0 || trainer.done() {
            let ck = trainer.checkpoint(extra(&cfg));
            let ck_path = run
                .out
                .join("checkpoints")
                .join(format!("iter_{:06}.safetensors", trainer.iteration()));
            save_checkpoint(&ck, &ck_path)?;
            prune_checkpoints(&run.out, tc.keep_checkpoints)?;
            obs.checkpoint(trainer.iteration(), &ck_path)?;
        }
    }
    obs.finished();
    let ck = trainer.checkpoint(extra(&cfg));
    let final_path = run.out.join("final.safetensors");
    save_checkpoint(&ck, &final_path)?;
    let wall = t0.elapsed().as_secs_f64();
    let done = trainer.transitions() - start_transitions;
    Ok(TrainOutcome {
        iterations: trainer.iteration(),
        transitions: trainer.transitions(),
        session_transitions: done,
        wall_s: wall,
        final_path,
        summary: summarize(&history, tc.batch_transitions() as u64, wall, done),
    })
}

/// The iterations 1..=`upto` that `history` lacks.
fn lacking_iterations(history: &[IterationStats], upto: u64) -> Vec<u64> {
    let have: std::collections::BTreeSet<u64> = history.iter().map(|s| s.iteration).collect();
    (1..=upto).filter(|i| !have.contains(i)).collect()
}

/// `metrics.jsonl` of a running session: one line appended per iteration; when the file at
/// its path is no longer the one this session writes (replaced, removed or cut short by
/// another program, such as a git checkout of the run folder), it is rewritten atomically from
/// the session's history, so no logged iteration is lost.
struct MetricsLog {
    path: PathBuf,
    file: std::fs::File,
    /// Bytes this session has written to the file.
    len: u64,
    /// The file's identity (device, inode).
    id: (u64, u64),
}

/// Device and inode of a file's metadata.
fn file_id(m: &std::fs::Metadata) -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    (m.dev(), m.ino())
}

impl MetricsLog {
    /// Writes `history` to `path` atomically and opens it for appending.
    fn create(path: &Path, history: &[IterationStats]) -> Result<Self, String> {
        let mut text = String::new();
        for s in history {
            text.push_str(&serde_json::to_string(s).map_err(e2s)?);
            text.push('\n');
        }
        atomic_write(path, text.as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
        let m = file
            .metadata()
            .map_err(|e| format!("cannot stat {}: {e}", path.display()))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            len: m.len(),
            id: file_id(&m),
        })
    }

    /// Appends the last iteration of `history`; returns true when the file had been replaced
    /// or cut short and was rewritten from `history` instead.
    fn append(&mut self, history: &[IterationStats]) -> Result<bool, String> {
        let intact = std::fs::metadata(&self.path)
            .is_ok_and(|m| file_id(&m) == self.id && m.len() == self.len);
        if !intact {
            *self = Self::create(&self.path, history)?;
            return Ok(true);
        }
        let Some(last) = history.last() else {
            return Ok(false);
        };
        let line = serde_json::to_string(last).map_err(e2s)? + "\n";
        if let Err(e) = self
            .file
            .write_all(line.as_bytes())
            .and_then(|_| self.file.flush())
        {
            // a line written in part (a full disk) is cut off again, so that the log stays
            // whole lines and a resume can read it
            let _ = self.file.set_len(self.len);
            let e = locoref_io::disk_full_named(e);
            return Err(format!("cannot append to {}: {e}", self.path.display()));
        }
        self.len += line.len() as u64;
        Ok(false)
    }
}

/// `h:mm:ss`.
pub fn fmt_duration(s: f64) -> String {
    let s = s.max(0.0) as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

fn mean_of(xs: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x;
        n += 1;
    }
    (n > 0).then(|| s / n as f64)
}

/// Episode-weighted mean of `f` over the iterations of `part` (iterations without ended
/// episodes contribute nothing).
pub fn episode_weighted(
    part: &[IterationStats],
    f: impl Fn(&IterationStats) -> Option<f64>,
) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0u64);
    for it in part {
        if let Some(v) = f(it) {
            s += v * it.episodes as f64;
            n += it.episodes;
        }
    }
    (n > 0).then(|| s / n as f64)
}

/// Figures of a range of iterations: episode statistics weighted by episodes, falls per
/// 1000 transitions, reward per transition.
fn window(part: &[IterationStats], batch: u64) -> serde_json::Value {
    // falls = episodes × (1 − timeout fraction), exact (also for logs written before `falls`)
    let falls: u64 = part
        .iter()
        .map(|s| {
            s.timeout_fraction
                .map_or(0, |tf| (s.episodes as f64 * (1.0 - tf)).round() as u64)
        })
        .sum();
    let transitions = part.len() as u64 * batch;
    serde_json::json!({
        "iterations": [part.first().map(|s| s.iteration), part.last().map(|s| s.iteration)],
        "episodes": part.iter().map(|s| s.episodes).sum::<u64>(),
        "falls": falls,
        "falls_per_1000_transitions": 1000.0 * falls as f64 / transitions.max(1) as f64,
        "mean_episode_length": episode_weighted(part, |s| s.mean_episode_length),
        "timeout_fraction": episode_weighted(part, |s| s.timeout_fraction),
        "mean_episode_return": episode_weighted(part, |s| s.mean_episode_return),
        "mean_reward": mean_of(part.iter().map(|s| s.mean_reward)),
    })
}

/// First / last-quarter figures of a run (at least one iteration each), the mean rollout and
/// update times and this session's wall time and transitions.
pub fn summarize(
    h: &[IterationStats],
    batch: u64,
    wall: f64,
    session_transitions: u64,
) -> serde_json::Value {
    let w = (h.len() / 4).max(1);
    let (first, last) = if h.is_empty() {
        (serde_json::Value::Null, serde_json::Value::Null)
    } else {
        (
            window(&h[..w.min(h.len())], batch),
            window(&h[h.len() - w.min(h.len())..], batch),
        )
    };
    serde_json::json!({
        "iterations": h.last().map(|s| s.iteration),
        "transitions": h.last().map(|s| s.transitions),
        "first_quarter": first,
        "last_quarter": last,
        "mean_rollout_seconds": mean_of(h.iter().map(|s| s.rollout_s)),
        "mean_update_seconds": mean_of(h.iter().map(|s| s.update_s)),
        "mean_env_fps": mean_of(h.iter().map(|s| s.env_fps)),
        "session_wall_seconds": wall,
        "session_transitions": session_transitions,
    })
}

/// The readable lines of a [`summarize`] value.
pub fn summary_text(s: &serde_json::Value) -> String {
    let f = |v: &serde_json::Value, k: &str| {
        v[k].as_f64().map_or("-".to_string(), |x| format!("{x:.3}"))
    };
    let mut out = String::new();
    for (name, key) in [
        ("first quarter", "first_quarter"),
        ("last quarter", "last_quarter"),
    ] {
        let v = &s[key];
        if v.is_null() {
            continue;
        }
        out.push_str(&format!(
            "{name:<14} iterations {:?}: {} episodes, falls/1000 transitions {}, episode length {} steps, timeout fraction {}, reward/step {}\n",
            v["iterations"].as_array().map(|a| a.iter().map(|x| x.as_u64().unwrap_or(0)).collect::<Vec<_>>()).unwrap_or_default(),
            v["episodes"],
            f(v, "falls_per_1000_transitions"),
            f(v, "mean_episode_length"),
            f(v, "timeout_fraction"),
            f(v, "mean_reward"),
        ));
    }
    out.push_str(&format!(
        "mean rollout {} s, mean update {} s, env {} transitions/s\n",
        f(s, "mean_rollout_seconds"),
        f(s, "mean_update_seconds"),
        f(s, "mean_env_fps")
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(iteration: u64, episodes: u64, timeout: f64, reward: f64) -> IterationStats {
        IterationStats {
            iteration,
            transitions: iteration * 100,
            episodes,
            timeout_fraction: Some(timeout),
            mean_reward: reward,
            ..Default::default()
        }
    }

    #[test]
    fn summary_weights_episodes_and_counts_falls_per_1000_transitions() {
        let h: Vec<_> = (1..=8)
            .map(|i| stats(i, 10 * i, if i <= 2 { 0.5 } else { 1.0 }, i as f64))
            .collect();
        let s = summarize(&h, 100, 1.0, 800);
        // first quarter: iterations 1-2, 10 + 20 episodes, half of them fell
        assert_eq!(s["first_quarter"]["episodes"], 30);
        assert_eq!(s["first_quarter"]["falls"], 15);
        assert_eq!(s["first_quarter"]["falls_per_1000_transitions"], 75.0);
        assert_eq!(s["first_quarter"]["mean_reward"], 1.5);
        assert_eq!(s["last_quarter"]["falls"], 0);
        assert_eq!(s["iterations"], 8);
        let t = summary_text(&s);
        assert!(
            t.contains("first quarter  iterations [1, 2]: 30 episodes"),
            "{t}"
        );
    }

    #[test]
    fn a_metrics_log_replaced_under_the_session_is_rewritten_from_its_history() {
        let dir = std::env::temp_dir().join(format!("locoref-run-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("metrics.jsonl");
        let read_its = || -> Vec<u64> {
            read_metrics(&path)
                .unwrap()
                .iter()
                .map(|s| s.iteration)
                .collect()
        };
        let mut history: Vec<IterationStats> = (1..=2).map(|i| stats(i, 1, 1.0, 0.0)).collect();
        let mut log = MetricsLog::create(&path, &history).unwrap();
        for i in 3..=4 {
            history.push(stats(i, 1, 1.0, 0.0));
            assert!(
                !log.append(&history).unwrap(),
                "an intact file is appended to"
            );
        }
        assert_eq!(read_its(), [1, 2, 3, 4]);
        // another program puts an older version in its place (a new file, as git writes it)
        let older: String = std::fs::read_to_string(&path)
            .unwrap()
            .lines()
            .take(2)
            .map(|l| format!("{l}\n"))
            .collect();
        let tmp = dir.join("older");
        std::fs::write(&tmp, older).unwrap();
        std::fs::rename(&tmp, &path).unwrap();
        history.push(stats(5, 1, 1.0, 0.0));
        assert!(log.append(&history).unwrap(), "the replacement is noticed");
        assert_eq!(read_its(), [1, 2, 3, 4, 5]);
        // cut short in place (same file, fewer bytes)
        let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        f.set_len(10).unwrap();
        history.push(stats(6, 1, 1.0, 0.0));
        assert!(log.append(&history).unwrap());
        history.push(stats(7, 1, 1.0, 0.0));
        assert!(
            !log.append(&history).unwrap(),
            "appending resumes on the new file"
        );
        assert_eq!(read_its(), [1, 2, 3, 4, 5, 6, 7]);
        assert_eq!(lacking_iterations(&history[..2], 4), [3, 4]);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn pruning_keeps_the_newest_checkpoints_and_their_side_files() {
        let dir = std::env::temp_dir().join(format!("locoref-run-prune-{}", std::process::id()));
        let ck = dir.join("checkpoints");
        std::fs::create_dir_all(&ck).unwrap();
        for it in [10u64, 20, 30] {
            for ext in ["safetensors", "json"] {
                std::fs::write(ck.join(format!("iter_{it:06}.{ext}")), b"x").unwrap();
            }
        }
        assert_eq!(latest_checkpoint(&dir).unwrap().0, 30);
        prune_checkpoints(&dir, 2).unwrap();
        let mut left: Vec<_> = std::fs::read_dir(&ck)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                "iter_000020.json",
                "iter_000020.safetensors",
                "iter_000030.json",
                "iter_000030.safetensors"
            ]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
