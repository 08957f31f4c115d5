//! `locoref replay`: runs one episode (or reruns an evaluation episode exactly) with a recorder
//! attached and writes a self-contained HTML replay, optionally the data as JSON/CSV.

pub mod event;
pub mod export;
#[cfg(feature = "go2")]
pub mod go2log;
pub mod record;
#[cfg(test)]
mod tests;

use crate::episode::{self, Driven, EpisodeOptions};
pub use event::{ReplayEvent, ReplayObserver};
use locoref_env::action::ACTION_DIM;
use locoref_env::config::DisturbanceMode;
use locoref_env::episode::{run_episode_observed, EpisodeResult, EpisodeSpec};
use locoref_eval::controller::ControllerRef;
use locoref_eval::env_runner::ControllerKind;
use locoref_eval::env_runner::{self, EnvRunner};
use locoref_eval::grid::{episode_seed, CellSpec, Direction};
use locoref_eval::job::{self as evaljob, BuiltRunner};
use locoref_eval::runner::{CellResult, EpisodeOutcome, EpisodeRecord, InstanceResults};
use locoref_eval::EvalError;
use locoref_model::Go2Model;
use locoref_rl::LocorefConfig;
use record::{base_meta, fall_criterion, EvalSource, FallInfo, PushInfo, Recorder, Recording};
use std::cell::RefCell;
use std::path::{Path, PathBuf};

/// Arguments of `locoref replay`.
pub struct ReplayArgs {
    /// The episode options shared with `locoref run`.
    pub run: EpisodeOptions,
    /// `--from-eval`: a results folder.
    pub from_eval: Option<PathBuf>,
    /// `--cell`.
    pub cell: Option<String>,
    /// `--episode`.
    pub episode: Option<u32>,
    /// `--instance`.
    pub instance: Option<String>,
    /// `--failures K`.
    pub failures: Option<u32>,
    /// `--out`.
    pub out: Option<PathBuf>,
    /// `--trajectory`.
    pub trajectory: Option<PathBuf>,
    /// `--json`.
    pub json: Option<PathBuf>,
    /// `--go2-log`: a `locoref go2` log to replay instead of simulating.
    pub go2_log: Option<PathBuf>,
}

/// A lower layer's error that has no variant of its own, as its words.
fn e2s(e: impl std::fmt::Display) -> EvalError {
    EvalError::Other(e.to_string())
}

/// Runs `replay`, reporting what it did to `on_event`.
pub fn replay(a: ReplayArgs, on_event: ReplayObserver<'_>) -> Result<(), EvalError> {
    if let Some(t) = &a.trajectory {
        trajectory_kind(t)?;
    }
    if let Some(log) = a.go2_log.clone() {
        return replay_go2(&a, &log, on_event);
    }
    match a.from_eval.clone() {
        None => replay_run(&a, on_event),
        Some(dir) => replay_eval(&a, &dir, on_event),
    }
}

/// Kind of a `--trajectory` file from its extension.
fn trajectory_kind(path: &Path) -> Result<&'static str, EvalError> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("json") => Ok("json"),
        Some("csv") => Ok("csv"),
        _ => Err(EvalError::setting(
            "trajectory",
            format!("{}: the file must end in .json or .csv", path.display()),
        )),
    }
}

/// The disturbance mode's name as the configuration spells it.
fn mode_name(m: DisturbanceMode) -> &'static str {
    match m {
        DisturbanceMode::VelocityJump => "velocity_jump",
        DisturbanceMode::ForcePulse => "force_pulse",
        DisturbanceMode::AngularJump => "angular_jump",
    }
}

