//! An evaluation job (what `locoref eval`, a plan's eval job and Python's `evaluate` run):
//! build the controller instances, check and record the cell cache's fingerprints, import
//! shards run elsewhere, run the grid (or one shard of it), and write results, report and
//! figures. Progress arrives as [`EvalEvent`]s; the caller prints them.

use crate::controller::ControllerRef;
use crate::env_runner::{ControllerKind, EnvRunner};
use crate::grid::{DirectionKind, GridSpec};
use crate::recovery::RecoveryConfig;
use crate::runner::{run_grid_shard, Shard};
use crate::stats::ResultSet;
use crate::{io, plots, report, EvalError};
use locoref_env::config::DisturbanceMode;
use locoref_model::Go2Model;
use locoref_rl::LocorefConfig;
use locoref_rl::{Checkpoint, Policy};
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod compare;
mod instances;
mod merge;
mod presets;
mod setup;
mod sweep;

pub use compare::*;
pub use instances::*;
use merge::*;
pub use presets::*;
pub use setup::*;
pub use sweep::*;

/// A lower layer's error that has no variant of its own, as its words.
fn e2s(e: impl fmt::Display) -> EvalError {
    EvalError::Other(e.to_string())
}

/// Writes JSON atomically (pretty, with a final newline).
pub fn write_json_atomic(path: &Path, value: &serde_json::Value) -> Result<(), EvalError> {
    let text = serde_json::to_string_pretty(value).map_err(e2s)? + "\n";
    io::atomic_write(path, text.as_bytes())
}

/// What an evaluation job measures and where it writes.
#[derive(Debug, Clone)]
pub struct EvalJob {
    /// The controllers: one, or several policies as the instances of one result set.
    pub controllers: Vec<ControllerRef>,
    /// Name of the result set (default: backbone, mpc_wbic or policy).
    pub name: Option<String>,
    /// The grid (see [`grid_preset`]).
    pub grid: GridSpec,
    /// Output folder (results.json, results.csv, report.md, figures, cell cache).
    pub out: PathBuf,
    /// Instance name of a single controller (default: its kind, or `seed<k>` of a policy).
    pub instance: Option<String>,
    /// Base seed of the episode seeds.
    pub seed: u64,
    /// Worker threads (`None`: all cores).
    pub threads: Option<usize>,
    /// Undisturbed full trajectories for the nominal characteristics.
    pub nominal: u32,
    /// Configuration (`None`: a policy's stored training configuration, else the defaults).
    pub config: Option<LocorefConfig>,
    /// `key=value` overrides applied on top of that configuration.
    pub sets: Vec<String>,
    /// How the disturbance is applied.
    pub disturbance: DisturbanceMode,
    /// Run only this share of the episodes; writes no report.
    pub shard: Option<Shard>,
    /// Eval folders (or their cache folders) whose cells and shard shares are imported first.
    pub merge: Vec<PathBuf>,
    /// Force-pulse durations (s) of a duration sweep: one complete evaluation per duration in
    /// `out/duration-<s>/`, then the sweep's summary and figure in `out` (empty: one run).
    pub durations: Vec<f64>,
    /// Measure the return to the commanded motion in every surviving episode.
    pub recovery: Option<RecoveryConfig>,
}

impl EvalJob {
    /// A job with the protocol's defaults: `controllers` on `grid` into `out`, seed 0, all
    /// cores, five nominal trajectories, the velocity jump of eq. 10.
    pub fn new(controllers: Vec<ControllerRef>, grid: GridSpec, out: PathBuf) -> Self {
        EvalJob {
            controllers,
            name: None,
            grid,
            out,
            instance: None,
            seed: 0,
            threads: None,
            nominal: 5,
            config: None,
            sets: Vec::new(),
            disturbance: DisturbanceMode::VelocityJump,
            shard: None,
            merge: Vec::new(),
            durations: Vec::new(),
            recovery: None,
        }
    }
}

