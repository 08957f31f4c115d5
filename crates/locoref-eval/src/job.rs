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

fn e2s(e: impl fmt::Display) -> String {
    e.to_string()
}

/// Writes JSON atomically (pretty, with a final newline).
pub fn write_json_atomic(path: &Path, value: &serde_json::Value) -> Result<(), String> {
    let text = serde_json::to_string_pretty(value).map_err(e2s)? + "\n";
    io::atomic_write(path, text.as_bytes()).map_err(e2s)
}

/// The grid preset `name` (`paper` or `quick`), with `episodes` per cell if given and without
/// the c50 extension if `no_extension`.
pub fn grid_preset(
    name: &str,
    episodes: Option<u32>,
    no_extension: bool,
) -> Result<GridSpec, String> {
    let mut grid = match name {
        "paper" => GridSpec::paper(),
        "quick" => GridSpec::quick(),
        other => return Err(format!("--grid must be 'paper' or 'quick', got '{other}'")),
    };
    if let Some(n) = episodes {
        if n == 0 {
            return Err("--episodes must be at least 1".into());
        }
        grid.episodes_per_cell = n;
    }
    if no_extension {
        grid.extension = None;
    }
    Ok(grid)
}

/// The grid of `name` (`paper` or `quick`) for disturbance `mode` and the direction set
/// `directions` (`--directions`: `cardinal`, `horizontal:N` or `x,y,z;…`; `None`: cardinal):
/// the paper's magnitudes for a push or force pulse, [`GridSpec::angular`] /
/// [`GridSpec::angular_quick`] for a rotational kick.
pub fn grid_for(
    name: &str,
    episodes: Option<u32>,
    no_extension: bool,
    mode: DisturbanceMode,
    directions: Option<&str>,
) -> Result<GridSpec, String> {
    let mut grid = grid_preset(name, episodes, no_extension)?;
    if mode == DisturbanceMode::AngularJump {
        let mut angular = if name == "quick" {
            GridSpec::angular_quick()
        } else {
            GridSpec::angular()
        };
        angular.episodes_per_cell = grid.episodes_per_cell;
        if no_extension {
            angular.extension = None;
        }
        grid = angular;
    }
    if let Some(spec) = directions {
        grid.directions = crate::grid::parse_directions(spec, direction_kind(mode)).map_err(e2s)?;
    }
    Ok(grid)
}

/// What the disturbance vector of `mode` changes: linear velocity, or angular for a kick.
pub fn direction_kind(mode: DisturbanceMode) -> DirectionKind {
    match mode {
        DisturbanceMode::AngularJump => DirectionKind::Angular,
        DisturbanceMode::VelocityJump | DisturbanceMode::ForcePulse => DirectionKind::Linear,
    }
}

/// Folder of one pulse duration inside a duration sweep's output folder: `duration-0.200`.
pub fn duration_dir(duration: f64) -> String {
    format!("duration-{duration:.3}")
}

/// File of a duration sweep's summary inside its output folder.
pub const SWEEP_FILE: &str = "sweep.json";

/// Checks the pulse durations of a sweep: positive, finite, at least one tick apart.
pub fn check_durations(durations: &[f64]) -> Result<(), String> {
    for (i, &d) in durations.iter().enumerate() {
        if !(d.is_finite() && d > 0.0) {
            return Err(format!(
                "--durations: {d} is not a positive pulse duration in seconds"
            ));
        }
        if durations[..i]
            .iter()
            .any(|&o| duration_dir(o) == duration_dir(d))
        {
            return Err(format!("--durations: {d} s is listed twice"));
        }
    }
    Ok(())
}

/// The disturbance mode of a job with pulse `durations`: `mode` without a sweep; force pulses
/// for a sweep (from the default velocity jump or force pulse; a rotational kick is refused).
pub fn sweep_disturbance(
    mode: DisturbanceMode,
    durations: &[f64],
) -> Result<DisturbanceMode, String> {
    if durations.is_empty() {
        return Ok(mode);
    }
    check_durations(durations)?;
    match mode {
        DisturbanceMode::AngularJump => Err(
            "--durations sweeps force pulses: it cannot be combined with --disturbance angular-jump"
                .into(),
        ),
        DisturbanceMode::VelocityJump | DisturbanceMode::ForcePulse => {
            Ok(DisturbanceMode::ForcePulse)
        }
    }
}

