//! The state of every job of a plan, from the files in its folders (never runs anything):
//! typed rows for `--status`, `--status --json` and Python.

use super::exec::{progress_rows, read_metrics_lenient};
use super::lock::live_lock;
use super::record::Mismatch;
use super::schema::{EvalTask, JobKind, Task};
use super::{fmt_duration, millions_label, Runner};
use locoref_eval::controller::ControllerRef;
use locoref_eval::env_runner::ControllerKind;
use locoref_eval::grid::GridSpec;
use locoref_rl::run::latest_checkpoint;
use locoref_rl::LocorefConfig;
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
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
    /// Plan time until the job is done, the jobs before it included ("?": not measurable yet).
    pub plan_eta: String,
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
    /// Plan time (s) until this job is done, the unfinished jobs before it included, at the
    /// rates measured in the folder ([`PLAN_ETA_RULE`]); absent when done or not measurable.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan_eta_seconds: Option<f64>,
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
    /// How the plan ETAs are estimated, and from which job on they are not measurable yet.
    pub plan_eta_note: String,
}

/// How `plan_eta` is estimated (printed under the table).
pub const PLAN_ETA_RULE: &str = "plan eta: plan time until each job is done, one job after \
another, at the rates measured here.\n  train: the job's transitions/s over its last 10 \
iterations, else the latest train job's with the same driver and ticks per transition \
(progress evaluations not counted)\n  eval: seconds per grid episode of the latest finished \
grid of the same controller kind";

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
            "{:<w$}  {:<6}  {:<8}  {:<28}  {:>12}  {:>9}  {:>10}  result\n",
            "job", "kind", "state", "progress", "rate", "eta", "plan eta"
        );
        for j in &self.jobs {
            let t = &j.text;
            s.push_str(&format!(
                "{:<w$}  {:<6}  {:<8}  {:<28}  {:>12}  {:>9}  {:>10}  {}\n",
                j.name,
                j.kind.name(),
                j.state.name(),
                t.progress,
                t.rate,
                t.eta,
                t.plan_eta,
                t.result
            ));
            if let Some(n) = &j.note {
                s.push_str(&format!("{:<w$}  ^ {n}\n", ""));
            }
        }
        s.push_str(&self.plan_eta_note);
        s.push('\n');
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

/// The job's own grid (direction set, kick magnitudes); the preset if that does not parse.
fn eval_grid(e: &EvalTask) -> GridSpec {
    locoref_eval::job::grid_for(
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
    })
}

/// Cells done and in total of one evaluation folder of `e`'s grid.
fn grid_cells_in(dir: &Path, e: &EvalTask) -> (usize, usize) {
    let grid = eval_grid(e);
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
        plan_eta: "-".into(),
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
        plan_eta: "-".into(),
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
            .filter(|l| l.jobs.contains(&j.name))
            .map(|l| l.stopped);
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
                    plan_eta: dash(),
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
            plan_eta_seconds: None,
            text,
        });
    }
    let plan_eta_note = plan_etas(r, &mut rows)?;
    Ok(Status {
        out: r.out.display().to_string(),
        runner_pid: lock.as_ref().map(|l| l.pid),
        jobs: rows,
        plan_eta_note,
    })
}

/// What a job still costs at the measured rates.
#[derive(Debug, Clone, PartialEq)]
enum Cost {
    /// Finished.
    Done,
    /// Seconds of plan time.
    Seconds(f64),
    /// Not measurable yet, and why.
    Unknown(String),
}

/// The cost class of a train job: what one transition costs (its driver and physics ticks).
fn train_class(cfg: &LocorefConfig) -> String {
    format!(
        "driver {:?}, {} ticks per transition",
        cfg.env.driver, cfg.env.ticks_per_step
    )
    .to_lowercase()
}

/// The cost class of an eval instance, as a phrase ("a backbone controller").
fn eval_class(r: &Runner, c: &ControllerRef) -> Result<String, String> {
    Ok(match c {
        ControllerRef::Fixed(ControllerKind::Mpc) => "an mpc controller".into(),
        ControllerRef::Fixed(k) => format!("a {} controller", format!("{k:?}").to_lowercase()),
        ControllerRef::TrainJob(n) => {
            format!(
                "a policy ({})",
                train_class(&r.train_config(r.job_index(n))?)
            )
        }
        ControllerRef::Policy(_) | ControllerRef::Proposed(_) | ControllerRef::ProposedLocal => {
            "a policy file".into()
        }
    })
}

/// The one cost class of an eval job's instances (`Err`: they differ).
fn eval_job_class(r: &Runner, e: &EvalTask) -> Result<Result<String, String>, String> {
    let classes: Vec<String> = e
        .controllers
        .iter()
        .map(|c| eval_class(r, c))
        .collect::<Result<_, _>>()?;
    Ok(match classes.split_first() {
        Some((first, rest)) if rest.iter().all(|c| c == first) => Ok(first.clone()),
        Some(_) => Err(format!(
            "its instances differ in kind ({})",
            classes.join(", ")
        )),
        None => Err("it has no controllers".into()),
    })
}