/// Progress of an [`EvalJob`].
#[derive(Debug, Clone)]
pub enum EvalEvent {
    /// Cells and shard shares imported by `merge`.
    Merged {
        /// Files copied.
        files: usize,
        /// Folders read.
        folders: usize,
        /// The cache they went into.
        cache: PathBuf,
    },
    /// An instance's grid starts.
    InstanceStart {
        /// Result-set name.
        name: String,
        /// Instance name.
        instance: String,
        /// Directions, magnitudes, episodes per cell, and whether undisturbed is included.
        shape: (usize, usize, u32, bool),
        /// Worker threads.
        threads: usize,
        /// The cell cache.
        cache: PathBuf,
    },
    /// Cells of the current instance done.
    Cells {
        /// Done.
        done: usize,
        /// In all.
        total: usize,
        /// Seconds since the instance started.
        elapsed_s: f64,
    },
    /// The current instance's grid ended.
    InstanceEnd,
    /// Extension cells run so the mean curve of several instances reaches its crossing.
    MeanCurveExtended {
        /// Cells added.
        cells: usize,
    },
}

impl fmt::Display for EvalEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EvalEvent::Merged {
                files,
                folders,
                cache,
            } => write!(
                f,
                "locoref eval: merged {files} cell and shard files from {folders} folder(s) into {}",
                cache.display()
            ),
            EvalEvent::InstanceStart {
                name,
                instance,
                shape: (d, m, e, u),
                threads,
                cache,
            } => write!(
                f,
                "locoref eval: {name} ({instance}), {d} directions × {m} magnitudes × {e} episodes{}, {threads} threads; cache {}",
                if *u { " + undisturbed" } else { "" },
                cache.display()
            ),
            EvalEvent::Cells {
                done,
                total,
                elapsed_s,
            } => {
                let eta = if *done > 0 {
                    elapsed_s / *done as f64 * (total - done) as f64
                } else {
                    0.0
                };
                write!(
                    f,
                    "  cells {done}/{total}  elapsed {elapsed_s:.0} s  eta {eta:.0} s"
                )
            }
            EvalEvent::InstanceEnd => Ok(()),
            EvalEvent::MeanCurveExtended { cells } => write!(
                f,
                "locoref eval: {cells} extension cells so the mean curve reaches its crossing"
            ),
        }
    }
}

/// What an [`EvalJob`] produced.
#[derive(Debug, Clone)]
pub enum EvalOutcome {
    /// A shard did its share (`shard` set): no report.
    Shard {
        /// The shard.
        shard: Shard,
        /// Cells still waiting for other shards' shares ("instance: cell").
        waiting: Vec<String>,
        /// Instance names.
        instances: Vec<String>,
        /// Wall time (s).
        wall_s: f64,
        /// Worker threads.
        threads: usize,
        /// The cell cache.
        cache: PathBuf,
    },
    /// The whole grid: results, report and figures written to the output folder.
    Complete {
        /// The result set.
        set: ResultSet,
        /// report.md's text.
        report_md: String,
        /// The figures of `--json` ([`EvalOutcome::summary_json`]).
        summary: serde_json::Value,
        /// Grid survival (eq. 11), percent.
        grid_survival: f64,
        /// Wall time of the grid (s).
        wall_grid_s: f64,
        /// The output folder.
        out: PathBuf,
    },
    /// A duration sweep: every duration's evaluation, and the sweep's summary and figure.
    Sweep {
        /// sweep.json's contents.
        summary: serde_json::Value,
        /// report.md's text (c50 against duration).
        report_md: String,
        /// Wall time (s).
        wall_s: f64,
        /// The sweep's folder.
        out: PathBuf,
    },
}

