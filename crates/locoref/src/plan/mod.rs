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
//!
//! Modules: [`schema`] (the plan file and its typed jobs), [`record`] (`job.json` and the
//! fingerprint comparison), [`exec`] (running jobs), [`status`] (typed status rows),
//! [`lock`] (the folder lock), [`event`] (what a run reports; the library prints nothing).

pub mod event;
pub mod exec;
pub mod lock;
pub mod record;
pub mod schema;
pub mod status;

pub use event::{ignore_events, PlanEvent, PlanObserver};
pub use lock::{other_holder, write_driver_lock, LiveLock};
use lock::{write_lock, LOCK_FILE};
use locoref_eval::runner::Shard;
use locoref_eval::EvalError;
use record::Mismatch;
pub use schema::{
    EvalTask, JobKind, JobSpec, Plan, RawJob, ReportStudy, ReportTask, Task, TrainTask,
};
use serde_json::{json, Value};
pub use status::{JobState, Status, StatusRow};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Format tag of `job.json`.
const JOB_FORMAT: &str = "locoref-reproduce-job-v1";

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

/// The plan runner's view of one output folder.
pub(crate) struct Runner<'a> {
    plan: &'a Plan,
    out: PathBuf,
    threads: Option<usize>,
    /// Where the run's events go.
    on_event: PlanObserver<'a>,
}

pub(super) fn e2s(e: impl std::fmt::Display) -> String {
    e.to_string()
}

pub(super) fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    locoref_io::atomic_write(path, bytes).map_err(e2s)
}

pub(super) fn create_dir(path: &Path) -> Result<(), String> {
    std::fs::create_dir_all(path).map_err(|e| format!("cannot create {}: {e}", path.display()))
}

/// The key of a `key=value` override.
pub(super) fn set_key(s: &str) -> &str {
    s.split_once('=').map_or(s, |(k, _)| k).trim()
}

/// Transitions as millions for folder names: 10000000 → "10M", 1024 → "0.001024M".
pub(super) fn millions_label(t: u64) -> String {
    let (whole, frac) = (t / 1_000_000, t % 1_000_000);
    if frac == 0 {
        format!("{whole}M")
    } else {
        let f = format!("{frac:06}");
        format!("{whole}.{}M", f.trim_end_matches('0'))
    }
}

/// Seconds as `h:mm:ss`.
pub fn fmt_duration(s: f64) -> String {
    let s = s.max(0.0) as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// `locoref reproduce`: runs (or reports the status of) a plan in `--out`, reporting to
/// `on_event`.
pub fn reproduce(a: ReproduceArgs, on_event: PlanObserver<'_>) -> Result<(), EvalError> {
    if a.threads == Some(0) {
        return Err(EvalError::setting("threads", "must be at least 1"));
    }
    let plan = Plan::load(&a.plan)?;
    if let Some(o) = &a.only {
        if !plan.jobs.iter().any(|j| &j.name == o) {
            return Err(EvalError::setting(
                "only",
                format!("{o}: the plan has no job named `{o}`"),
            ));
        }
    }
    let r = Runner {
        plan: &plan,
        out: a.out.clone(),
        threads: a.threads,
        on_event,
    };
    if a.status {
        let s = status::status(&r)?;
        on_event(&PlanEvent::Status {
            out: &a.out,
            status: &s,
            after_run: false,
        });
        if let Some(p) = &a.json {
            crate::write_json_atomic(p, &s.to_json())?;
        }
        return Ok(());
    }
    if a.nice {
        // SAFETY: nice(2) only changes this thread's priority; threads started later inherit it.
        let rc = unsafe { libc::nice(19) };
        if rc == -1 {
            on_event(&PlanEvent::NiceFailed);
        }
    }
    create_dir(&a.out)?;
    if let Some(LiveLock { pid, jobs, .. }) = lock::other_holder(&a.out) {
        return Err(EvalError::from(format!(
            "another locoref reproduce (pid {pid}, job(s) `{}`) is running in {}",
            jobs.join("`, `"),
            a.out.display()
        )));
    }
    prepare_out(&a.out)?;
    write_lock(&a.out, "")?;
    let result = run_plan(&r, a.only.as_deref());
    let _ = std::fs::remove_file(a.out.join(LOCK_FILE));
    let s = status::status(&r);
    if let Ok(s) = &s {
        on_event(&PlanEvent::Status {
            out: &a.out,
            status: s,
            after_run: true,
        });
        if let Some(p) = &a.json {
            crate::write_json_atomic(p, &s.to_json())?;
        }
    }
    result?;
    Ok(s.map(|_| ())?)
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
        on_event: &ignore_events,
    };
    status::status(&r).map(|s| s.to_json())
}

