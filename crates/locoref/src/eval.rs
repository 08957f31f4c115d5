//! Evaluation jobs as every front end runs them: the job, its progress handed to an observer,
//! its figures written to a JSON file; nothing printed.

use locoref_eval::job::{self, EvalEvent, EvalJob, EvalOutcome};
use std::path::Path;

/// Runs an evaluation job, handing its progress to `on_event`, and writes its figures to
/// `json` if given.
pub fn run_eval(
    job: &EvalJob,
    json: Option<&Path>,
    on_event: &(dyn Fn(&EvalEvent) + Sync),
) -> Result<EvalOutcome, String> {
    let outcome = job::run_eval(job, on_event)?;
    if let Some(p) = json {
        job::write_json_atomic(p, &outcome.summary_json())?;
    }
    Ok(outcome)
}