impl EvalOutcome {
    /// The figures `--json` writes (plain keys).
    pub fn summary_json(&self) -> serde_json::Value {
        match self {
            EvalOutcome::Shard {
                shard,
                waiting,
                instances,
                wall_s,
                threads,
                ..
            } => serde_json::json!({
                "shard": shard.to_string(),
                "complete": waiting.is_empty(),
                "waiting_cells": waiting,
                "instances": instances,
                "wall_seconds": wall_s,
                "threads": threads,
            }),
            EvalOutcome::Complete { summary, .. } | EvalOutcome::Sweep { summary, .. } => {
                summary.clone()
            }
        }
    }

    /// The readable summary `locoref eval` prints to stdout.
    pub fn text(&self) -> String {
        match self {
            EvalOutcome::Shard {
                shard,
                waiting,
                wall_s,
                cache,
                ..
            } => {
                if waiting.is_empty() {
                    format!(
                        "locoref eval --shard {shard}: every cell is done and merged in {} ({wall_s:.0} s); \
                         run `locoref eval` with the same arguments and no --shard to write the report\n",
                        cache.display()
                    )
                } else {
                    let mut s = format!(
                        "locoref eval --shard {shard}: did its share in {wall_s:.0} s; {} cell(s) wait for the \
                         other shards' shares (then run the shards again for the next step, or `locoref eval` \
                         without --shard):\n",
                        waiting.len()
                    );
                    for w in waiting {
                        s.push_str(&format!("  {w}\n"));
                    }
                    s
                }
            }
            EvalOutcome::Complete {
                report_md,
                grid_survival,
                wall_grid_s,
                out,
                ..
            } => format!(
                "{report_md}\ngrid survival {grid_survival:.2} %, wall {wall_grid_s:.0} s; results in {}\n",
                out.display()
            ),
            EvalOutcome::Sweep {
                report_md,
                wall_s,
                out,
                ..
            } => format!(
                "{report_md}\nduration sweep, wall {wall_s:.0} s; results in {}\n",
                out.display()
            ),
        }
    }
}

/// Runs the grid for each controller instance and writes results, report and figures; with
/// `durations`, one such evaluation per pulse duration and the sweep's summary.
pub fn run_eval(
    job: &EvalJob,
    on_event: &(dyn Fn(&EvalEvent) + Sync),
) -> Result<EvalOutcome, EvalError> {
    if let Some(rc) = &job.recovery {
        rc.validate()?;
    }
    let kind = direction_kind(job.disturbance);
    if let Some(d) = job.grid.directions.iter().find(|d| d.kind() != kind) {
        return Err(EvalError::setting(
            "directions",
            format!(
                "`{d}` is a {} direction, but the {:?} disturbance needs {} ones",
                match d.kind() {
                    DirectionKind::Linear => "push",
                    DirectionKind::Angular => "rotational-kick",
                },
                job.disturbance,
                match kind {
                    DirectionKind::Linear => "push",
                    DirectionKind::Angular => "rotational-kick",
                }
            ),
        ));
    }
    if job.durations.is_empty() {
        run_single(job, on_event)
    } else {
        run_duration_sweep(job, on_event)
    }
}

/// Runs one evaluation (no sweep).
fn run_single(
    job: &EvalJob,
    on_event: &(dyn Fn(&EvalEvent) + Sync),
) -> Result<EvalOutcome, EvalError> {
    let threads = job
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if threads == 0 {
        return Err(EvalError::setting("threads", "must be at least 1"));
    }
    let model = Go2Model::load_default().map_err(e2s)?;
    let built = build_instances(job, &model)?;
    let name = job.name.clone().unwrap_or_else(|| built[0].name.clone());
    io::create_dir_all(&job.out)?;
    let cache = job.out.join("cache");
    prepare_cache(job, &built, &cache, on_event)?;
    let t0 = Instant::now();
    let (instances, waiting) = run_instances(job, &built, &name, &cache, threads, on_event)?;
    if let Some(shard) = job.shard {
        return Ok(EvalOutcome::Shard {
            shard,
            waiting,
            instances: built.iter().map(|b| b.instance.clone()).collect(),
            wall_s: t0.elapsed().as_secs_f64(),
            threads,
            cache,
        });
    }
    let wall_grid = t0.elapsed().as_secs_f64();
    let set = ResultSet {
        controller: name.clone(),
        instances,
    };
    write_outputs(job, &built, set, wall_grid, threads)
}

