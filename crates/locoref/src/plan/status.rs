//! The state of every job of a plan, from the files in its folders (never runs anything):
//! typed rows for `--status`, `--status --json` and Python.

use super::exec::{progress_rows, read_metrics_lenient};
use super::lock::live_lock;
use super::record::Mismatch;
use super::schema::{EvalTask, JobKind, Task};
use super::{fmt_duration, millions_label, Runner};
use locoref_eval::grid::GridSpec;
use locoref_rl::run::latest_checkpoint;
use serde::Serialize;
use serde_json::Value;
use std::path::Path;

/// Where a job stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    /// Its outputs are complete.
    Done,
    /// A live runner holds it (possibly stopped by SIGSTOP).
    Running,
    /// Its recorded inputs differ from the plan's, or a dependency is blocked.
    Blocked,
    /// Started and not finished.
    Partial,
    /// Not started.
    Waiting,
}

impl JobState {
    /// The state's name.
    pub fn name(self) -> &'static str {
        match self {
            JobState::Done => "done",
            JobState::Running => "running",
            JobState::Blocked => "blocked",
            JobState::Partial => "partial",
            JobState::Waiting => "waiting",
        }
    }
}

/// A train job's transitions so far.
#[derive(Debug, Clone, Serialize)]
pub struct TrainProgress {
    /// Transitions logged (at most the horizon).
    pub transitions: u64,
    /// The horizon.
    pub total_transitions: u64,
    /// Percent of the horizon.
    pub percent: f64,
}

/// A train job's latest figures.
#[derive(Debug, Clone, Serialize)]
pub struct TrainResult {
    /// Falls per 1000 transitions over the last 10 iterations.
    pub falls_per_1000_transitions_last_10: Option<f64>,
    /// Finished progress evaluations.
    pub progress_evaluations: usize,
    /// Transitions of the latest one.
    pub latest_progress_transitions: Option<Value>,
    /// Its quick-grid survival (%).
    pub latest_progress_survival_percent: Option<Value>,
}

/// An eval job's cells so far.
#[derive(Debug, Clone, Serialize)]
pub struct EvalProgress {
    /// Cells in the cache.
    pub cells: usize,
    /// Cells of the grid and its instances (extension cells not counted).
    pub total_cells: usize,
}

/// A finished eval job's grid survival.
#[derive(Debug, Clone, Serialize)]
pub struct EvalResult {
    /// Grid survival (eq. 11), percent.
    pub grid_survival_percent: f64,
    /// Its SD across instances.
    pub grid_survival_sd_percent: Option<f64>,
}

/// The kind-specific part of a row.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum StatusDetail {
    /// A train job.
    Train {
        /// Transitions so far.
        progress: TrainProgress,
        /// Rate over the last 10 iterations.
        transitions_per_second: Option<f64>,
        /// Time to the horizon at that rate (unfinished jobs).
        #[serde(skip_serializing_if = "Option::is_none")]
        eta_seconds: Option<f64>,
        /// Latest figures.
        result: TrainResult,
    },
    /// An eval job.
    Eval {
        /// Cells so far.
        progress: EvalProgress,
        /// Grid survival once done.
        #[serde(skip_serializing_if = "Option::is_none")]
        result: Option<EvalResult>,
    },
    /// A report job.
    Report {},
}

/// The printed columns of a row.
#[derive(Debug, Clone, Serialize)]
pub struct StatusText {
    /// Progress.
    pub progress: String,
    /// Rate.
    pub rate: String,
    /// Time left.
    pub eta: String,
    /// Result.
    pub result: String,
}

/// One job's status.
#[derive(Debug, Clone, Serialize)]
pub struct StatusRow {
    /// Job name.
    pub name: String,
    /// Its kind.
    pub kind: JobKind,
    /// Its folder.
    pub folder: String,
    /// Kind-specific progress and result.
    #[serde(flatten)]
    pub detail: StatusDetail,
    /// Where it stands.
    pub state: JobState,
    /// The jobs it depends on.
    pub after: Vec<String>,
    /// Why it is blocked or stopped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// The printed columns.
    pub text: StatusText,
}