/// File name of an instance's fingerprint in the cell cache: `<instance>.controller.txt`
/// (instance sanitised to `[A-Za-z0-9_-]`).
pub fn fingerprint_path(cache: &Path, instance: &str) -> PathBuf {
    let safe = locoref_io::sanitize_name(instance, &['-', '_']);
    cache.join(format!("{safe}.controller.txt"))
}

/// Refuses a cell cache written for another controller or configuration; records this one.
fn check_fingerprint(cache: &Path, instance: &str, fingerprint: &str) -> Result<(), String> {
    io::create_dir_all(cache).map_err(e2s)?;
    let path = fingerprint_path(cache, instance);
    match io::read_text(&path, "fingerprint file", locoref_io::MAX_TEXT_FILE_BYTES) {
        Ok(old) if old.trim() != fingerprint => Err(format!(
            "{} holds cells of another controller or configuration ({}; now {fingerprint}): \
             choose another --out or delete that cache",
            cache.display(),
            old.trim()
        )),
        Ok(_) => Ok(()),
        Err(_) => io::atomic_write(&path, format!("{fingerprint}\n").as_bytes()).map_err(e2s),
    }
}

/// File of a results folder that records how each instance was run (controller and the full
/// configuration), so `locoref replay --from-eval` can rerun any of its episodes.
pub const SETUP_FILE: &str = "eval-setup.json";

/// How one instance of a result set was run.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct InstanceSetup {
    /// Instance name.
    pub instance: String,
    /// The controller: backbone, mpc or policy:PATH (absolute where it could be resolved).
    pub controller: String,
    /// The cache fingerprint of controller and configuration.
    pub fingerprint: String,
    /// The configuration the runner was built with (before its evaluation variant).
    pub config: LocorefConfig,
}

/// The contents of [`SETUP_FILE`].
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct EvalSetup {
    /// Format tag, "locoref-eval-setup-v1".
    pub format: String,
    /// One entry per instance.
    pub instances: Vec<InstanceSetup>,
}

/// Reads `dir`'s [`SETUP_FILE`]; `None` when the folder has none (results of an older locoref).
pub fn read_setup(dir: &Path) -> Result<Option<EvalSetup>, String> {
    let path = dir.join(SETUP_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let text = io::read_text(&path, "eval setup", locoref_io::MAX_JSON_FILE_BYTES)?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| format!("{} is not a locoref eval setup: {e}", path.display()))
}

/// A controller instance ready to evaluate.
pub struct BuiltRunner {
    /// The runner.
    pub runner: EnvRunner,
    /// Result-set name of its kind (backbone, mpc_wbic, policy).
    pub name: String,
    /// Instance name.
    pub instance: String,
    /// Cache fingerprint of controller and configuration.
    pub fingerprint: String,
    /// The configuration given to the runner (before its evaluation variant).
    pub cfg: LocorefConfig,
    /// The controller as `--controller` spells it.
    pub controller: String,
}

/// The configuration an instance is evaluated with: `cfg` (or `stored`, a policy's training
/// configuration, or the defaults), then the `sets` overrides, then the disturbance mode if
/// given.
fn instance_config(
    cfg: Option<&LocorefConfig>,
    stored: Option<LocorefConfig>,
    sets: &[String],
    mode: Option<DisturbanceMode>,
) -> Result<LocorefConfig, String> {
    let mut c = match cfg {
        Some(c) => c.clone(),
        None => stored.unwrap_or_default(),
    }
    .with_overrides(sets)?;
    if let Some(m) = mode {
        c.env.disturbance.mode = m;
    }
    Ok(c)
}