/// Seconds per grid episode of a finished eval folder (its `summary.json`'s grid wall time
/// over the base grid's episodes: the c50 extension's episodes are in the time, not the count).
fn seconds_per_episode(dir: &Path, e: &EvalTask) -> Option<f64> {
    if !e.durations.is_empty() {
        return None;
    }
    let text = std::fs::read_to_string(dir.join("summary.json")).ok()?;
    let wall = serde_json::from_str::<Value>(&text).ok()?["wall_seconds_grid"].as_f64()?;
    let (_, cells) = eval_cells(dir, e);
    let episodes = cells as f64 * eval_grid(e).episodes_per_cell as f64;
    (wall > 0.0 && episodes > 0.0).then(|| wall / episodes)
}

/// Fills every row's plan ETA; returns the note printed under the table.
fn plan_etas(r: &Runner, rows: &mut [StatusRow]) -> Result<String, String> {
    // rates measured in the folder, per class: the latest in plan order, a running job's first
    let mut train_rate: BTreeMap<String, (bool, f64)> = BTreeMap::new();
    let mut episode_s: BTreeMap<String, f64> = BTreeMap::new();
    for (i, row) in rows.iter().enumerate() {
        match (&r.plan.jobs[i].task, &row.detail) {
            (
                Task::Train(_),
                StatusDetail::Train {
                    transitions_per_second: Some(v),
                    ..
                },
            ) => {
                let running = row.state == JobState::Running;
                let class = train_class(&r.train_config(i)?);
                if running || !train_rate.get(&class).is_some_and(|x| x.0) {
                    train_rate.insert(class, (running, *v));
                }
            }
            (Task::Eval(e), _) if row.state == JobState::Done => {
                if let (Ok(class), Some(s)) =
                    (eval_job_class(r, e)?, seconds_per_episode(&r.dir(i), e))
                {
                    episode_s.insert(class, s);
                }
            }
            _ => {}
        }
    }
    let mut costs = Vec::with_capacity(rows.len());
    for (i, row) in rows.iter().enumerate() {
        let cost = if row.state == JobState::Done {
            Cost::Done
        } else if row.state == JobState::Blocked {
            // the runner refuses the plan while a job is blocked
            Cost::Unknown(format!("`{}` is blocked", row.name))
        } else {
            match (&r.plan.jobs[i].task, &row.detail) {
                (
                    Task::Train(_),
                    StatusDetail::Train {
                        progress,
                        transitions_per_second,
                        ..
                    },
                ) => {
                    let class = train_class(&r.train_config(i)?);
                    let left = (progress.total_transitions - progress.transitions) as f64;
                    match transitions_per_second.or(train_rate.get(&class).map(|x| x.1)) {
                        Some(v) if v > 0.0 => Cost::Seconds(left / v),
                        _ => Cost::Unknown(format!("no train job with {class} has run yet")),
                    }
                }
                (Task::Eval(e), StatusDetail::Eval { progress, .. }) => match eval_job_class(r, e)?
                {
                    Err(why) => Cost::Unknown(why),
                    Ok(class) => match episode_s.get(&class) {
                        Some(s) => {
                            let cells_left = progress.total_cells.saturating_sub(progress.cells);
                            let episodes = eval_grid(e).episodes_per_cell as f64;
                            Cost::Seconds(cells_left as f64 * episodes * s)
                        }
                        None => Cost::Unknown(format!("no grid of {class} has finished yet")),
                    },
                },
                _ => Cost::Seconds(0.0),
            }
        };
        costs.push(cost);
    }
    let names: Vec<String> = rows.iter().map(|r| r.name.clone()).collect();
    let (etas, unknown) = accumulate(&costs);
    for (row, eta) in rows.iter_mut().zip(etas) {
        row.plan_eta_seconds = eta;
        if let Some(s) = eta {
            row.text.plan_eta = fmt_duration(s);
        } else if row.state != JobState::Done {
            row.text.plan_eta = "?".into();
        }
    }
    Ok(match unknown {
        Some((k, why)) => format!("{PLAN_ETA_RULE}\n  ? from `{}` on: {why}", names[k]),
        None => PLAN_ETA_RULE.to_string(),
    })
}

/// Running sums of the unfinished jobs' costs in plan order (`None` for finished jobs and from
/// the first unmeasurable job on); that job's index and reason.
fn accumulate(costs: &[Cost]) -> (Vec<Option<f64>>, Option<(usize, String)>) {
    let mut sum = Some(0.0);
    let mut unknown = None;
    let etas = costs
        .iter()
        .enumerate()
        .map(|(k, c)| match c {
            Cost::Done => None,
            Cost::Seconds(s) => {
                sum = sum.map(|t| t + s);
                sum
            }
            Cost::Unknown(why) => {
                if unknown.is_none() {
                    unknown = Some((k, why.clone()));
                }
                sum = None;
                None
            }
        })
        .collect();
    (etas, unknown)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_etas_add_up_in_order_and_stop_at_the_first_unknown() {
        let costs = [
            Cost::Done,
            Cost::Seconds(10.0),
            Cost::Done,
            Cost::Seconds(5.0),
            Cost::Unknown("no grid yet".into()),
            Cost::Seconds(3.0),
        ];
        let (etas, unknown) = accumulate(&costs);
        assert_eq!(etas, [None, Some(10.0), None, Some(15.0), None, None]);
        assert_eq!(unknown, Some((4, "no grid yet".to_string())));
        let (etas, unknown) = accumulate(&[Cost::Seconds(2.0), Cost::Seconds(0.0)]);
        assert_eq!(etas, [Some(2.0), Some(2.0)]);
        assert_eq!(unknown, None);
    }
}