/// Refuses a cache written for other instances, records this job's instances
/// (`eval-setup.json`) and imports the `--merge` folders' cells.
fn prepare_cache(
    job: &EvalJob,
    built: &[BuiltRunner],
    cache: &Path,
    on_event: &(dyn Fn(&EvalEvent) + Sync),
) -> Result<(), EvalError> {
    for b in built {
        check_fingerprint(cache, &b.instance, &b.fingerprint)?;
    }
    let setup = EvalSetup {
        format: "locoref-eval-setup-v1".into(),
        instances: built
            .iter()
            .map(|b| InstanceSetup {
                instance: b.instance.clone(),
                controller: b.controller.clone(),
                fingerprint: b.fingerprint.clone(),
                config: b.cfg.clone(),
            })
            .collect(),
    };
    write_json_atomic(
        &job.out.join(SETUP_FILE),
        &serde_json::to_value(&setup).map_err(e2s)?,
    )?;
    if !job.merge.is_empty() {
        let mut files = 0;
        for d in &job.merge {
            files += import_cache(d, cache, built)?;
        }
        on_event(&EvalEvent::Merged {
            files,
            folders: job.merge.len(),
            cache: cache.to_path_buf(),
        });
    }
    Ok(())
}

/// Each instance's grid (or shard of it) and, with several instances, the mean curve's
/// extension; the cells a shard run still waits for.
fn run_instances(
    job: &EvalJob,
    built: &[BuiltRunner],
    name: &str,
    cache: &Path,
    threads: usize,
    on_event: &(dyn Fn(&EvalEvent) + Sync),
) -> Result<(Vec<crate::InstanceResults>, Vec<String>), EvalError> {
    let grid = &job.grid;
    let mut instances = Vec::new();
    let mut waiting: Vec<String> = Vec::new();
    for b in built {
        on_event(&EvalEvent::InstanceStart {
            name: name.to_string(),
            instance: b.instance.clone(),
            shape: (
                grid.directions.len(),
                grid.magnitudes.len(),
                grid.episodes_per_cell,
                grid.include_undisturbed,
            ),
            threads,
            cache: cache.to_path_buf(),
        });
        let t_inst = Instant::now();
        let results = run_grid_shard(
            &b.runner,
            grid,
            &b.instance,
            job.seed,
            cache,
            threads,
            job.shard,
            |done, total| {
                on_event(&EvalEvent::Cells {
                    done,
                    total,
                    elapsed_s: t_inst.elapsed().as_secs_f64(),
                })
            },
        );
        on_event(&EvalEvent::InstanceEnd);
        match results {
            Ok(r) => instances.push(r),
            Err(EvalError::ShardPending { cells, .. }) => {
                waiting.extend(cells.into_iter().map(|c| format!("{}: {c}", b.instance)))
            }
            Err(e) => return Err(e),
        }
    }
    if waiting.is_empty() && instances.len() > 1 && grid.extension.is_some() {
        // the mean curve across instances extends until the mean itself crosses 50 %
        let runners: Vec<&EnvRunner> = built.iter().map(|b| &b.runner).collect();
        match crate::runner::extend_for_mean_curve_shard(
            &runners,
            &mut instances,
            grid,
            cache,
            threads,
            job.shard,
        ) {
            Ok(added) if added > 0 => on_event(&EvalEvent::MeanCurveExtended { cells: added }),
            Ok(_) => {}
            Err(EvalError::ShardPending { cells, .. }) => {
                waiting.extend(cells.into_iter().map(|c| format!("mean curve: {c}")))
            }
            Err(e) => return Err(e),
        }
    }
    Ok((instances, waiting))
}

