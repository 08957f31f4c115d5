//! Running a plan's jobs: training with progress evaluations, evaluation, reports, and when
//! a job's outputs are complete.

use super::schema::{
    EvalTask, JobKind, ReportStudy, ReportTask, Task, TrainTask, DEFAULT_PROGRESS_EPISODES,
};
use super::{atomic_write, create_dir, e2s, millions_label, PlanEvent, Runner};
use locoref_eval::controller::ControllerRef;
use locoref_eval::job::{grid_preset, EvalJob, EvalOutcome};
use locoref_eval::runner::Shard;
use locoref_rl::run::{latest_checkpoint, TrainObserver, TrainRun, TrainStart, TrainWarning};
use locoref_rl::IterationStats;
use locoref_rl::LocorefConfig;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

impl Runner<'_> {
    /// The folder of job `i`.
    pub(super) fn dir(&self, i: usize) -> PathBuf {
        self.out.join(&self.plan.jobs[i].name)
    }

    /// The index of a job named in the (validated) plan.
    pub(super) fn job_index(&self, name: &str) -> usize {
        self.plan
            .jobs
            .iter()
            .position(|j| j.name == name)
            .expect("validated job name")
    }

    /// Job `i`'s training task (`None` for other kinds).
    fn train_task(&self, i: usize) -> Option<&TrainTask> {
        match &self.plan.jobs[i].task {
            Task::Train(t) => Some(t),
            _ => None,
        }
    }

    fn progress_every(&self, i: usize) -> u64 {
        self.train_task(i).map_or(0, |t| t.progress_every)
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
    pub(super) fn progress_eval(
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
        (self.on_event)(&PlanEvent::ProgressEval {
            job: &j.name,
            transitions: t,
            iteration,
            dir: &pdir,
        });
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
                Some(
                    self.train_task(i)
                        .map_or(DEFAULT_PROGRESS_EPISODES, |t| t.progress_episodes),
                ),
                false,
            )?,
            pdir,
        );
        job.name = Some(j.name.clone());
        job.threads = self.threads;
        job.nominal = 0;
        self.evaluate(&job, None)?;
        write_progress_table(&self.dir(i))
    }

    fn run_train(&self, i: usize, t: &TrainTask) -> Result<(), String> {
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
            seed: t.seed,
            start,
        };
        let mut obs = ProgressEvals {
            runner: self,
            job: i,
            cfg: &cfg,
        };
        let outcome = locoref_rl::run::train_run(&run, &mut obs)?;
        (self.on_event)(&PlanEvent::TrainDone(&outcome));
        Ok(())
    }

    /// Runs an evaluation with its progress and its summary as plan events; writes its
    /// figures to `json` if given.
    fn evaluate(&self, job: &EvalJob, json: Option<&Path>) -> Result<EvalOutcome, String> {
        let on_event = self.on_event;
        let outcome = crate::eval::run_eval(job, json, &|e| on_event(&PlanEvent::Eval(e)))?;
        on_event(&PlanEvent::EvalDone(&outcome));
        Ok(outcome)
    }

    pub(super) fn run_eval(
        &self,
        i: usize,
        e: &EvalTask,
        shard: Option<Shard>,
        shard_json: Option<PathBuf>,
    ) -> Result<EvalOutcome, String> {
        let (config, sets, disturbance) = self.eval_config(&self.plan.jobs[i].name, e)?;
        let controllers = e
            .controllers
            .iter()
            .map(|c| match c {
                ControllerRef::TrainJob(t) => {
                    ControllerRef::Policy(self.out.join(t).join("final.safetensors"))
                }
                fixed => fixed.clone(),
            })
            .collect();
        let job = EvalJob {
            controllers,
            name: e.set_name.clone(),
            grid: locoref_eval::job::grid_for(
                &e.grid,
                e.episodes,
                e.no_extension,
                disturbance,
                e.directions.as_deref(),
            )?,
            out: self.dir(i),
            instance: None,
            seed: e.seed,
            threads: self.threads,
            nominal: e.nominal,
            config,
            sets,
            disturbance,
            shard,
            merge: Vec::new(),
            durations: e.durations.clone(),
            recovery: e
                .recovery
                .then(locoref_eval::recovery::RecoveryConfig::default),
        };
        let json = shard_json.unwrap_or_else(|| self.dir(i).join("summary.json"));
        self.evaluate(&job, Some(&json))
    }

    fn run_report(&self, i: usize, r: &ReportTask) -> Result<(), String> {
        let paths: Vec<PathBuf> = r.results.iter().map(|r| self.out.join(r)).collect();
        // a study's outputs first: comparison.md, written last, marks the job done
        if r.study == Some(ReportStudy::Ablation) {
            let paper =
                locoref_eval::ablation::PaperAblations::builtin().map_err(|e| e.to_string())?;
            let (md, _) = locoref_eval::ablation::ablation_study(
                &paths[0],
                &paths[1..],
                &paper,
                Some(&self.dir(i)),
            )
            .map_err(|e| e.to_string())?;
            (self.on_event)(&PlanEvent::Report(&md));
        }
        let (md, _) = locoref_eval::job::compare_results(&paths, Some(&self.dir(i)))?;
        (self.on_event)(&PlanEvent::Report(&md));
        Ok(())
    }

    /// For a train or eval job without `config`: which defaults it runs (the built-in ones,
    /// the values of configs/paper.toml), so that a plan cannot start an 85 M run unsaid.
    pub(super) fn defaults_note(&self, i: usize) -> Result<Option<String>, String> {
        let j = &self.plan.jobs[i];
        if j.config().is_some() || j.kind() == JobKind::Report {
            return Ok(None);
        }
        let sets = j.sets();
        Ok(Some(match j.kind() {
            JobKind::Train => {
                let t = &self.train_config(i)?.train;
                format!(
                    "job `{}` names no `config`: it trains with the built-in defaults (the paper's \
                     recipe, configs/paper.toml){}: {} envs × {} steps, {} iterations to {} transitions",
                    j.name,
                    if sets.is_empty() { "" } else { " and its `sets`" },
                    t.envs,
                    t.rollout_steps,
                    t.iterations(),
                    t.total_transitions
                )
            }
            _ => format!(
                "job `{}` names no `config`: fixed controllers run the built-in defaults (the \
                 paper's configuration, configs/paper.toml){}; a policy its stored training configuration",
                j.name,
                if sets.is_empty() { "" } else { " with its `sets`" }
            ),
        }))
    }

    /// Whether the job's outputs are complete.
    pub(super) fn done(&self, i: usize) -> Result<bool, String> {
        let dir = self.dir(i);
        Ok(match self.plan.jobs[i].kind() {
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

    pub(super) fn run_job(&self, i: usize) -> Result<(), String> {
        if let Some(note) = self.defaults_note(i)? {
            (self.on_event)(&PlanEvent::DefaultsNote(&note));
        }
        match &self.plan.jobs[i].task {
            Task::Train(t) => self.run_train(i, t),
            Task::Eval(e) => self.run_eval(i, e, None, None).map(|_| ()),
            Task::Report(r) => self.run_report(i, r),
        }
    }
}

/// A train job's observer: its log lines as plan events, and the progress evaluation of each
/// checkpoint that is due one.
struct ProgressEvals<'a, 'p> {
    runner: &'a Runner<'p>,
    job: usize,
    cfg: &'a LocorefConfig,
}

impl TrainObserver for ProgressEvals<'_, '_> {
    fn started(&mut self, s: &locoref_rl::run::SessionStart) {
        (self.runner.on_event)(&PlanEvent::TrainStarted(s));
    }
    fn iteration(&mut self, s: &IterationStats, _total: u64) {
        (self.runner.on_event)(&PlanEvent::TrainIteration(s));
    }
    fn warning(&mut self, w: &TrainWarning) {
        (self.runner.on_event)(&PlanEvent::TrainWarning(w));
    }
    fn checkpoint(&mut self, iteration: u64, path: &Path) -> Result<(), String> {
        self.runner
            .progress_eval(self.job, self.cfg, iteration, path)
    }
}

pub(super) fn eval_done(dir: &Path) -> bool {
    (dir.join(locoref_eval::report::RESULTS_FILE).exists()
        || dir.join(locoref_eval::job::SWEEP_FILE).exists())
        && dir.join(locoref_eval::report::REPORT_FILE).exists()
}

pub(super) fn read_metrics_lenient(dir: &Path) -> Vec<IterationStats> {
    let p = dir.join("metrics.jsonl");
    let Ok(text) = std::fs::read_to_string(&p) else {
        return Vec::new();
    };
    // a killed run may leave a torn last line: status reads what parses
    text.lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

pub(super) fn last_transitions(dir: &Path) -> u64 {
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
pub(super) fn progress_rows(dir: &Path) -> Vec<Value> {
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
