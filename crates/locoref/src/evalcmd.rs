//! `locoref eval` and `locoref report`.

use crate::ControllerKind;
use locoref_env::LocorefConfig;
use locoref_eval::env_runner::{self, EnvRunner};
use locoref_eval::grid::GridSpec;
use locoref_eval::report;
use locoref_eval::runner::{run_grid_shard, Shard};
use locoref_eval::stats::ResultSet;
use locoref_eval::EvalError;
use locoref_eval::{io, plots};
use locoref_model::Go2Model;
use locoref_rl::{Checkpoint, Policy};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The controller `locoref eval` measures: `backbone`, `mpc` or `policy:PATH`.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerSpec {
    /// A fixed controller.
    Fixed(ControllerKind),
    /// A trained policy checkpoint (safetensors written by `locoref train`).
    Policy(PathBuf),
}

impl std::str::FromStr for ControllerSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "backbone" => Ok(Self::Fixed(ControllerKind::Backbone)),
            "mpc" => Ok(Self::Fixed(ControllerKind::Mpc)),
            _ => match s.strip_prefix("policy:") {
                Some(p) if !p.is_empty() => Ok(Self::Policy(PathBuf::from(p))),
                _ => Err(format!(
                    "controller must be backbone, mpc or policy:PATH (a checkpoint), got '{s}'"
                )),
            },
        }
    }
}

/// The `--set` override selecting the evaluation disturbance: the instantaneous velocity
/// jump (eq. 10) or, with `force_pulse`, the matched constant-force pulse.
pub fn disturbance_mode_set(force_pulse: bool) -> String {
    let mode = if force_pulse {
        "force_pulse"
    } else {
        "velocity_jump"
    };
    format!("env.disturbance.mode=\"{mode}\"")
}

/// FNV-1a 64 of bytes (a fingerprint of what produced a cell cache, not a security hash).
pub(crate) fn fnv64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// File name of an instance's fingerprint in the cell cache: `<instance>.controller.txt`
/// (instance sanitised to `[A-Za-z0-9_-]`).
pub(crate) fn fingerprint_path(cache: &Path, instance: &str) -> PathBuf {
    let safe: String = instance
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    cache.join(format!("{safe}.controller.txt"))
}