/// Records one `run`-style episode: the backbone/MPC loop, or a policy through the
/// environment. Returns the recording and the episode's result, which is the result `run` gives
/// (the recorder only reads the simulation).
pub fn record_run(
    model: &Go2Model,
    d: &mut Driven,
    spec: &EpisodeSpec,
) -> (Recording, EpisodeResult) {
    // the 25 channels of the structured action are recorded (not a joint-space policy's)
    let structured =
        d.policy.is_some() && locoref_env::env::action_dim(d.cfg.env.driver) == ACTION_DIM;
    let ablations = structured.then(|| d.cfg.env.ablations.clone());
    let mut recorder = Recorder::new(model, ablations);
    let last = RefCell::new(Vec::<f32>::new());
    let r = match &mut d.policy {
        None => run_episode_observed(model, &d.cfg, spec, |p, t| recorder.observe(p, None, t)),
        Some(p) => locoref_env::env::run_supervised_episode(
            model,
            &d.cfg,
            spec,
            &mut |o, a| {
                p.act(o, a);
                let mut l = last.borrow_mut();
                l.clear();
                l.extend_from_slice(a);
            },
            |plant, t| recorder.observe(plant, Some(&last.borrow()), t),
        ),
    };
    let mut meta = base_meta(model, &d.cfg);
    meta.controller = d.name.clone();
    meta.policy = structured;
    meta.command = [spec.command.vx, spec.command.vy, spec.command.yaw_rate];
    meta.seed = spec.seed;
    meta.survived = r.survived;
    // the backbone loop applies the push as a velocity jump; the environment as configured
    let (mode, pulse) = match (&d.policy, d.cfg.env.disturbance.mode) {
        (Some(_), DisturbanceMode::ForcePulse) => {
            ("force_pulse", d.cfg.env.disturbance.pulse_duration)
        }
        _ => ("velocity_jump", 0.0),
    };
    if let (Some(t), Some(dist)) = (r.disturbance_time, spec.disturbance) {
        let dv_b = [dist.dv_b.x, dist.dv_b.y, dist.dv_b.z];
        meta.push = Some(PushInfo {
            time: t,
            dv_b,
            dv_w: recorder.dv_w(t, dv_b),
            mode: mode.into(),
            pulse_duration: pulse,
        });
    }
    if let Some(reason) = r.fall_reason {
        let reason = serde_json::to_value(reason)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        meta.fall = Some(FallInfo {
            time: r.time,
            tick_time: 0.0,
            criterion: fall_criterion(&reason, &d.cfg),
            reason,
        });
    }
    meta.title = format!(
        "locoref replay: {}, vx {:.2} m/s{}, seed {}",
        d.name,
        spec.command.vx,
        match &meta.push {
            Some(p) => format!(
                ", push ({:.2}, {:.2}, {:.2}) m/s at {:.2} s",
                p.dv_b[0], p.dv_b[1], p.dv_b[2], p.time
            ),
            None => String::new(),
        },
        spec.seed
    );
    (recorder.finish(meta), r)
}

/// The eval-cell result an episode belongs to and the cell.
struct EvalEpisode {
    cell: CellSpec,
    record: EpisodeRecord,
}

/// Records evaluation episode `ep` of `instance` with `runner` (the runner of that instance).
pub fn record_eval(
    model: &Go2Model,
    runner: &EnvRunner,
    controller_name: &str,
    results: &Path,
    instance: &InstanceResults,
    cell: &CellSpec,
    ep: &EpisodeRecord,
) -> (Recording, EpisodeOutcome) {
    let cfg = runner.config();
    let policy = runner.controller() == env_runner::ControllerKind::Policy
        && locoref_env::env::action_dim(cfg.env.driver) == ACTION_DIM;
    let mut recorder = Recorder::new(model, policy.then(|| cfg.env.ablations.clone()));
    let run = runner.run_observed(cell, ep.seed, |p, a, t| {
        recorder.observe(p, policy.then_some(a), t)
    });
    let mut meta = base_meta(model, cfg);
    meta.controller = controller_name.to_string();
    meta.policy = policy;
    meta.command = [run.command.vx, run.command.vy, run.command.yaw_rate];
    meta.seed = ep.seed;
    meta.survived = run.outcome.survived;
    if let (Some(t), Some(_)) = (run.onset, cell.direction) {
        let dv_b = cell.dv_b();
        let d = &cfg.env.disturbance;
        meta.push = Some(PushInfo {
            time: t,
            dv_b,
            dv_w: recorder.dv_w(t, dv_b),
            mode: mode_name(d.mode).into(),
            pulse_duration: match d.mode {
                DisturbanceMode::VelocityJump | DisturbanceMode::AngularJump => 0.0,
                DisturbanceMode::ForcePulse => d.pulse_duration,
            },
        });
    }
    if !run.outcome.survived {
        let reason = run.outcome.fall_reason.clone().unwrap_or_default();
        meta.fall = Some(FallInfo {
            time: run.outcome.fall_time.unwrap_or(0.0),
            tick_time: 0.0,
            criterion: fall_criterion(&reason, cfg),
            reason,
        });
    }
    meta.eval = Some(EvalSource {
        results: results.display().to_string(),
        instance: instance.instance.clone(),
        cell: cell.label(),
        episode: ep.index,
        cached_survived: ep.survived,
        cached_fall_reason: ep.fall_reason.clone(),
        cached_fall_time: ep.fall_time,
    });
    meta.title = format!(
        "locoref replay: {controller_name} ({}), {}, episode {}",
        instance.instance,
        cell.label(),
        ep.index
    );
    (recorder.finish(meta), run.outcome)
}