/// Builds the runner of one controller: `cfg` or, for a policy without it, the training
/// configuration stored in the checkpoint, with the `sets` overrides and the disturbance
/// `mode` (`None`: the configuration's). `controller` must be a fixed controller,
/// `policy:PATH` or `proposed[:s<seed>]` (a shipped policy, whose set is named `proposed`).
pub fn build_runner(
    controller: &ControllerRef,
    cfg: Option<&LocorefConfig>,
    sets: &[String],
    mode: Option<DisturbanceMode>,
    instance: Option<&str>,
    model: &Go2Model,
) -> Result<BuiltRunner, String> {
    if let Some(kind) = controller.fixed() {
        let cfg = instance_config(cfg, None, sets, mode)?;
        let name = kind.name().to_string();
        let fingerprint = format!(
            "{name} config {:016x}",
            locoref_io::fnv1a64(toml::to_string(&cfg).map_err(e2s)?.as_bytes())
        );
        return Ok(BuiltRunner {
            runner: EnvRunner::new(model, &cfg, kind),
            instance: instance.map_or_else(|| name.clone(), str::to_string),
            name,
            fingerprint,
            cfg,
            controller: controller.to_string(),
        });
    }
    let path = controller
        .policy_path()?
        .expect("a non-fixed controller has a policy file");
    let bytes = locoref_rl::checkpoint::read_checkpoint_bytes(&path).map_err(e2s)?;
    let ck = Checkpoint::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    let policy = Policy::from_checkpoint(&ck, 1).map_err(|e| format!("{}: {e}", path.display()))?;
    // the training configuration (ablation masks included) unless a configuration is given
    let stored = match (cfg, ck.metadata.get("config")) {
        (None, Some(v)) => Some(serde_json::from_value::<LocorefConfig>(v.clone()).map_err(
            |e| {
                format!(
                    "{}: the stored training config does not load: {e}",
                    path.display()
                )
            },
        )?),
        _ => None,
    };
    let cfg = instance_config(cfg, stored, sets, mode)?;
    let driver = locoref_env::env::policy_driver(cfg.env.driver);
    ck.expect_dims(
        locoref_env::env::obs_dim(driver),
        locoref_env::env::action_dim(driver),
    )
    .map_err(|e| format!("{} (env.driver {driver:?}): {e}", path.display()))?;
    let seed = ck.metadata.get("seed").and_then(|v| v.as_u64());
    let instance = instance.map_or_else(
        || match seed {
            Some(s) => format!("seed{s}"),
            None => "policy".into(),
        },
        str::to_string,
    );
    let fingerprint = format!(
        "policy {:016x} config {:016x}",
        locoref_io::fnv1a64(&bytes),
        locoref_io::fnv1a64(toml::to_string(&cfg).map_err(e2s)?.as_bytes())
    );
    let abs = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
    Ok(BuiltRunner {
        runner: EnvRunner::with_policy(model, &cfg, policy),
        name: match controller {
            ControllerRef::Proposed(_) => "proposed".to_string(),
            _ => ControllerKind::Policy.name().to_string(),
        },
        instance,
        fingerprint,
        cfg,
        controller: format!("policy:{}", abs.display()),
    })
}