/// Refuses a cell cache written for another controller or configuration; records this one.
fn check_fingerprint(cache: &Path, instance: &str, fingerprint: &str) -> Result<(), String> {
    io::create_dir_all(cache).map_err(e2s)?;
    let path = fingerprint_path(cache, instance);
    match std::fs::read_to_string(&path) {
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
pub(crate) const SETUP_FILE: &str = "eval-setup.json";

/// How one instance of a result set was run.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(crate) struct InstanceSetup {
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
pub(crate) struct EvalSetup {
    /// Format tag, "locoref-eval-setup-v1".
    pub format: String,
    /// One entry per instance.
    pub instances: Vec<InstanceSetup>,
}

/// Reads `dir`'s [`SETUP_FILE`]; `None` when the folder has none (results of an older locoref).
pub(crate) fn read_setup(dir: &Path) -> Result<Option<EvalSetup>, String> {
    let path = dir.join(SETUP_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| format!("{} is not a locoref eval setup: {e}", path.display()))
}

/// Arguments of `locoref eval`.
pub struct EvalArgs {
    pub controller: Vec<ControllerSpec>,
    /// Name of the result set (default: the controller's).
    pub name: Option<String>,
    pub grid: String,
    pub episodes: Option<u32>,
    pub no_extension: bool,
    pub out: PathBuf,
    pub instance: Option<String>,
    pub seed: u64,
    pub threads: Option<usize>,
    pub nominal: u32,
    pub cfg: Option<LocorefConfig>,
    /// `key=value` overrides applied on top of the (given, stored or default) config.
    pub sets: Vec<String>,
    pub json: Option<PathBuf>,
    /// Run only this share of the episodes (`--shard K/N`); writes no report.
    pub shard: Option<Shard>,
    /// Eval folders (or their cache folders) whose cells and shard shares are imported first.
    pub merge: Vec<PathBuf>,
}

fn e2s(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// A controller ready to evaluate.
pub(crate) struct BuiltRunner {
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

/// Builds the runner of one controller: `cfg` (--config) or, for a policy without it, the
/// training configuration stored in the checkpoint, with the `sets` overrides.
pub(crate) fn build_runner(
    spec: &ControllerSpec,
    cfg: &Option<LocorefConfig>,
    sets: &[String],
    instance: &Option<String>,
    model: &Go2Model,
) -> Result<BuiltRunner, String> {
    Ok(match spec {
        ControllerSpec::Fixed(k) => {
            let kind = match k {
                ControllerKind::Backbone => env_runner::ControllerKind::Backbone,
                ControllerKind::Mpc => env_runner::ControllerKind::Mpc,
            };
            let cfg = cfg.clone().unwrap_or_default().with_overrides(sets)?;
            let name = kind.name().to_string();
            let fingerprint = format!(
                "{name} config {:016x}",
                fnv64(toml::to_string(&cfg).map_err(e2s)?.as_bytes())
            );
            let instance = instance.clone().unwrap_or_else(|| name.clone());
            BuiltRunner {
                runner: EnvRunner::new(model, &cfg, kind),
                name,
                instance,
                fingerprint,
                cfg,
                controller: match k {
                    ControllerKind::Backbone => "backbone".into(),
                    ControllerKind::Mpc => "mpc".into(),
                },
            }
        }
        ControllerSpec::Policy(path) => {
            let bytes =
                std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
            let ck =
                Checkpoint::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
            let policy =
                Policy::from_checkpoint(&ck, 1).map_err(|e| format!("{}: {e}", path.display()))?;
            // the training configuration (ablation masks included) unless --config overrides it
            let cfg = match cfg {
                Some(c) => c.clone(),
                None => match ck.metadata.get("config") {
                    Some(v) => serde_json::from_value::<LocorefConfig>(v.clone()).map_err(|e| {
                        format!(
                            "{}: the stored training config does not load: {e}",
                            path.display()
                        )
                    })?,
                    None => LocorefConfig::default(),
                },
            }
            .with_overrides(sets)?;
            let driver = locoref_env::env::policy_driver(cfg.env.driver);
            ck.expect_dims(
                locoref_env::env::obs_dim(driver),
                locoref_env::env::action_dim(driver),
            )
            .map_err(|e| format!("{} (env.driver {driver:?}): {e}", path.display()))?;
            let name = "policy".to_string();
            let seed = ck.metadata.get("seed").and_then(|v| v.as_u64());
            let instance = instance.clone().unwrap_or_else(|| match seed {
                Some(s) => format!("seed{s}"),
                None => "policy".into(),
            });
            let fingerprint = format!(
                "policy {:016x} config {:016x}",
                fnv64(&bytes),
                fnv64(toml::to_string(&cfg).map_err(e2s)?.as_bytes())
            );
            let abs = std::fs::canonicalize(path).unwrap_or_else(|_| path.clone());
            BuiltRunner {
                runner: EnvRunner::with_policy(model, &cfg, policy),
                name,
                instance,
                fingerprint,
                cfg,
                controller: format!("policy:{}", abs.display()),
            }
        }
    })
}

/// Copies the cell caches and shard shares of `instances` from another eval folder (or cache
/// folder) `from` into `cache`, refusing a folder made by another controller or configuration
/// and a cell that differs from the one already here. Returns the number of files copied.
fn import_cache(from: &Path, cache: &Path, instances: &[&BuiltRunner]) -> Result<usize, String> {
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
        let cell_prefix = locoref_eval::runner::cache_path(
            Path::new(""),
            &b.instance,
            &locoref_eval::CellSpec {
                direction: None,
                magnitude: 0.0,
            },
        )
        .to_string_lossy()
        .trim_end_matches("undisturbed.json")
        .to_string();
        for sub in [None, Some(locoref_eval::runner::SHARDS_DIR)] {
            let (sdir, ddir) = match sub {
                None => (src.clone(), cache.to_path_buf()),
                Some(d) => (src.join(d), cache.join(d)),
            };
            let Ok(rd) = std::fs::read_dir(&sdir) else {
                continue;
            };
            let mut names: Vec<String> = rd
                .filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&cell_prefix) && n.ends_with(".json"))
                .collect();
            names.sort();
            io::create_dir_all(&ddir).map_err(e2s)?;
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

/// Runs the grid for each controller instance and writes results, report and figures.
pub fn eval(a: EvalArgs) -> Result<(), String> {
    let mut grid = match a.grid.as_str() {
        "paper" => GridSpec::paper(),
        "quick" => GridSpec::quick(),
        other => return Err(format!("--grid must be 'paper' or 'quick', got '{other}'")),
    };
    if let Some(n) = a.episodes {
        if n == 0 {
            return Err("--episodes must be at least 1".into());
        }
        grid.episodes_per_cell = n;
    }
    if a.no_extension {
        grid.extension = None;
    }
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if threads == 0 {
        return Err("--threads must be at least 1".into());
    }
    let model = Go2Model::load_default().map_err(e2s)?;
    if a.controller.is_empty() {
        return Err("--controller is required".into());
    }
    if a.controller.len() > 1 {
        if !a
            .controller
            .iter()
            .all(|c| matches!(c, ControllerSpec::Policy(_)))
        {
            return Err(
                "several --controller values are instances of one set: all must be policy:PATH"
                    .into(),
            );
        }
        if a.instance.is_some() {
            return Err("--instance names a single controller; with several policies the instances are named by their training seeds".into());
        }
    }
    let mut built = Vec::new();
    for spec in &a.controller {
        built.push(build_runner(spec, &a.cfg, &a.sets, &a.instance, &model)?);
    }
    let mut names: Vec<&str> = built.iter().map(|b| b.instance.as_str()).collect();
    names.sort_unstable();
    if names.windows(2).any(|w| w[0] == w[1]) {
        return Err(format!(
            "instance names must differ (policies with the same training seed?): {names:?}"
        ));
    }
    let name = a.name.clone().unwrap_or_else(|| built[0].name.clone());
    io::create_dir_all(&a.out).map_err(e2s)?;
    let cache = a.out.join("cache");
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
    crate::write_json_atomic(
        &a.out.join(SETUP_FILE),
        &serde_json::to_value(&setup).map_err(e2s)?,
    )?;
    if !a.merge.is_empty() {
        let refs: Vec<&BuiltRunner> = built.iter().collect();
        let mut copied = 0;
        for d in &a.merge {
            copied += import_cache(d, &cache, &refs)?;
        }
        eprintln!(
            "locoref eval: merged {copied} cell and shard files from {} folder(s) into {}",
            a.merge.len(),
            cache.display()
        );
    }
    let t0 = Instant::now();
    let mut instances = Vec::new();
    let mut waiting: Vec<String> = Vec::new();
    for BuiltRunner {
        runner, instance, ..
    } in &built
    {
        eprintln!(
            "locoref eval: {name} ({instance}), {} directions × {} magnitudes × {} episodes{}, {threads} threads; cache {}",
            grid.directions.len(),
            grid.magnitudes.len(),
            grid.episodes_per_cell,
            if grid.include_undisturbed { " + undisturbed" } else { "" },
            cache.display()
        );
        let t_inst = Instant::now();
        let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let results = run_grid_shard(
            runner,
            &grid,
            instance,
            a.seed,
            &cache,
            threads,
            a.shard,
            |done, total| {
                let el = t_inst.elapsed().as_secs_f64();
                let eta = if done > 0 {
                    el / done as f64 * (total - done) as f64
                } else {
                    0.0
                };
                if tty {
                    eprint!("\r  cells {done}/{total}  elapsed {el:.0} s  eta {eta:.0} s   ");
                    let _ = std::io::stderr().flush();
                } else if done * 10 / total.max(1) != (done - 1) * 10 / total.max(1) {
                    // a log file (or a cluster worker's log) gets a line per tenth
                    eprintln!("  cells {done}/{total}  elapsed {el:.0} s  eta {eta:.0} s");
                }
            },
        );
        if tty {
            eprintln!();
        }
        match results {
            Ok(r) => instances.push(r),
            Err(EvalError::ShardPending { cells, .. }) => {
                waiting.extend(cells.into_iter().map(|c| format!("{instance}: {c}")))
            }
            Err(e) => return Err(e2s(e)),
        }
    }
    if waiting.is_empty() && instances.len() > 1 && grid.extension.is_some() {
        // the mean curve across instances extends until the mean itself crosses 50 %
        let runners: Vec<&EnvRunner> = built.iter().map(|b| &b.runner).collect();
        match locoref_eval::runner::extend_for_mean_curve_shard(
            &runners,
            &mut instances,
            &grid,
            &cache,
            threads,
            a.shard,
        ) {
            Ok(added) if added > 0 => eprintln!(
                "locoref eval: {added} extension cells so the mean curve reaches its crossing"
            ),
            Ok(_) => {}
            Err(EvalError::ShardPending { cells, .. }) => {
                waiting.extend(cells.into_iter().map(|c| format!("mean curve: {c}")))
            }
            Err(e) => return Err(e2s(e)),
        }
    }
    if let Some(shard) = a.shard {
        let wall = t0.elapsed().as_secs_f64();
        let complete = waiting.is_empty();
        if complete {
            println!(
                "locoref eval --shard {shard}: every cell is done and merged in {} ({wall:.0} s); \
                 run `locoref eval` with the same arguments and no --shard to write the report",
                cache.display()
            );
        } else {
            println!(
                "locoref eval --shard {shard}: did its share in {wall:.0} s; {} cell(s) wait for the \
                 other shards' shares (then run the shards again for the next step, or `locoref eval` \
                 without --shard):",
                waiting.len()
            );
            for w in &waiting {
                println!("  {w}");
            }
        }
        if let Some(p) = &a.json {
            let v = serde_json::json!({
                "shard": shard.to_string(),
                "complete": complete,
                "waiting_cells": waiting,
                "instances": built.iter().map(|b| b.instance.clone()).collect::<Vec<_>>(),
                "wall_seconds": wall,
                "threads": threads,
            });
            crate::write_json_atomic(p, &v)?;
        }
        return Ok(());
    }
    let wall_grid = t0.elapsed().as_secs_f64();
    let set = ResultSet {
        controller: name.clone(),
        instances,
    };
    report::save_result_set(&set, &a.out).map_err(e2s)?;
    // Nominal characteristics: five undisturbed full trajectories (20 s each).
    let t1 = Instant::now();
    let mut nominal = Vec::new();
    for b in &built {
        for mut r in b.runner.nominal(a.nominal, 20.0, a.seed) {
            r.controller.clone_from(&name);
            nominal.push(r);
        }
    }
    let runner = &built[0].runner;
    report::write_nominal_json(&nominal, &a.out.join("nominal.json")).map_err(e2s)?;
    let wall_nominal = t1.elapsed().as_secs_f64();
    let mut md = report::markdown_report(&set).map_err(e2s)?;
    md.push_str(&format!(
        "\nDisturbance mode: {}.\n",
        match runner.config().env.disturbance.mode {
            locoref_env::config::DisturbanceMode::VelocityJump =>
                "instantaneous velocity change (eq. 10)".to_string(),
            locoref_env::config::DisturbanceMode::ForcePulse => format!(
                "force pulse, constant for {} s with F·Δt = m·Δv",
                runner.config().env.disturbance.pulse_duration
            ),
        }
    ));
    md.push_str("\n## Nominal characteristics (undisturbed, 20 s, 0.8 ± 0.05 m/s command)\n\n");
    md.push_str(&report::nominal_markdown(&nominal));
    md.push_str(&format!(
        "\nWall time: grid {wall_grid:.0} s, nominal {wall_nominal:.0} s on {threads} threads.\n"
    ));
    io::atomic_write(&a.out.join("report.md"), md.as_bytes()).map_err(e2s)?;
    for ext in ["png", "svg"] {
        plots::plot_survival_curves(
            std::slice::from_ref(&set),
            &a.out.join(format!("survival.{ext}")),
        )
        .map_err(e2s)?;
        if !nominal.is_empty() {
            plots::plot_nominal(&nominal, &a.out.join(format!("nominal.{ext}"))).map_err(e2s)?;
        }
    }
    let g = set.grid_score().map_err(e2s)?;
    println!("{md}");
    println!(
        "grid survival {:.2} %, wall {wall_grid:.0} s; results in {}",
        g.mean,
        a.out.display()
    );
    if let Some(p) = a.json {
        let c50: serde_json::Map<String, serde_json::Value> = set
            .c50_by_direction()
            .map_err(e2s)?
            .into_iter()
            .map(|d| {
                (
                    d.direction.name().to_string(),
                    serde_json::json!({"c50": d.c50.value, "censored": d.c50.censored}),
                )
            })
            .collect();
        let v = serde_json::json!({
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
        crate::write_json_atomic(&p, &v)?;
    }
    Ok(())
}

/// Prints the side-by-side comparison; with `out`, writes it and the figures there.
pub fn report(paths: &[PathBuf], out: Option<&Path>) -> Result<(), String> {
    let sets: Vec<ResultSet> = paths
        .iter()
        .map(|p| report::load_result_set(p).map_err(e2s))
        .collect::<Result<_, _>>()?;
    let md = report::compare(&sets).map_err(e2s)?;
    println!("{md}");
    if let Some(dir) = out {
        io::create_dir_all(dir).map_err(e2s)?;
        io::atomic_write(&dir.join("comparison.md"), md.as_bytes()).map_err(e2s)?;
        for ext in ["png", "svg"] {
            plots::plot_survival_curves(&sets, &dir.join(format!("survival.{ext}")))
                .map_err(e2s)?;
            if sets.len() > 1 {
                plots::plot_c50_deltas(&sets[0], &sets[1..], &dir.join(format!("c50_delta.{ext}")))
                    .map_err(e2s)?;
            }
        }
    }
    Ok(())
}