/// A plan folder's status.
#[derive(Debug, Clone, Serialize)]
pub struct Status {
    /// The plan's output folder.
    pub out: String,
    /// The live runner's pid, if any.
    pub runner_pid: Option<u32>,
    /// One row per job, in plan order.
    pub jobs: Vec<StatusRow>,
}

impl Status {
    /// The status as JSON with sorted keys (what `--status --json` writes).
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).unwrap_or(Value::Null)
    }

    /// The table `--status` prints.
    pub fn table(&self) -> String {
        let w = self
            .jobs
            .iter()
            .map(|j| j.name.len())
            .max()
            .unwrap_or(3)
            .max(3);
        let mut s = format!(
            "{:<w$}  {:<6}  {:<8}  {:<28}  {:>12}  {:>9}  result\n",
            "job", "kind", "state", "progress", "rate", "eta"
        );
        for j in &self.jobs {
            let t = &j.text;
            s.push_str(&format!(
                "{:<w$}  {:<6}  {:<8}  {:<28}  {:>12}  {:>9}  {}\n",
                j.name,
                j.kind.name(),
                j.state.name(),
                t.progress,
                t.rate,
                t.eta,
                t.result
            ));
            if let Some(n) = &j.note {
                s.push_str(&format!("{:<w$}  ^ {n}\n", ""));
            }
        }
        s
    }
}

/// Cells done and in total of an eval folder's grid (extension cells not counted); a duration
/// sweep's over every duration's folder.
fn eval_cells(dir: &Path, e: &EvalTask) -> (usize, usize) {
    if e.durations.is_empty() {
        grid_cells_in(dir, e)
    } else {
        e.durations.iter().fold((0, 0), |(d, t), &dur| {
            let (dd, tt) = grid_cells_in(&dir.join(locoref_eval::job::duration_dir(dur)), e);
            (d + dd, t + tt)
        })
    }
}

/// Cells done and in total of one evaluation folder of `e`'s grid.
fn grid_cells_in(dir: &Path, e: &EvalTask) -> (usize, usize) {
    // the job's own grid (direction set, kick magnitudes); the preset if that does not parse
    let grid = locoref_eval::job::grid_for(
        &e.grid,
        e.episodes,
        e.no_extension,
        e.disturbance,
        e.directions.as_deref(),
    )
    .unwrap_or_else(|_| {
        if e.grid == "quick" {
            GridSpec::quick()
        } else {
            GridSpec::paper()
        }
    });
    let mut stems: Vec<String> = grid.grid_cells().iter().map(|c| c.file_stem()).collect();
    stems.extend(grid.undisturbed_cell().map(|c| c.file_stem()));
    let instances = e.controllers.len().max(1);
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

/// A train job's detail and printed columns; whether it has started.
fn train_detail(
    r: &Runner,
    i: usize,
    done: bool,
) -> Result<(StatusDetail, StatusText, bool), String> {
    let dir = r.dir(i);
    let cfg = r.train_config(i)?;
    let metrics = read_metrics_lenient(&dir);
    let total = cfg.train.total_transitions;
    let done_t = metrics.last().map_or(0, |s| s.transitions).min(total);
    let started = !metrics.is_empty() || latest_checkpoint(&dir).is_some();
    let pct = 100.0 * done_t as f64 / total.max(1) as f64;
    let mut text = StatusText {
        progress: format!("{done_t}/{total} ({pct:.1}%)"),
        rate: "-".into(),
        eta: "-".into(),
        result: "-".into(),
    };
    let tail = &metrics[metrics.len().saturating_sub(10)..];
    let batch = cfg.train.batch_transitions() as f64;
    let secs: f64 = tail.iter().map(|s| s.rollout_s + s.update_s).sum();
    let rate = (secs > 0.0).then(|| tail.len() as f64 * batch / secs);
    let mut eta_seconds = None;
    if let Some(v) = rate {
        text.rate = format!("{v:.0} tr/s");
        if !done {
            let eta = (total - done_t) as f64 / v;
            eta_seconds = Some(eta);
            text.eta = fmt_duration(eta);
        }
    }
    let falls = (!tail.is_empty()).then(|| {
        1000.0 * tail.iter().map(|s| s.falls).sum::<u64>() as f64 / (tail.len() as f64 * batch)
    });
    let prog = progress_rows(&dir);
    let last = prog.last();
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
        text.result = parts.join(", ");
    }
    let detail = StatusDetail::Train {
        progress: TrainProgress {
            transitions: done_t,
            total_transitions: total,
            percent: pct,
        },
        transitions_per_second: rate,
        eta_seconds,
        result: TrainResult {
            falls_per_1000_transitions_last_10: falls,
            progress_evaluations: prog.len(),
            latest_progress_transitions: last.map(|p| p["transitions"].clone()),
            latest_progress_survival_percent: last.map(|p| p["grid_survival_percent"].clone()),
        },
    };
    Ok((detail, text, started))
}

