//! `locoref eval` and `locoref report`.

use crate::ControllerKind;
use locoref_env::LocorefConfig;
use locoref_eval::env_runner::{self, EnvRunner};
use locoref_eval::grid::GridSpec;
use locoref_eval::report;
use locoref_eval::runner::run_grid;
use locoref_eval::stats::ResultSet;
use locoref_eval::{io, plots};
use locoref_model::Go2Model;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `locoref eval`.
pub struct EvalArgs {
    pub controller: ControllerKind,
    pub grid: String,
    pub episodes: Option<u32>,
    pub no_extension: bool,
    pub out: PathBuf,
    pub instance: Option<String>,
    pub seed: u64,
    pub threads: Option<usize>,
    pub nominal: u32,
    pub cfg: LocorefConfig,
    pub json: Option<PathBuf>,
}

fn e2s(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Runs the grid for one controller instance and writes results, report and figures.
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
    let kind = match a.controller {
        ControllerKind::Backbone => env_runner::ControllerKind::Backbone,
        ControllerKind::Mpc => env_runner::ControllerKind::Mpc,
    };
    let name = kind.name().to_string();
    let instance = a.instance.clone().unwrap_or_else(|| name.clone());
    let model = Go2Model::load_default().map_err(e2s)?;
    let runner = EnvRunner::new(&model, &a.cfg, kind);
    io::create_dir_all(&a.out).map_err(e2s)?;
    let cache = a.out.join("cache");
    let t0 = Instant::now();
    eprintln!(
        "locoref eval: {name} ({instance}), {} directions × {} magnitudes × {} episodes{}, {threads} threads; cache {}",
        grid.directions.len(),
        grid.magnitudes.len(),
        grid.episodes_per_cell,
        if grid.include_undisturbed { " + undisturbed" } else { "" },
        cache.display()
    );
    let results = run_grid(
        &runner,
        &grid,
        &instance,
        a.seed,
        &cache,
        threads,
        |done, total| {
            let el = t0.elapsed().as_secs_f64();
            let eta = if done > 0 {
                el / done as f64 * (total - done) as f64
            } else {
                0.0
            };
            eprint!("\r  cells {done}/{total}  elapsed {el:.0} s  eta {eta:.0} s   ");
            let _ = std::io::stderr().flush();
        },
    )
    .map_err(e2s)?;
    eprintln!();
    let wall_grid = t0.elapsed().as_secs_f64();
    let set = ResultSet {
        controller: name.clone(),
        instances: vec![results],
    };
    report::save_result_set(&set, &a.out).map_err(e2s)?;
    // Nominal characteristics: five undisturbed full trajectories (20 s each).
    let t1 = Instant::now();
    let nominal = runner.nominal(a.nominal, 20.0, a.seed);
    report::write_nominal_json(&nominal, &a.out.join("nominal.json")).map_err(e2s)?;
    let wall_nominal = t1.elapsed().as_secs_f64();
    let mut md = report::markdown_report(&set).map_err(e2s)?;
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
            "instance": instance,
            "grid_survival_percent": g.mean,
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
