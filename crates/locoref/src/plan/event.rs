//! What the plan runner reports while it works; a front end decides how to show it (the CLI
//! prints it, see `cli::print::print_plan_event`).

use super::{JobKind, Status};
use locoref_eval::job::{EvalEvent, EvalOutcome};
use locoref_rl::run::{SessionStart, TrainOutcome, TrainWarning};
use locoref_rl::IterationStats;
use std::path::Path;

/// One step of a plan run, in the order it happens.
pub enum PlanEvent<'a> {
    /// The status of the plan's jobs (`--status`, or after a run).
    Status {
        /// The plan folder.
        out: &'a Path,
        /// The jobs' status.
        status: &'a Status,
        /// Whether jobs ran before it (the status that closes a run).
        after_run: bool,
    },
    /// Lowering the priority to nice 19 failed; the plan runs at the current priority.
    NiceFailed,
    /// A run starts: `total` jobs to consider, `already` of them done.
    PlanStart {
        /// The plan folder.
        out: &'a Path,
        /// Jobs the run considers.
        total: usize,
        /// Of those, already finished.
        already: usize,
    },
    /// A job starts.
    JobStart {
        /// Its position among the plan's jobs counting the finished ones (1-based).
        position: usize,
        /// The plan's number of jobs.
        jobs: usize,
        /// Its kind.
        kind: JobKind,
        /// Its name.
        name: &'a str,
        /// Its folder.
        dir: &'a Path,
    },
    /// A job finished.
    JobDone {
        /// Its kind.
        kind: JobKind,
        /// Its name.
        name: &'a str,
        /// Wall time (s).
        seconds: f64,
    },
    /// The run ends: `ran` jobs in `seconds`, `done` of `total` finished.
    PlanDone {
        /// Jobs run in this session.
        ran: usize,
        /// Wall time (s).
        seconds: f64,
        /// Jobs finished.
        done: usize,
        /// Jobs the run considered.
        total: usize,
    },
    /// A job names no `config`: which defaults it runs.
    DefaultsNote(&'a str),
    /// A job folder's recorded inputs were rewritten in this build's schema (same values).
    InputsCarriedOver {
        /// The job.
        job: &'a str,
    },
    /// A job adopts a folder that already holds a run or a cell cache.
    Adopting {
        /// The folder.
        dir: &'a Path,
        /// The job.
        job: &'a str,
    },
    /// The progress evaluation of a training checkpoint starts.
    ProgressEval {
        /// The train job.
        job: &'a str,
        /// Transitions at the checkpoint.
        transitions: u64,
        /// Its iteration.
        iteration: u64,
        /// The evaluation's folder.
        dir: &'a Path,
    },
    /// Progress of an evaluation (a job's or a progress evaluation's).
    Eval(&'a EvalEvent),
    /// An evaluation finished.
    EvalDone(&'a EvalOutcome),
    /// A training session starts.
    TrainStarted(&'a SessionStart),
    /// A training iteration was logged.
    TrainIteration(&'a IterationStats),
    /// A training run worked around a problem of its files.
    TrainWarning(&'a TrainWarning),
    /// A training session finished.
    TrainDone(&'a TrainOutcome),
    /// A report job's comparison (Markdown).
    Report(&'a str),
}

/// Where a plan run sends its [`PlanEvent`]s (called from evaluation worker threads too).
pub type PlanObserver<'o> = &'o (dyn Fn(&PlanEvent<'_>) + Sync);

/// An observer that ignores every event.
pub fn ignore_events(_: &PlanEvent<'_>) {}