/// Copies the cell caches and shard shares of `instances` from another eval folder (or cache
/// folder) `from` into `cache`, refusing a folder made by another controller or configuration
/// and a cell that differs from the one already here. Returns the number of files copied.
fn import_cache(from: &Path, cache: &Path, instances: &[BuiltRunner]) -> Result<usize, String> {
    let src = if from.join("cache").is_dir() {
        from.join("cache")
    } else {
        from.to_path_buf()
    };
    if !src.is_dir() {
        return Err(format!(
            "--merge {}: not an eval folder or cache folder",
            from.display()
        ));
    }
    if std::fs::canonicalize(&src).ok() == std::fs::canonicalize(cache).ok() {
        return Ok(0);
    }
    let mut copied = 0;
    let mut matched = false;
    for b in instances {
        let fp = fingerprint_path(&src, &b.instance);
        match std::fs::read_to_string(&fp) {
            Ok(old) if old.trim() != b.fingerprint => {
                return Err(format!(
                    "--merge {}: instance `{}` was run with another controller or configuration ({}; here {})",
                    from.display(),
                    b.instance,
                    old.trim(),
                    b.fingerprint
                ))
            }
            Ok(_) => matched = true,
            Err(_) => continue,
        }
        let cell_prefix = crate::runner::cache_path(
            Path::new(""),
            &b.instance,
            &crate::CellSpec {
                direction: None,
                magnitude: 0.0,
            },
        )
        .to_string_lossy()
        .trim_end_matches("undisturbed.json")
        .to_string();
        for sub in [None, Some(crate::runner::SHARDS_DIR)] {
            let (sdir, ddir) = match sub {
                None => (src.clone(), cache.to_path_buf()),
                Some(d) => (src.join(d), cache.join(d)),
            };
            copied += import_files(from, &sdir, &ddir, &cell_prefix)?;
        }
    }
    if !matched {
        return Err(format!(
            "--merge {}: holds no cells of instance(s) {}",
            from.display(),
            instances
                .iter()
                .map(|b| format!("`{}`", b.instance))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(copied)
}

/// Copies the `prefix*.json` files of `sdir` that `ddir` lacks; a file present in both must
/// be identical. Returns the number copied.
fn import_files(from: &Path, sdir: &Path, ddir: &Path, prefix: &str) -> Result<usize, String> {
    let Ok(rd) = std::fs::read_dir(sdir) else {
        return Ok(0);
    };
    let mut names: Vec<String> = rd
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(prefix) && n.ends_with(".json"))
        .collect();
    names.sort();
    io::create_dir_all(ddir).map_err(e2s)?;
    let mut copied = 0;
    for n in names {
        let bytes = std::fs::read(sdir.join(&n))
            .map_err(|e| format!("cannot read {}: {e}", sdir.join(&n).display()))?;
        let dst = ddir.join(&n);
        match std::fs::read(&dst) {
            Ok(here) if here == bytes => {}
            Ok(_) => {
                return Err(format!(
                "--merge {}: {} differs from {} (the same cell and seeds gave different episodes: \
                     were they run with different locoref builds?)",
                from.display(),
                sdir.join(&n).display(),
                dst.display()
            ))
            }
            Err(_) => {
                io::atomic_write(&dst, &bytes).map_err(e2s)?;
                copied += 1;
            }
        }
    }
    Ok(copied)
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
) -> Result<EvalOutcome, String> {
    if let Some(rc) = &job.recovery {
        rc.validate()?;
    }
    let kind = direction_kind(job.disturbance);
    if let Some(d) = job.grid.directions.iter().find(|d| d.kind() != kind) {
        return Err(format!(
            "--directions: `{d}` is a {} direction, but --disturbance {:?} needs {} ones",
            match d.kind() {
                DirectionKind::Linear => "push",
                DirectionKind::Angular => "rotational-kick",
            },
            job.disturbance,
            match kind {
                DirectionKind::Linear => "push",
                DirectionKind::Angular => "rotational-kick",
            }
        ));
    }
    if job.durations.is_empty() {
        run_single(job, on_event)
    } else {
        run_duration_sweep(job, on_event)
    }
}

/// One evaluation per pulse duration (each a complete eval folder, sharded, cached and
/// resumable like any), then `sweep.json`, `report.md` and the c50-against-duration figure.
fn run_duration_sweep(
    job: &EvalJob,
    on_event: &(dyn Fn(&EvalEvent) + Sync),
) -> Result<EvalOutcome, String> {
    check_durations(&job.durations)?;
    if job.disturbance == DisturbanceMode::AngularJump {
        return Err("--durations sweeps force pulses; it cannot be combined with --disturbance angular-jump".into());
    }
    let t0 = Instant::now();
    let mut done = Vec::new();
    let mut waiting = Vec::new();
    let mut instances = Vec::new();
    let mut threads = 1;
    for &d in &job.durations {
        let sub_dir = job.out.join(duration_dir(d));
        let mut sub = job.clone();
        sub.durations.clear();
        sub.disturbance = DisturbanceMode::ForcePulse;
        sub.sets.push(format!("env.disturbance.pulse_duration={d}"));
        sub.merge = job
            .merge
            .iter()
            .map(|m| m.join(duration_dir(d)))
            .filter(|m| m.is_dir())
            .collect();
        sub.out = sub_dir;
        match run_single(&sub, on_event)? {
            EvalOutcome::Shard {
                waiting: w,
                instances: i,
                threads: t,
                ..
            } => {
                waiting.extend(w.into_iter().map(|c| format!("{}: {c}", duration_dir(d))));
                instances = i;
                threads = t;
            }
            EvalOutcome::Complete { set, .. } => done.push((d, set)),
            EvalOutcome::Sweep { .. } => unreachable!("a single duration is no sweep"),
        }
    }
    if let Some(shard) = job.shard {
        return Ok(EvalOutcome::Shard {
            shard,
            waiting,
            instances,
            wall_s: t0.elapsed().as_secs_f64(),
            threads,
            cache: job.out.clone(),
        });
    }
    write_sweep_outputs(&job.out, done, t0.elapsed().as_secs_f64())
}

/// One point of a duration sweep as `sweep.json` records it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SweepPoint {
    /// Pulse duration (s).
    pub duration: f64,
    /// Its eval folder, relative to the sweep's folder.
    pub dir: String,
    /// Grid survival (%), mean across instances.
    pub grid_survival_percent: f64,
    /// c50 of each direction (matched Δv, m/s).
    pub c50: Vec<crate::stats::DirectionC50>,
}

/// The contents of a duration sweep's `sweep.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SweepSummary {
    /// Format tag, "locoref-duration-sweep-v1".
    pub format: String,
    /// Result-set name.
    pub controller: String,
    /// One entry per duration, ascending.
    pub points: Vec<SweepPoint>,
}