/// Length of each undisturbed trajectory of the nominal characteristics (s; Sec. III-C).
pub const NOMINAL_DURATION_S: f64 = 20.0;

/// Writes results, nominal characteristics, report and figures of a finished grid.
fn write_outputs(
    job: &EvalJob,
    built: &[BuiltRunner],
    set: ResultSet,
    wall_grid: f64,
    threads: usize,
) -> Result<EvalOutcome, EvalError> {
    let out = &job.out;
    let name = set.controller.clone();
    report::save_result_set(&set, out)?;
    // Nominal characteristics: `job.nominal` undisturbed full trajectories per instance.
    let t1 = Instant::now();
    let mut nominal = Vec::new();
    for b in built {
        for mut r in b.runner.nominal(job.nominal, NOMINAL_DURATION_S, job.seed) {
            r.controller.clone_from(&name);
            nominal.push(r);
        }
    }
    let runner = &built[0].runner;
    report::write_nominal_json(&nominal, &out.join("nominal.json"))?;
    let wall_nominal = t1.elapsed().as_secs_f64();
    let mut md = report::markdown_report(&set)?;
    md.push_str(&format!(
        "\nDisturbance mode: {}.\n",
        match runner.config().env.disturbance.mode {
            DisturbanceMode::VelocityJump => "instantaneous velocity change (eq. 10)".to_string(),
            DisturbanceMode::ForcePulse => format!(
                "force pulse, constant for {} s with F·Δt = m·Δv",
                runner.config().env.disturbance.pulse_duration
            ),
            DisturbanceMode::AngularJump =>
                "instantaneous change of the body-frame angular velocity Δω_b (rad/s)".to_string(),
        }
    ));
    let p = runner.protocol();
    md.push_str(&format!(
        "\n## Nominal locomotion (undisturbed, {NOMINAL_DURATION_S} s, {} ± {} m/s command)\n\n",
        p.vx, p.vx_half_width
    ));
    md.push_str(&report::nominal_markdown(&nominal));
    md.push_str(&format!(
        "\nWall time: grid {wall_grid:.0} s, nominal {wall_nominal:.0} s on {threads} thread{}.\n",
        if threads == 1 { "" } else { "s" }
    ));
    io::atomic_write(&out.join("report.md"), md.as_bytes())?;
    let polar = has_polar(&set);
    let recovered = job.recovery.is_some();
    for ext in ["png", "svg"] {
        plots::plot_survival_curves(
            std::slice::from_ref(&set),
            &out.join(format!("survival.{ext}")),
        )?;
        if polar {
            plots::plot_c50_polar(
                std::slice::from_ref(&set),
                &out.join(format!("c50_polar.{ext}")),
            )?;
        }
        if recovered {
            plots::plot_recovery(
                std::slice::from_ref(&set),
                &out.join(format!("recovery.{ext}")),
            )?;
        }
        if !nominal.is_empty() {
            plots::plot_nominal(&nominal, &out.join(format!("nominal.{ext}")))?;
        }
    }
    let g = set.grid_score()?;
    let c50 = report::c50_json(&set.c50_by_direction()?);
    let summary = serde_json::json!({
        "controller": name,
        "instances": built.iter().map(|b| b.instance.clone()).collect::<Vec<_>>(),
        "grid_survival_percent": g.mean,
        "grid_survival_sd_percent": g.sd,
        "undisturbed_survival_percent": set.undisturbed_survival().map(|m| m.mean),
        "c50": c50,
        "wall_seconds_grid": wall_grid,
        "wall_seconds_nominal": wall_nominal,
        "threads": threads,
    });
    Ok(EvalOutcome::Complete {
        set,
        report_md: md,
        summary,
        grid_survival: g.mean,
        wall_grid_s: wall_grid,
        out: out.clone(),
    })
}
