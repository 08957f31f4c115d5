//! Plain-text printing of what the libraries report, shared by the command line and the Python
//! extension: an evaluation's progress on stderr (a rewritten line on a terminal, a line per
//! tenth of the cells in a log), a plan run's and a replay's lines on stdout, warnings on
//! stderr.

use crate::episode::{result_header, result_row};
use crate::plan::{fmt_duration, PlanEvent};
use crate::replay::ReplayEvent;
use locoref_eval::job::EvalEvent;
use locoref_rl::run::{iteration_line, TrainWarning};
use std::io::Write;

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

/// Prints a training run's warning to stderr.
pub fn print_train_warning(w: &TrainWarning) {
    eprintln!("warning: {w}");
}

/// Prints one plan event: progress lines and tables on stdout, evaluation progress and
/// warnings on stderr.
pub fn print_plan_event(e: &PlanEvent<'_>) {
    match e {
        PlanEvent::Status {
            out,
            status,
            after_run,
        } => {
            if *after_run {
                println!("\nlocoref reproduce: status of {}", out.display());
            }
            print!("{}", status.table());
        }
        PlanEvent::NiceFailed => eprintln!("warning: --nice: nice(19) failed"),
        PlanEvent::PlanStart {
            out,
            total,
            already,
        } => println!(
            "locoref reproduce: {total} job(s) in {}, {already} already done",
            out.display()
        ),
        PlanEvent::JobStart {
            position,
            jobs,
            kind,
            name,
            dir,
        } => println!(
            "\n== [{position}/{jobs}] {} job `{name}` starts ({})",
            kind.name(),
            dir.display()
        ),
        PlanEvent::JobDone {
            kind,
            name,
            seconds,
        } => println!(
            "== {} job `{name}` done in {}",
            kind.name(),
            fmt_duration(*seconds)
        ),
        PlanEvent::PlanDone {
            ran,
            seconds,
            done,
            total,
        } => println!(
            "\nlocoref reproduce: ran {ran} job(s) in {}; {done}/{total} done",
            fmt_duration(*seconds)
        ),
        PlanEvent::DefaultsNote(note) => println!("{note}"),
        PlanEvent::InputsCarriedOver { job } => {
            println!("job `{job}`: recorded inputs carried over to this build's configuration keys")
        }
        PlanEvent::Adopting { dir, job } => {
            println!("adopting the existing {} for job `{job}`", dir.display())
        }
        PlanEvent::ProgressEval {
            job,
            transitions,
            iteration,
            dir,
        } => println!(
            "== progress evaluation of job `{job}` at {transitions} transitions (iteration \
             {iteration}) into {}",
            dir.display()
        ),
        PlanEvent::Eval(e) => print_eval_event(e),
        PlanEvent::EvalDone(outcome) => print!("{}", outcome.text()),
        PlanEvent::TrainStarted(s) => print!("{}", s.text()),
        PlanEvent::TrainIteration(s) => println!("{}", iteration_line(s)),
        PlanEvent::TrainWarning(w) => print_train_warning(w),
        PlanEvent::TrainDone(outcome) => print!("{}", outcome.text()),
        PlanEvent::Report(md) => println!("{md}"),
    }
}

/// "1.23 MB" style size.
fn megabytes(n: usize) -> String {
    format!("{:.2} MB", n as f64 / 1e6)
}

/// "survived" or "fell (criterion) at t s".
fn outcome_text(survived: bool, reason: &Option<String>, time: Option<f64>) -> String {
    if survived {
        "survived".into()
    } else {
        format!(
            "fell ({}) at {:.3} s",
            reason.as_deref().unwrap_or("?"),
            time.unwrap_or(f64::NAN)
        )
    }
}