/// Writes the HTML replay (and the trajectory, if asked) atomically; returns the HTML's size.
fn write_outputs(
    rec: &Recording,
    html: &Path,
    trajectory: Option<&Path>,
) -> Result<usize, EvalError> {
    let page = export::html(rec)?;
    if let Some(dir) = html.parent().filter(|d| !d.as_os_str().is_empty()) {
        locoref_eval::io::create_dir_all(dir).map_err(e2s)?;
    }
    locoref_eval::io::atomic_write(html, page.as_bytes()).map_err(e2s)?;
    if let Some(t) = trajectory {
        let text = match trajectory_kind(t)? {
            "json" => export::trajectory_json(rec)?,
            _ => export::trajectory_csv(rec),
        };
        locoref_eval::io::atomic_write(t, text.as_bytes()).map_err(e2s)?;
    }
    Ok(page.len())
}

/// `replay` of a `run`-style episode.
fn replay_run(a: &ReplayArgs, on_event: ReplayObserver<'_>) -> Result<(), EvalError> {
    let spec = a.run.spec()?;
    if a.failures.is_some() || a.cell.is_some() || a.episode.is_some() {
        return Err(EvalError::setting(
            "from_eval",
            "a cell, an episode or failures are picked from an eval folder: name it (RESULTS_DIR)",
        ));
    }
    let mut driven = episode::resolve(&a.run.controller(), a.run.config.as_deref(), &a.run.sets)?;
    let model = Go2Model::load_default().map_err(e2s)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("replay.html"));
    let (rec, r) = record_run(&model, &mut driven, &spec);
    let size = write_outputs(&rec, &out, a.trajectory.as_deref())?;
    on_event(&ReplayEvent::Run {
        controller: &driven.name,
        options: &a.run,
        result: &r,
        recording: &rec,
    });
    on_event(&ReplayEvent::Written {
        page: &out,
        bytes: size,
        recording: &rec,
        trajectory: a.trajectory.as_deref(),
    });
    if let Some(p) = &a.json {
        let mut v = serde_json::to_value(&r).map_err(e2s)?;
        v["controller"] = driven.name.clone().into();
        v["replay"] = out.display().to_string().into();
        v["replay_bytes"] = size.into();
        v["frames"] = rec.meta.frames.into();
        crate::write_json_atomic(p, &v)?;
    }
    Ok(())
}

#[cfg(feature = "go2")]
fn replay_go2(a: &ReplayArgs, log: &Path, on_event: ReplayObserver<'_>) -> Result<(), EvalError> {
    let rows = locoref_go2::log::read_log(log)?;
    let cfg = match &a.run.config {
        Some(p) => LocorefConfig::load(p)?,
        None => LocorefConfig::default(),
    };
    let model = Go2Model::load_default().map_err(e2s)?;
    let title = format!("locoref go2 log: {}", log.display());
    let rec = go2log::record_go2_log(&model, &cfg, &rows, &title)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("replay.html"));
    let size = write_outputs(&rec, &out, a.trajectory.as_deref())?;
    on_event(&ReplayEvent::Go2Log {
        log,
        ticks: rows.len(),
        recording: &rec,
    });
    on_event(&ReplayEvent::Written {
        page: &out,
        bytes: size,
        recording: &rec,
        trajectory: a.trajectory.as_deref(),
    });
    Ok(())
}

