//! Plain-text progress of long jobs, shared by the command line and the plan runner: an
//! evaluation's cells on stderr (a rewritten line on a terminal, a line per tenth of the cells
//! in a log) and its summary on stdout.

use locoref_eval::job::{self, EvalEvent, EvalJob, EvalOutcome};
use std::io::Write;
use std::path::Path;

/// Prints one evaluation event to stderr.
pub fn print_eval_event(e: &EvalEvent) {
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    match e {
        EvalEvent::Cells { done, total, .. } => {
            if tty {
                eprint!("\r{e}   ");
                let _ = std::io::stderr().flush();
            } else if done * 10 / (*total).max(1) != (done - 1) * 10 / (*total).max(1) {
                // a log file (or a cluster worker's log) gets a line per tenth
                eprintln!("{e}");
            }
        }
        EvalEvent::InstanceEnd => {
            if tty {
                eprintln!();
            }
        }
        _ => eprintln!("{e}"),
    }
}

/// Runs an evaluation job with its progress on stderr, prints its summary and writes its
/// figures to `json` if given.
pub fn run_eval(job: &EvalJob, json: Option<&Path>) -> Result<EvalOutcome, String> {
    let outcome = run_eval_quietly(job, json, &print_eval_event)?;
    print!("{}", outcome.text());
    Ok(outcome)
}

/// Runs an evaluation job, handing its progress to `on_event`, and writes its figures to
/// `json` if given; prints no summary itself (a library caller's evaluation).
pub fn run_eval_quietly(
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