/// A recorded `run`-style episode: its command, result row, push and fall.
fn print_replayed_run(
    controller: &str,
    o: &crate::episode::EpisodeOptions,
    result: &locoref_env::episode::EpisodeResult,
    rec: &crate::replay::record::Recording,
) {
    println!(
        "controller: {controller}   command: vx={} vy={} yaw_rate={}   seed={}",
        o.vx, o.vy, o.yaw_rate, o.seed
    );
    println!("{}", result_header());
    println!("{}", result_row("replay", result));
    if let Some(p) = &rec.meta.push {
        println!(
            "push Δv_b = ({}, {}, {}) m/s at {:.3} s",
            p.dv_b[0], p.dv_b[1], p.dv_b[2], p.time
        );
    }
    if let Some(f) = &rec.meta.fall {
        println!("fall at {:.3} s: {}", f.tick_time, f.criterion);
    }
}

/// An evaluation episode rerun: which one, its cached and replayed outcomes.
fn print_replayed_eval_episode(
    dir: &std::path::Path,
    instance: &str,
    cell: &str,
    r: &locoref_eval::runner::EpisodeRecord,
    replayed: &locoref_eval::runner::EpisodeOutcome,
    matches: bool,
) {
    println!(
        "evaluation episode {} of {cell} ({instance} of {}, seed {:#018x})",
        r.index,
        dir.display(),
        r.seed
    );
    println!(
        "cached:   {}",
        outcome_text(r.survived, &r.fall_reason, r.fall_time)
    );
    println!(
        "replayed: {}{}",
        outcome_text(replayed.survived, &replayed.fall_reason, replayed.fall_time),
        if matches {
            " (matches the cache)"
        } else {
            " (DIFFERS from the cache)"
        }
    );
}

/// Prints one replay event: what was replayed and written on stdout, a missing setup file's
/// assumption on stderr.
pub fn print_replay_event(e: &ReplayEvent<'_>) {
    match e {
        ReplayEvent::Run {
            controller,
            options,
            result,
            recording,
        } => print_replayed_run(controller, options, result, recording),
        ReplayEvent::SetupMissing { dir } => eprintln!(
            "locoref replay: {} has no {} (written by newer `locoref eval`); assuming the \
             backbone with the default configuration (pass --controller/--config/--set as \
             the evaluation did)",
            dir.display(),
            locoref_eval::job::SETUP_FILE
        ),
        ReplayEvent::EvalEpisode {
            dir,
            instance,
            cell,
            cached,
            replayed,
            matches,
        } => print_replayed_eval_episode(dir, instance, cell, cached, replayed, *matches),
        ReplayEvent::Failure {
            cell,
            episode,
            replayed,
            matches,
            file,
            bytes,
        } => println!(
            "{:<24} episode {:>3}: {}{}  -> {} ({})",
            cell,
            episode,
            outcome_text(replayed.survived, &replayed.fall_reason, replayed.fall_time),
            if *matches {
                ""
            } else {
                " (DIFFERS from the cache)"
            },
            file.display(),
            megabytes(*bytes)
        ),
        ReplayEvent::FailuresDone {
            written,
            per_cell,
            out,
        } => println!(
            "{written} replays of failed episodes (at most {per_cell} per cell) in {}; \
             index.json lists them",
            out.display()
        ),
        ReplayEvent::Go2Log {
            ticks,
            recording: rec,
            ..
        } => println!(
            "go2 log: {} ticks, {} frames, {:.2} s{}",
            ticks,
            rec.meta.frames,
            rec.meta.end_time,
            match &rec.meta.fall {
                Some(f) => format!(", safety damping at {:.3} s ({})", f.time, f.reason),
                None => String::new(),
            }
        ),
        ReplayEvent::Written {
            page,
            bytes,
            recording: rec,
            trajectory,
        } => println!(
            "wrote {} ({}, {} frames at {:.0} Hz over {:.2} s){}",
            page.display(),
            megabytes(*bytes),
            rec.meta.frames,
            1.0 / rec.meta.frame_dt,
            rec.meta.end_time,
            trajectory
                .map(|t| format!(" and {}", t.display()))
                .unwrap_or_default()
        ),
    }
}