#[cfg(not(feature = "go2"))]
fn replay_go2(
    _a: &ReplayArgs,
    _log: &Path,
    _on_event: ReplayObserver<'_>,
) -> Result<(), EvalError> {
    Err("this build has no go2 support (the `go2` feature)".into())
}

/// Parses `--cell`: DIRECTION:MAGNITUDE or undisturbed.
pub fn parse_cell(s: &str) -> Result<CellSpec, EvalError> {
    let s = s.trim();
    if s.eq_ignore_ascii_case("undisturbed") {
        return Ok(CellSpec::undisturbed());
    }
    let bad = |reason: String| EvalError::setting("cell", format!("'{s}': {reason}"));
    let (d, m) = s
        .split_once(':')
        .ok_or_else(|| bad("expected DIRECTION:MAGNITUDE (e.g. left:3.5) or undisturbed".into()))?;
    let direction: Direction = d.parse().map_err(|e| bad(format!("{e}")))?;
    let magnitude: f64 = m
        .trim()
        .parse()
        .map_err(|_| bad(format!("'{m}' is not a magnitude in m/s")))?;
    if !(magnitude.is_finite() && magnitude > 0.0) {
        return Err(bad("the magnitude must be positive".into()));
    }
    Ok(CellSpec::new(direction, magnitude))
}

/// Every cell of an instance in results order: undisturbed, grid, extension.
fn all_cells(inst: &InstanceResults) -> Vec<&CellResult> {
    inst.undisturbed
        .iter()
        .chain(inst.cells.iter())
        .chain(inst.extension.iter())
        .collect()
}

/// Compact list of an instance's cells for error messages ("left 0.5–5 m/s, ...").
fn cell_list(inst: &InstanceResults) -> String {
    let mut parts = Vec::new();
    if inst.undisturbed.is_some() {
        parts.push("undisturbed".to_string());
    }
    let mut dirs: Vec<Direction> = inst.grid.directions.clone();
    dirs.extend(
        Direction::ALL
            .iter()
            .filter(|d| !inst.grid.directions.contains(d)),
    );
    for d in dirs {
        let mags: Vec<f64> = inst
            .cells
            .iter()
            .chain(inst.extension.iter())
            .filter(|c| c.direction == Some(d))
            .map(|c| c.magnitude)
            .collect();
        if let (Some(lo), Some(hi)) = (mags.first(), mags.last()) {
            parts.push(format!("{d}:{lo}..{hi} ({} cells)", mags.len()));
        }
    }
    parts.join(", ")
}