/// For every job of `plan` whose folder in `out` has a `job.json`: the fingerprint recorded
/// there and the one this build computes from the plan (`None` while the job's inputs are not
/// there yet). Equal fingerprints mean this build continues the job exactly where it stands.
/// Reads only.
pub fn recorded_fingerprints(
    plan: &Path,
    out: &Path,
) -> Result<Vec<(String, String, Option<String>)>, String> {
    let plan = Plan::load(plan)?;
    let r = Runner {
        plan: &plan,
        out: out.to_path_buf(),
        threads: None,
        on_event: &ignore_events,
    };
    let mut rows = Vec::new();
    for (i, j) in plan.jobs.iter().enumerate() {
        let p = r.dir(i).join("job.json");
        let Ok(text) =
            locoref_io::read_text_limited(&p, "job record", locoref_io::MAX_JSON_FILE_BYTES)
        else {
            continue;
        };
        let old: Value =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
        let now = r
            .record(i)?
            .map(|v| v["fingerprint"].as_str().unwrap_or("").to_string());
        rows.push((
            j.name.clone(),
            old["fingerprint"].as_str().unwrap_or("").to_string(),
            now,
        ));
    }
    Ok(rows)
}

/// Runs one job of a plan (or, for an eval job, one shard of its grid) in `out` — the unit of
/// work a cluster driver schedules. Refuses a job whose recorded inputs changed or whose
/// dependencies are unfinished. It takes no folder lock: the caller (e.g. the Ray driver,
/// which holds `reproduce.lock`) makes sure no two processes run the same job at once.
/// Returns `{"job", "done", "complete"}`: `complete` is false when a shard's cells wait for
/// the other shards (run the shards again, then the job once without a shard). Its progress
/// goes to `on_event`.
pub fn run_single_job(
    plan: &Path,
    out: &Path,
    job: &str,
    threads: Option<usize>,
    shard: Option<Shard>,
    on_event: PlanObserver<'_>,
) -> Result<Value, String> {
    if threads == Some(0) {
        return Err("threads must be at least 1".into());
    }
    let plan = Plan::load(plan)?;
    let r = Runner {
        plan: &plan,
        out: out.to_path_buf(),
        threads,
        on_event,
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
    match (&plan.jobs[i].task, shard) {
        (Task::Eval(e), Some(sh)) => {
            let st = r
                .dir(i)
                .join("cache")
                .join(locoref_eval::runner::SHARDS_DIR)
                .join(format!("status-{}-of-{}.json", sh.index, sh.count));
            let outcome = r
                .run_eval(i, e, Some(sh), Some(st))
                .map_err(|e| format!("job `{job}` shard {sh}: {e}"))?;
            complete = outcome.summary_json()["complete"]
                .as_bool()
                .unwrap_or(false);
        }
        (_, Some(_)) => {
            return Err(format!(
                "job `{job}` is a {} job: only eval jobs run in shards",
                plan.jobs[i].kind().name()
            ))
        }
        (_, None) => r.run_job(i).map_err(|e| format!("job `{job}`: {e}"))?,
    }
    Ok(json!({"job": job, "done": r.done(i)?, "complete": complete}))
}

fn run_plan(r: &Runner, only: Option<&str>) -> Result<(), EvalError> {
    let n = r.plan.jobs.len();
    // refuse changed inputs up front, before hours of work
    for i in 0..n {
        if let Err(Mismatch(m)) = r.check(i)? {
            return Err(m.into());
        }
    }
    let mut done: Vec<bool> = (0..n).map(|i| r.done(i)).collect::<Result<_, _>>()?;
    let todo: Vec<usize> = match only {
        Some(o) => {
            let i = r.job_index(o);
            if let Some(&d) = r.plan.deps[i].iter().find(|&&d| !done[d]) {
                return Err(EvalError::setting(
                    "only",
                    format!(
                        "{o}: its dependency `{}` is not finished; run it first (or run the \
                         whole plan)",
                        r.plan.jobs[d].name
                    ),
                ));
            }
            vec![i]
        }
        None => (0..n).collect(),
    };
    let total = todo.len();
    let already = todo.iter().filter(|&&i| done[i]).count();
    (r.on_event)(&PlanEvent::PlanStart {
        out: &r.out,
        total,
        already,
    });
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
            return Err(m.into());
        }
        r.record_inputs(i)?;
        write_lock(&r.out, &j.name)?;
        let k = done.iter().filter(|&&d| d).count() + 1;
        (r.on_event)(&PlanEvent::JobStart {
            position: k,
            jobs: n,
            kind: j.kind(),
            name: &j.name,
            dir: &r.dir(i),
        });
        let tj = Instant::now();
        r.run_job(i).map_err(|e| format!("job `{}`: {e}", j.name))?;
        if !r.done(i)? {
            return Err(EvalError::from(format!(
                "job `{}` returned but its outputs in {} are incomplete",
                j.name,
                r.dir(i).display()
            )));
        }
        done[i] = true;
        ran += 1;
        (r.on_event)(&PlanEvent::JobDone {
            kind: j.kind(),
            name: &j.name,
            seconds: tj.elapsed().as_secs_f64(),
        });
    }
    (r.on_event)(&PlanEvent::PlanDone {
        ran,
        seconds: t0.elapsed().as_secs_f64(),
        done: todo.iter().filter(|&&i| done[i]).count(),
        total,
    });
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
    fn a_job_without_config_says_which_defaults_it_runs() {
        let plan = Plan::parse(
            "[[job]]\nname='t'\nkind='train'\n[[job]]\nname='e'\nkind='eval'\ncontrollers=['backbone']\nsets=['env.noise.enabled=false']\n[[job]]\nname='c'\nkind='train'\nconfig='../../configs/paper.toml'\n",
        )
        .unwrap();
        let r = Runner {
            plan: &plan,
            out: PathBuf::from("unused"),
            threads: None,
            on_event: &ignore_events,
        };
        let t = r.defaults_note(0).unwrap().unwrap();
        assert!(
            t.contains("built-in defaults") && t.contains("649 iterations to 85000000 transitions"),
            "{t}"
        );
        let e = r.defaults_note(1).unwrap().unwrap();
        assert!(e.contains("with its `sets`"), "{e}");
        assert_eq!(r.defaults_note(2).unwrap(), None);
    }

    #[test]
    fn a_train_job_starts_from_another_train_jobs_policy_recorded_by_content() {
        let text = "[[job]]\nname='a'\nkind='train'\n\
                    [[job]]\nname='b'\nkind='train'\ninit_from='train:a'\n\
                    [[job]]\nname='e'\nkind='eval'\ncontrollers=['backbone']\nterrain='slope:-10'\nsets=['controller.ground.footholds=true']\n";
        let plan = Plan::parse(text).unwrap();
        assert_eq!(plan.deps[1], vec![0]);
        let out = locoref_test_support::tempdir::unique_dir("locoref-plan-init-from");
        let r = Runner {
            plan: &plan,
            out: out.clone(),
            threads: None,
            on_event: &ignore_events,
        };
        assert_eq!(
            r.train_config(1).unwrap().train.init_from,
            Some(out.join("a").join("final.safetensors"))
        );
        assert_eq!(r.train_config(0).unwrap().train.init_from, None);
        // no policy yet: no record; then its content, not the folder, in the fingerprint
        assert!(r.record(1).unwrap().is_none());
        std::fs::create_dir_all(out.join("a")).unwrap();
        std::fs::write(out.join("a/final.safetensors"), b"weights").unwrap();
        let rec = r.record(1).unwrap().unwrap();
        assert_eq!(rec["config"]["train"]["init_from"], "train:a");
        assert!(rec["inputs"]["a"].is_string(), "{rec}");
        let fp = rec["fingerprint"].clone();
        std::fs::write(out.join("a/final.safetensors"), b"other weights").unwrap();
        assert_ne!(r.record(1).unwrap().unwrap()["fingerprint"], fp);
        // the eval's terrain spelling comes before its sets
        match &plan.jobs[2].task {
            Task::Eval(e) => assert_eq!(
                e.sets,
                [
                    "terrain.kind=slope",
                    "terrain.angle_deg=10.0",
                    "terrain.direction=down",
                    "controller.ground.footholds=true"
                ]
            ),
            t => panic!("{t:?}"),
        }
        std::fs::remove_dir_all(&out).ok();
        for (bad, want) in [
            ("[[job]]\nname='b'\nkind='train'\ninit_from='a'\n", "train:JOB"),
            ("[[job]]\nname='b'\nkind='train'\ninit_from='train:x'\n", "no job named `x`"),
            ("[[job]]\nname='b'\nkind='train'\ninit_from='train:b'\n", "itself"),
            (
                "[[job]]\nname='e'\nkind='eval'\ncontrollers=['backbone']\n[[job]]\nname='b'\nkind='train'\ninit_from='train:e'\n",
                "is an eval job, not a train job",
            ),
            (
                "[[job]]\nname='t'\nkind='train'\n[[job]]\nname='r'\nkind='report'\nresults=['t']\n",
                "results: job `t` is a train job, not an eval job",
            ),
            ("[[job]]\nname='b'\nkind='train'\nterrain='plane'\n", "only to eval"),
            (
                "[[job]]\nname='e'\nkind='eval'\ncontrollers=['backbone']\nterrain='hill:1'\n",
                "`hill:1`",
            ),
        ] {
            let e = Plan::parse(bad).err().unwrap();
            assert!(e.contains(want), "{bad}: {e}");
        }
    }

    #[test]
    fn the_ablation_study_is_a_report_job_of_a_reference_and_arms() {
        let jobs = "[[job]]\nname='r'\nkind='eval'\ncontrollers=['backbone']\n\
                    [[job]]\nname='a'\nkind='eval'\ncontrollers=['backbone']\n";
        let plan = Plan::parse(&format!(
            "{jobs}[[job]]\nname='s'\nkind='report'\nresults=['r','a']\nstudy='ablation'\n"
        ))
        .unwrap();
        match &plan.jobs[2].task {
            Task::Report(r) => assert_eq!(r.study, Some(ReportStudy::Ablation)),
            t => panic!("{t:?}"),
        }
        let e = Plan::parse(&format!(
            "{jobs}[[job]]\nname='s'\nkind='report'\nresults=['r']\nstudy='ablation'\n"
        ))
        .err()
        .unwrap();
        assert!(
            e.contains("job `s`") && e.contains("at least one arm"),
            "{e}"
        );
        let e = Plan::parse(&format!(
            "{jobs}[[job]]\nname='t'\nkind='eval'\ncontrollers=['backbone']\nstudy='ablation'\n"
        ))
        .err()
        .unwrap();
        assert!(e.contains("`study` applies only to report jobs"), "{e}");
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