/// Reads a duration sweep folder: its summary and each duration's result set.
pub fn read_sweep(dir: &Path) -> Result<(SweepSummary, Vec<(f64, ResultSet)>), String> {
    let path = dir.join(SWEEP_FILE);
    let text = io::read_text(
        &path,
        "duration sweep summary",
        locoref_io::MAX_JSON_FILE_BYTES,
    )?;
    let summary: SweepSummary = serde_json::from_str(&text)
        .map_err(|e| format!("{} is not a duration sweep: {e}", path.display()))?;
    let sets = summary
        .points
        .iter()
        .map(|p| {
            Ok((
                p.duration,
                report::load_result_set(&dir.join(&p.dir)).map_err(e2s)?,
            ))
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok((summary, sets))
}

/// The c50-against-duration table of sweeps (Markdown).
fn sweep_markdown(sweeps: &[(String, Vec<(f64, ResultSet)>)]) -> Result<String, String> {
    let mut md = String::from(
        "# Push-duration sweep\n\nImpulse-matched force pulses (F·Δt = m·Δv, constant world-frame force on the base for Δt, a whole number of 2 ms ticks), the paper's onset rule, survival window and statistics; c50 in m/s of the matched velocity change (\"> x\" = censored at the largest tested magnitude).\n\n",
    );
    let mut dirs: Vec<crate::Direction> = Vec::new();
    for (_, pts) in sweeps {
        for (_, s) in pts {
            for d in s.directions() {
                if !dirs.contains(&d) {
                    dirs.push(d);
                }
            }
        }
    }
    md.push_str("| Controller | Δt (s) | Grid survival (%) |");
    for d in &dirs {
        md.push_str(&format!(" c50 {} |", d.short_label()));
    }
    md.push_str("\n|---|---:|---:|");
    for _ in &dirs {
        md.push_str("---:|");
    }
    md.push('\n');
    for (name, pts) in sweeps {
        for (dur, set) in pts {
            md.push_str(&format!(
                "| {} | {dur} | {} |",
                report::md_text(name),
                set.grid_score().map_err(e2s)?.format(2)
            ));
            for &d in &dirs {
                let c = set.c50(d).map_err(e2s)?;
                md.push_str(&format!(
                    " {} |",
                    c.map_or("–".to_string(), |c| report::format_c50(&c))
                ));
            }
            md.push('\n');
        }
    }
    Ok(md)
}

fn write_sweep_outputs(
    out: &Path,
    done: Vec<(f64, ResultSet)>,
    wall_s: f64,
) -> Result<EvalOutcome, String> {
    let controller = done
        .first()
        .map(|(_, s)| s.controller.clone())
        .unwrap_or_default();
    let mut points = Vec::new();
    let mut sorted = done;
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (d, set) in &sorted {
        points.push(SweepPoint {
            duration: *d,
            dir: duration_dir(*d),
            grid_survival_percent: set.grid_score().map_err(e2s)?.mean,
            c50: set.c50_by_direction().map_err(e2s)?,
        });
    }
    let summary = SweepSummary {
        format: "locoref-duration-sweep-v1".into(),
        controller: controller.clone(),
        points,
    };
    let value = serde_json::to_value(&summary).map_err(e2s)?;
    write_json_atomic(&out.join(SWEEP_FILE), &value)?;
    let sweeps = vec![(controller.clone(), sorted)];
    let md = sweep_markdown(&sweeps)?;
    io::atomic_write(&out.join(report::REPORT_FILE), md.as_bytes()).map_err(e2s)?;
    let fig: Vec<plots::DurationSweep> = sweeps
        .into_iter()
        .map(|(name, points)| plots::DurationSweep { name, points })
        .collect();
    for ext in ["png", "svg"] {
        plots::plot_c50_durations(&fig, &out.join(format!("c50_duration.{ext}"))).map_err(e2s)?;
    }
    Ok(EvalOutcome::Sweep {
        summary: value,
        report_md: md,
        wall_s,
        out: out.to_path_buf(),
    })
}

/// Runs one evaluation (no sweep).
fn run_single(
    job: &EvalJob,
    on_event: &(dyn Fn(&EvalEvent) + Sync),
) -> Result<EvalOutcome, String> {
    let threads = job
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if threads == 0 {
        return Err("--threads must be at least 1".into());
    }
    let model = Go2Model::load_default().map_err(e2s)?;
    let built = build_instances(job, &model)?;
    let name = job.name.clone().unwrap_or_else(|| built[0].name.clone());
    io::create_dir_all(&job.out).map_err(e2s)?;
    let cache = job.out.join("cache");
    for b in &built {
        check_fingerprint(&cache, &b.instance, &b.fingerprint)?;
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
            files += import_cache(d, &cache, &built)?;
        }
        on_event(&EvalEvent::Merged {
            files,
            folders: job.merge.len(),
            cache: cache.clone(),
        });
    }
    let t0 = Instant::now();
    let grid = &job.grid;
    let mut instances = Vec::new();
    let mut waiting: Vec<String> = Vec::new();
    for b in &built {
        on_event(&EvalEvent::InstanceStart {
            name: name.clone(),
            instance: b.instance.clone(),
            shape: (
                grid.directions.len(),
                grid.magnitudes.len(),
                grid.episodes_per_cell,
                grid.include_undisturbed,
            ),
            threads,
            cache: cache.clone(),
        });
        let t_inst = Instant::now();
        let results = run_grid_shard(
            &b.runner,
            grid,
            &b.instance,
            job.seed,
            &cache,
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
            Err(e) => return Err(e2s(e)),
        }
    }
    if waiting.is_empty() && instances.len() > 1 && grid.extension.is_some() {
        // the mean curve across instances extends until the mean itself crosses 50 %
        let runners: Vec<&EnvRunner> = built.iter().map(|b| &b.runner).collect();
        match crate::runner::extend_for_mean_curve_shard(
            &runners,
            &mut instances,
            grid,
            &cache,
            threads,
            job.shard,
        ) {
            Ok(added) if added > 0 => on_event(&EvalEvent::MeanCurveExtended { cells: added }),
            Ok(_) => {}
            Err(EvalError::ShardPending { cells, .. }) => {
                waiting.extend(cells.into_iter().map(|c| format!("mean curve: {c}")))
            }
            Err(e) => return Err(e2s(e)),
        }
    }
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

/// The controller instances of `job`, checked: several controllers must all be policies
/// with distinct instance names.
fn build_instances(job: &EvalJob, model: &Go2Model) -> Result<Vec<BuiltRunner>, String> {
    if job.controllers.is_empty() {
        return Err("--controller is required".into());
    }
    if job.controllers.len() > 1 {
        if job.controllers.iter().any(|c| c.fixed().is_some()) {
            return Err(
                "several --controller values are instances of one set: all must be policies \
                 (policy:PATH or proposed:s<seed>)"
                    .into(),
            );
        }
        if job.instance.is_some() {
            return Err("--instance names a single controller; with several policies the instances are named by their training seeds".into());
        }
    }
    let mut built = Vec::new();
    for c in &job.controllers {
        let mut b = build_runner(
            c,
            job.config.as_ref(),
            &job.sets,
            Some(job.disturbance),
            job.instance.as_deref(),
            model,
        )?;
        if let Some(rc) = job.recovery {
            // cells with recovery records are another product than survival alone
            b.fingerprint = format!(
                "{} recovery {:016x}",
                b.fingerprint,
                locoref_io::fnv1a64(toml::to_string(&rc).map_err(e2s)?.as_bytes())
            );
            b.runner = b.runner.with_recovery(Some(rc));
        }
        built.push(b);
    }
    let mut names: Vec<&str> = built.iter().map(|b| b.instance.as_str()).collect();
    names.sort_unstable();
    if names.windows(2).any(|w| w[0] == w[1]) {
        return Err(format!(
            "instance names must differ (policies with the same training seed?): {names:?}"
        ));
    }
    Ok(built)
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
) -> Result<EvalOutcome, String> {
    let out = &job.out;
    let name = set.controller.clone();
    report::save_result_set(&set, out).map_err(e2s)?;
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
    report::write_nominal_json(&nominal, &out.join("nominal.json")).map_err(e2s)?;
    let wall_nominal = t1.elapsed().as_secs_f64();
    let mut md = report::markdown_report(&set).map_err(e2s)?;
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
    io::atomic_write(&out.join("report.md"), md.as_bytes()).map_err(e2s)?;
    let polar = has_polar(&set);
    let recovered = job.recovery.is_some();
    for ext in ["png", "svg"] {
        plots::plot_survival_curves(
            std::slice::from_ref(&set),
            &out.join(format!("survival.{ext}")),
        )
        .map_err(e2s)?;
        if polar {
            plots::plot_c50_polar(
                std::slice::from_ref(&set),
                &out.join(format!("c50_polar.{ext}")),
            )
            .map_err(e2s)?;
        }
        if recovered {
            plots::plot_recovery(
                std::slice::from_ref(&set),
                &out.join(format!("recovery.{ext}")),
            )
            .map_err(e2s)?;
        }
        if !nominal.is_empty() {
            plots::plot_nominal(&nominal, &out.join(format!("nominal.{ext}"))).map_err(e2s)?;
        }
    }
    let g = set.grid_score().map_err(e2s)?;
    let c50 = report::c50_json(&set.c50_by_direction().map_err(e2s)?);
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

/// The side-by-side comparison of result folders (or results.json files) as Markdown and as
/// JSON with plain keys ([`report::compare_json`]; duration sweeps: their sweep.json
/// contents); with `out`, also written there as comparison.md and comparison.json with the
/// survival and c50-delta figures.
pub fn compare_results(
    paths: &[PathBuf],
    out: Option<&Path>,
) -> Result<(String, serde_json::Value), String> {
    let sweeps = paths.iter().filter(|p| p.join(SWEEP_FILE).exists()).count();
    if sweeps > 0 {
        if sweeps != paths.len() {
            return Err(
                "locoref report: duration-sweep folders (with sweep.json) are compared only with each other"
                    .into(),
            );
        }
        return compare_sweeps(paths, out);
    }
    let sets: Vec<ResultSet> = paths
        .iter()
        .map(|p| report::load_result_set(p).map_err(e2s))
        .collect::<Result<_, _>>()?;
    let mut md = report::compare(&sets).map_err(e2s)?;
    let mut json = report::compare_json(&sets).map_err(e2s)?;
    // the sets' undisturbed trials (nominal.json, where the evaluation ran any): the speed a
    // controller tracks, beside how often it survives
    let mut nominal = Vec::new();
    for p in paths {
        let f = p.join(report::NOMINAL_FILE);
        if f.exists() {
            nominal.extend(report::read_nominal_json(&f).map_err(e2s)?);
        }
    }
    if !nominal.is_empty() {
        md.push_str("\n## Undisturbed trials (nominal.json)\n\n");
        md.push_str(&report::nominal_markdown(&nominal));
        if let Some(obj) = json.as_object_mut() {
            obj.insert(
                "nominal".into(),
                serde_json::to_value(crate::stats::nominal_means(&nominal))
                    .map_err(|e| e.to_string())?,
            );
        }
    }
    if let Some(dir) = out {
        write_comparison(dir, &md, &json)?;
        for ext in ["png", "svg"] {
            plots::plot_survival_curves(&sets, &dir.join(format!("survival.{ext}")))
                .map_err(e2s)?;
            if sets.len() > 1 {
                plots::plot_c50_deltas(&sets[0], &sets[1..], &dir.join(format!("c50_delta.{ext}")))
                    .map_err(e2s)?;
            }
            if sets.iter().all(has_polar) {
                plots::plot_c50_polar(&sets, &dir.join(format!("c50_polar.{ext}"))).map_err(e2s)?;
            }
            if sets.iter().any(has_recovery) {
                plots::plot_recovery(&sets, &dir.join(format!("recovery.{ext}"))).map_err(e2s)?;
            }
        }
    }
    Ok((md, json))
}

/// Writes comparison.md and comparison.json into `dir` (atomically).
fn write_comparison(dir: &Path, md: &str, json: &serde_json::Value) -> Result<(), String> {
    io::create_dir_all(dir).map_err(e2s)?;
    io::atomic_write(&dir.join("comparison.md"), md.as_bytes()).map_err(e2s)?;
    let mut text = serde_json::to_string_pretty(json).map_err(|e| e.to_string())?;
    text.push('\n');
    io::atomic_write(&dir.join("comparison.json"), text.as_bytes()).map_err(e2s)
}

/// Whether a set's directions call for the polar c50 figure: three or more horizontal pushes,
/// not only the paper's six.
fn has_polar(set: &ResultSet) -> bool {
    let dirs = set.directions();
    dirs.iter().filter(|d| d.heading_deg().is_some()).count() >= 3
        && dirs.iter().any(|d| !d.is_paper())
}

/// Whether a set measured recovery in some cell.
fn has_recovery(set: &ResultSet) -> bool {
    set.instances
        .iter()
        .flat_map(|i| i.cells.iter().chain(&i.undisturbed))
        .any(|c| c.recovery.is_some())
}

/// Duration sweeps side by side: c50 against duration per direction (comparison.md) and
/// one line per sweep in c50_duration.{png,svg}.
fn compare_sweeps(
    paths: &[PathBuf],
    out: Option<&Path>,
) -> Result<(String, serde_json::Value), String> {
    let mut sweeps = Vec::new();
    let mut summaries = Vec::new();
    for p in paths {
        let (summary, sets) = read_sweep(p)?;
        sweeps.push((summary.controller.clone(), sets));
        summaries.push(summary);
    }
    let md = sweep_markdown(&sweeps)?;
    let json = serde_json::json!({ "sweeps": summaries });
    if let Some(dir) = out {
        write_comparison(dir, &md, &json)?;
        let fig: Vec<plots::DurationSweep> = sweeps
            .into_iter()
            .map(|(name, points)| plots::DurationSweep { name, points })
            .collect();
        for ext in ["png", "svg"] {
            plots::plot_c50_durations(&fig, &dir.join(format!("c50_duration.{ext}")))
                .map_err(e2s)?;
        }
    }
    Ok((md, json))
}