/// The runner of `inst`: from --controller/--config/--set when given, else the results
/// folder's eval-setup.json; checked against the cache's fingerprint when it has one.
fn eval_runner(
    a: &ReplayArgs,
    dir: &Path,
    inst: &str,
    model: &Go2Model,
    on_event: ReplayObserver<'_>,
) -> Result<BuiltRunner, EvalError> {
    let setup = evaljob::read_setup(dir)?;
    let stored = setup
        .as_ref()
        .and_then(|s| s.instances.iter().find(|i| i.instance == inst));
    let given = a.run.controller.is_some() || a.run.config.is_some() || !a.run.sets.is_empty();
    let spec = match (&a.run.controller, stored) {
        (Some(c @ (ControllerRef::Proposed(_) | ControllerRef::ProposedLocal)), _) => {
            ControllerRef::Policy(c.policy_path()?.expect("a proposed reference has a policy"))
        }
        (Some(c), _) => c.clone(),
        (None, Some(s)) => s.controller.parse().map_err(|e| {
            format!(
                "{}: instance {inst}: {e}",
                dir.join(evaljob::SETUP_FILE).display()
            )
        })?,
        (None, None) => {
            on_event(&ReplayEvent::SetupMissing { dir });
            ControllerRef::Fixed(ControllerKind::Backbone)
        }
    };
    let cfg: Option<LocorefConfig> = match (&a.run.config, stored) {
        (Some(p), _) => Some(LocorefConfig::load(p)?),
        (None, Some(s)) if !given => Some(s.config.clone()),
        _ => None,
    };
    if let ControllerRef::Policy(p) = &spec {
        if !p.is_file() {
            return Err(EvalError::from(format!(
                "instance {inst} was evaluated with the checkpoint {}, which is not there now: \
                 pass it with --controller policy:PATH",
                p.display()
            )));
        }
    }
    let built = evaljob::build_runner(&spec, cfg.as_ref(), &a.run.sets, None, Some(inst), model)?;
    let fp_path = evaljob::fingerprint_path(&dir.join("cache"), inst);
    match std::fs::read_to_string(&fp_path) {
        Ok(fp) if fp.trim() != built.fingerprint => Err(EvalError::from(format!(
            "the controller/configuration given ({}) is not the one instance {inst} of {} was \
             evaluated with ({}): replay it with the evaluation's --controller, --config and --set",
            built.fingerprint,
            dir.display(),
            fp.trim()
        ))),
        _ => Ok(built),
    }
}

/// Whether a replayed outcome is the cached one.
pub fn same_outcome(cached: &EpisodeRecord, replayed: &EpisodeOutcome) -> bool {
    cached.survived == replayed.survived
        && cached.fall_reason == replayed.fall_reason
        && match (cached.fall_time, replayed.fall_time) {
            (Some(a), Some(b)) => (a - b).abs() < 1e-9,
            (None, None) => true,
            _ => false,
        }
}

/// The instance of `--from-eval` that `--instance` names (or its only one).
fn pick_instance<'s>(
    a: &ReplayArgs,
    dir: &Path,
    set: &'s locoref_eval::ResultSet,
) -> Result<&'s InstanceResults, EvalError> {
    let names: Vec<&str> = set.instances.iter().map(|i| i.instance.as_str()).collect();
    Ok(match &a.instance {
        Some(n) => set
            .instances
            .iter()
            .find(|i| &i.instance == n)
            .ok_or_else(|| {
                EvalError::setting(
                    "instance",
                    format!(
                        "{n}: {} has the instances {}",
                        dir.display(),
                        names.join(", ")
                    ),
                )
            })?,
        None if set.instances.len() == 1 => &set.instances[0],
        None => {
            return Err(EvalError::setting(
                "instance",
                format!(
                    "{} holds several instances ({}): choose one",
                    dir.display(),
                    names.join(", ")
                ),
            ))
        }
    })
}

/// The cached episode that `--cell` and `--episode` name.
fn pick_episode(
    a: &ReplayArgs,
    dir: &Path,
    inst: &InstanceResults,
) -> Result<EvalEpisode, EvalError> {
    let cell_arg = a.cell.as_deref().ok_or(EvalError::setting(
        "cell",
        "an eval folder's episode is picked by a cell DIRECTION:MAGNITUDE (or undisturbed) and \
         an episode N, or by failures K",
    ))?;
    let cell = parse_cell(cell_arg)?;
    let found = all_cells(inst)
        .into_iter()
        .find(|c| c.cell().same_cell(&cell))
        .ok_or_else(|| {
            EvalError::setting(
                "cell",
                format!(
                    "{cell_arg}: {} ({}) has no cell {}; its cells: {}",
                    dir.display(),
                    inst.instance,
                    cell.label(),
                    cell_list(inst)
                ),
            )
        })?;
    let index = a.episode.ok_or(EvalError::setting(
        "episode",
        "an eval folder's episode needs its index N (0-based)",
    ))?;
    let record = found.outcomes.get(index as usize).ok_or_else(|| {
        EvalError::setting(
            "episode",
            format!(
                "{index} is out of range: cell {} of {} has {} episodes (0..={})",
                cell.label(),
                inst.instance,
                found.outcomes.len(),
                found.outcomes.len().saturating_sub(1)
            ),
        )
    })?;
    Ok(EvalEpisode {
        cell: found.cell(),
        record: record.clone(),
    })
}