/// An eval job's detail and printed columns; whether it has started.
fn eval_detail(dir: &Path, e: &EvalTask, done: bool) -> (StatusDetail, StatusText, bool) {
    let (d, t) = eval_cells(dir, e);
    // a finished job has every cell, whether or not its cell cache is still there (git
    // ignores it, so a clone of the results has none)
    let d = if done { t } else { d };
    let mut text = StatusText {
        progress: format!("{d}/{t} cells"),
        rate: "-".into(),
        eta: "-".into(),
        result: "-".into(),
    };
    let mut result = None;
    if done {
        if let Ok(g) = locoref_eval::report::load_result_set(dir).and_then(|s| s.grid_score()) {
            text.result = format!("grid survival {:.1}%", g.mean);
            result = Some(EvalResult {
                grid_survival_percent: g.mean,
                grid_survival_sd_percent: g.sd,
            });
        }
    }
    let detail = StatusDetail::Eval {
        progress: EvalProgress {
            cells: d,
            total_cells: t,
        },
        result,
    };
    (detail, text, d > 0)
}

/// The status of every job.
pub(super) fn status(r: &Runner) -> Result<Status, String> {
    let lock = live_lock(&r.out);
    let mut rows: Vec<StatusRow> = Vec::new();
    for (i, j) in r.plan.jobs.iter().enumerate() {
        let dir = r.dir(i);
        let done = r.done(i)?;
        let mismatch = match r.check(i)? {
            Ok(()) => None,
            Err(Mismatch(m)) => Some(m),
        };
        let dep_blocked = r.plan.deps[i]
            .iter()
            .find(|&&d| rows.get(d).is_some_and(|s| s.state == JobState::Blocked))
            .map(|&d| r.plan.jobs[d].name.clone());
        let running = lock
            .as_ref()
            .filter(|(_, jobs, _)| jobs.contains(&j.name))
            .map(|l| l.2);
        let (detail, text, started) = match &j.task {
            Task::Train(_) => train_detail(r, i, done)?,
            Task::Eval(e) => eval_detail(&dir, e, done),
            Task::Report(_) => {
                let result = if done {
                    dir.join("comparison.md").display().to_string()
                } else {
                    "-".into()
                };
                let dash = || "-".to_string();
                let text = StatusText {
                    progress: dash(),
                    rate: dash(),
                    eta: dash(),
                    result,
                };
                (StatusDetail::Report {}, text, false)
            }
        };
        let (state, note) = if done {
            (JobState::Done, None)
        } else if let Some(stopped) = running {
            let note = stopped.then(|| "stopped (SIGSTOP); kill -CONT to continue".to_string());
            (JobState::Running, note)
        } else if let Some(m) = mismatch {
            (JobState::Blocked, Some(m))
        } else if let Some(d) = dep_blocked {
            (
                JobState::Blocked,
                Some(format!("dependency `{d}` is blocked")),
            )
        } else if started {
            (JobState::Partial, None)
        } else {
            (JobState::Waiting, None)
        };
        rows.push(StatusRow {
            name: j.name.clone(),
            kind: j.kind(),
            folder: dir.display().to_string(),
            detail,
            state,
            after: r.plan.deps[i]
                .iter()
                .map(|&d| r.plan.jobs[d].name.clone())
                .collect(),
            note,
            text,
        });
    }
    Ok(Status {
        out: r.out.display().to_string(),
        runner_pid: lock.as_ref().map(|l| l.0),
        jobs: rows,
    })
}