/// What `replay --from-eval DIR --cell C --episode N` reads before it simulates, checked as it
/// checks it: the results file, the instance, the cell and episode with its seed, and the
/// controller that `DIR`'s eval-setup.json records for the instance (`None` without one).
/// Returns the episode's cell label, its index and that controller.
pub fn resolve_from_eval(
    a: &ReplayArgs,
    dir: &Path,
) -> Result<(String, u32, Option<ControllerRef>), EvalError> {
    if !dir.is_dir() {
        return Err(EvalError::setting(
            "from_eval",
            format!("{}: no such results folder", dir.display()),
        ));
    }
    let set = locoref_eval::report::load_result_set(dir).map_err(e2s)?;
    let inst = pick_instance(a, dir, &set)?;
    let ep = pick_episode(a, dir, inst)?;
    check_seed(dir, inst, &ep.record)?;
    let setup = evaljob::read_setup(dir)?;
    let stored = setup
        .as_ref()
        .and_then(|s| s.instances.iter().find(|i| i.instance == inst.instance));
    let controller = match stored {
        Some(s) => Some(s.controller.parse::<ControllerRef>().map_err(|e| {
            format!(
                "{}: instance {}: {e}",
                dir.join(evaljob::SETUP_FILE).display(),
                inst.instance
            )
        })?),
        None => None,
    };
    Ok((ep.cell.label(), ep.record.index, controller))
}

/// `replay --from-eval`.
fn replay_eval(a: &ReplayArgs, dir: &Path, on_event: ReplayObserver<'_>) -> Result<(), EvalError> {
    if !dir.is_dir() {
        return Err(EvalError::setting(
            "from_eval",
            format!(
                "{}: no such results folder (one written by `locoref eval --out DIR`)",
                dir.display()
            ),
        ));
    }
    let set = locoref_eval::report::load_result_set(dir).map_err(e2s)?;
    let inst = pick_instance(a, dir, &set)?;
    let model = Go2Model::load_default().map_err(e2s)?;
    let built = eval_runner(a, dir, &inst.instance, &model, on_event)?;
    let name = set.controller.clone();
    if let Some(k) = a.failures {
        let source = FailureSource {
            dir,
            inst,
            runner: &built.runner,
            name: &name,
            model: &model,
        };
        return replay_failures(a, &source, k, on_event);
    }
    let ep = pick_episode(a, dir, inst)?;
    check_seed(dir, inst, &ep.record)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("replay.html"));
    let (rec, outcome) = record_eval(
        &model,
        &built.runner,
        &name,
        dir,
        inst,
        &ep.cell,
        &ep.record,
    );
    let size = write_outputs(&rec, &out, a.trajectory.as_deref())?;
    let r = &ep.record;
    let matches = same_outcome(r, &outcome);
    on_event(&ReplayEvent::EvalEpisode {
        dir,
        instance: &inst.instance,
        cell: &ep.cell.label(),
        cached: r,
        replayed: &outcome,
        matches,
    });
    on_event(&ReplayEvent::Written {
        page: &out,
        bytes: size,
        recording: &rec,
        trajectory: a.trajectory.as_deref(),
    });
    if let Some(p) = &a.json {
        let v = serde_json::json!({
            "results": dir.display().to_string(),
            "instance": inst.instance,
            "cell": ep.cell.label(),
            "episode": r.index,
            "seed": r.seed,
            "cached": r,
            "replayed": outcome,
            "matches_cache": matches,
            "onset": rec.meta.push.as_ref().map(|p| p.time),
            "fall_tick_time": rec.meta.fall.as_ref().map(|f| f.tick_time),
            "replay": out.display().to_string(),
            "replay_bytes": size,
            "frames": rec.meta.frames,
        });
        crate::write_json_atomic(p, &v)?;
    }
    if !matches {
        return Err(EvalError::from(format!(
            "the replayed episode does not reproduce the cached outcome (the replay was written \
             to {}); was the evaluation run with another controller, configuration or locoref \
             version?",
            out.display()
        )));
    }
    Ok(())
}

/// Refuses a record whose seed is not the one the grid derives for it.
fn check_seed(dir: &Path, inst: &InstanceResults, r: &EpisodeRecord) -> Result<(), EvalError> {
    let expected = episode_seed(inst.base_seed, &inst.instance, r.index);
    if r.seed != expected {
        return Err(EvalError::from(format!(
            "{}: episode {} of instance {} records seed {:#x}, but the grid derives \
             {expected:#x}: the results file is inconsistent",
            dir.join(locoref_eval::report::RESULTS_FILE).display(),
            r.index,
            inst.instance,
            r.seed
        )));
    }
    Ok(())
}

/// The evaluation whose failed episodes `--failures` reruns.
struct FailureSource<'a> {
    dir: &'a Path,
    inst: &'a InstanceResults,
    runner: &'a EnvRunner,
    name: &'a str,
    model: &'a Go2Model,
}

/// `replay --from-eval DIR --failures K`: the first K failures of every cell into a folder.
fn replay_failures(
    a: &ReplayArgs,
    src: &FailureSource<'_>,
    k: u32,
    on_event: ReplayObserver<'_>,
) -> Result<(), EvalError> {
    let FailureSource {
        dir,
        inst,
        runner,
        name,
        model,
    } = *src;
    if k == 0 {
        return Err(EvalError::setting("failures", "must be at least 1"));
    }
    if a.trajectory.is_some() {
        return Err(EvalError::setting(
            "trajectory",
            "names one file; it cannot be used with failures",
        ));
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("replays"));
    if out.is_file() {
        return Err(EvalError::setting(
            "out",
            format!(
                "{}: with failures the output is a folder, and this is a file",
                out.display()
            ),
        ));
    }
    locoref_eval::io::create_dir_all(&out).map_err(e2s)?;
    let safe = locoref_io::sanitize_name(&inst.instance, &['-', '_']);
    let (mut written, mut mismatched, mut index_rows) = (0usize, 0usize, Vec::new());
    for c in all_cells(inst) {
        for r in c.outcomes.iter().filter(|r| !r.survived).take(k as usize) {
            check_seed(dir, inst, r)?;
            let cell = c.cell();
            let (rec, outcome) = record_eval(model, runner, name, dir, inst, &cell, r);
            let file = out.join(format!(
                "{safe}__{}__ep{:03}.html",
                cell.file_stem(),
                r.index
            ));
            let size = write_outputs(&rec, &file, None)?;
            let ok = same_outcome(r, &outcome);
            mismatched += usize::from(!ok);
            written += 1;
            on_event(&ReplayEvent::Failure {
                cell: &cell.label(),
                episode: r.index,
                replayed: &outcome,
                matches: ok,
                file: &file,
                bytes: size,
            });
            index_rows.push(serde_json::json!({
                "cell": cell.label(),
                "episode": r.index,
                "seed": r.seed,
                "cached": r,
                "replayed": outcome,
                "matches_cache": ok,
                "file": file.file_name().map(|f| f.to_string_lossy().into_owned()),
            }));
        }
    }
    crate::write_json_atomic(
        &out.join("index.json"),
        &serde_json::json!({"results": dir.display().to_string(), "instance": inst.instance, "replays": index_rows}),
    )?;
    on_event(&ReplayEvent::FailuresDone {
        written,
        per_cell: k,
        out: &out,
    });
    if let Some(p) = &a.json {
        crate::write_json_atomic(
            p,
            &serde_json::json!({"written": written, "mismatched": mismatched, "out": out.display().to_string()}),
        )?;
    }
    if mismatched > 0 {
        return Err(EvalError::from(format!(
            "{mismatched} replayed episodes do not reproduce their cached outcome"
        )));
    }
    Ok(())
}
