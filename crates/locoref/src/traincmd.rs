//! `locoref train` and `locoref plot`: PPO runs with a progress bar, a metrics log, atomic
//! checkpoints and resume; training curves.
//!
//! Run folder layout:
//! - `config.toml` — the effective configuration (written once; `--resume` reads it back),
//! - `metrics.jsonl` — one [`IterationStats`] JSON object per iteration,
//! - `checkpoints/iter_NNNNNN.safetensors` (+ `.json` with the same metadata, readable),
//! - `final.safetensors` (+ `.json`) — the last checkpoint, for `locoref eval --controller policy:PATH`.

use indicatif::{ProgressBar, ProgressStyle};
use locoref_env::LocorefConfig;
use locoref_model::Go2Model;
use locoref_rl::{Checkpoint, IterationStats, Trainer};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `locoref train`.
pub struct TrainArgs {
    pub config: Option<PathBuf>,
    pub sets: Vec<String>,
    pub seed: u64,
    pub out: PathBuf,
    pub resume: bool,
    pub json: Option<PathBuf>,
    pub quiet: bool,
}

/// Atomic write (temp file, fsync, rename) with the error as text.
fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    locoref_eval::io::atomic_write(path, bytes).map_err(|e| e.to_string())
}

/// The repository's git revision, if the binary runs inside a checkout.
fn git_revision() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Every `iter_NNNNNN.safetensors` under `dir/checkpoints` with its iteration (any order).
fn checkpoints(dir: &Path) -> Vec<(u64, PathBuf)> {
    let Ok(rd) = std::fs::read_dir(dir.join("checkpoints")) else {
        return Vec::new();
    };
    rd.filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let it = name
                .strip_prefix("iter_")?
                .strip_suffix(".safetensors")?
                .parse::<u64>()
                .ok()?;
            Some((it, e.path()))
        })
        .collect()
}

/// The newest `iter_NNNNNN.safetensors` under `dir/checkpoints`, by iteration.
pub fn latest_checkpoint(dir: &Path) -> Option<(u64, PathBuf)> {
    checkpoints(dir).into_iter().max_by_key(|(it, _)| *it)
}

/// Removes all but the newest `keep` `checkpoints/iter_*` pairs (0 keeps all).
pub fn prune_checkpoints(dir: &Path, keep: usize) -> Result<(), String> {
    if keep == 0 {
        return Ok(());
    }
    let mut its = checkpoints(dir);
    its.sort_by_key(|(it, _)| std::cmp::Reverse(*it));
    for (_, p) in its.iter().skip(keep) {
        for f in [p.clone(), p.with_extension("json")] {
            if f.exists() {
                std::fs::remove_file(&f)
                    .map_err(|e| format!("cannot remove {}: {e}", f.display()))?;
            }
        }
    }
    Ok(())
}

fn save_checkpoint(ck: &Checkpoint, path: &Path) -> Result<(), String> {
    ck.save(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let side = path.with_extension("json");
    let mut md = ck.metadata.clone();
    md["normalizer"] = serde_json::to_value(&ck.normalizer).map_err(|e| e.to_string())?;
    md["actor_sizes"] = serde_json::to_value(&ck.actor_sizes).map_err(|e| e.to_string())?;
    md["critic_sizes"] = serde_json::to_value(&ck.critic_sizes).map_err(|e| e.to_string())?;
    let text = serde_json::to_string_pretty(&md).map_err(|e| e.to_string())? + "\n";
    atomic_write(&side, text.as_bytes())
}

/// Reads `metrics.jsonl`; lines that do not parse (a torn last line) are an error naming the line.
pub fn read_metrics(path: &Path) -> Result<Vec<IterationStats>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(k, l)| {
            serde_json::from_str(l).map_err(|e| format!("{} line {}: {e}", path.display(), k + 1))
        })
        .collect()
}

fn fmt_duration(s: f64) -> String {
    let s = s.max(0.0) as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// Runs (or resumes) a training run.
pub fn train(a: TrainArgs) -> Result<(), String> {
    train_observed(a, |_, _| Ok(()))
}

/// [`train`], calling `on_checkpoint(iteration, path)` after each `checkpoints/iter_*` file is
/// saved and the old ones pruned (before training continues); an error stops the run.
pub fn train_observed(
    a: TrainArgs,
    mut on_checkpoint: impl FnMut(u64, &Path) -> Result<(), String>,
) -> Result<(), String> {
    let cfg_path = a.out.join("config.toml");
    let metrics_path = a.out.join("metrics.jsonl");
    let model = Go2Model::load_default().map_err(|e| e.to_string())?;
    let (cfg, mut trainer, mut history) = if a.resume {
        if a.config.is_some() {
            return Err(format!(
                "--resume reads the run's own {}; drop --config (use --set to change values)",
                cfg_path.display()
            ));
        }
        let cfg = LocorefConfig::load(&cfg_path)?.with_overrides(&a.sets)?;
        if !a.sets.is_empty() {
            // the run's config records what it now trains with (e.g. a longer horizon)
            let text = toml::to_string(&cfg).map_err(|e| e.to_string())?;
            atomic_write(&cfg_path, text.as_bytes())?;
        }
        let (it, path) = latest_checkpoint(&a.out).ok_or_else(|| {
            format!(
                "--resume: no checkpoints/iter_*.safetensors under {}",
                a.out.display()
            )
        })?;
        let ck = Checkpoint::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let trainer =
            Trainer::resume(&model, &cfg, &ck).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut history = if metrics_path.exists() {
            read_metrics(&metrics_path)?
        } else {
            Vec::new()
        };
        history.retain(|s| s.iteration <= it);
        println!(
            "resuming {} from iteration {it} ({} transitions, {})",
            a.out.display(),
            trainer.transitions(),
            path.display()
        );
        (cfg, trainer, history)
    } else {
        if latest_checkpoint(&a.out).is_some() {
            return Err(format!(
                "{} already holds checkpoints: pass --resume to continue it, or choose another --out",
                a.out.display()
            ));
        }
        let base = match &a.config {
            Some(p) => LocorefConfig::load(p)?,
            None => LocorefConfig::default(),
        };
        let cfg = base.with_overrides(&a.sets)?;
        std::fs::create_dir_all(a.out.join("checkpoints"))
            .map_err(|e| format!("cannot create {}: {e}", a.out.display()))?;
        let text = toml::to_string(&cfg).map_err(|e| e.to_string())?;
        atomic_write(&cfg_path, text.as_bytes())?;
        let trainer = Trainer::new(&model, &cfg, a.seed)?;
        (cfg, trainer, Vec::new())
    };
    // rewrite the log so it holds exactly the iterations the checkpoint contains
    let mut log_text = String::new();
    for s in &history {
        log_text.push_str(&serde_json::to_string(s).map_err(|e| e.to_string())?);
        log_text.push('\n');
    }
    atomic_write(&metrics_path, log_text.as_bytes())?;
    let mut log = std::fs::OpenOptions::new()
        .append(true)
        .open(&metrics_path)
        .map_err(|e| format!("cannot open {}: {e}", metrics_path.display()))?;

    let tc = &cfg.train;
    let total = tc.total_transitions;
    println!(
        "locoref train: {} envs × {} steps = {} transitions/iteration, {} epochs × {}-sample minibatches, \
         {} iterations to {} transitions, {} threads, seed {}",
        tc.envs,
        tc.rollout_steps,
        tc.batch_transitions(),
        tc.epochs,
        tc.minibatch_size(),
        tc.iterations(),
        total,
        trainer.threads(),
        a.seed
    );
    // no terminal (a cluster log, a pipe): one line per iteration instead of a bar
    let quiet = a.quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} transitions  {msg}  elapsed {elapsed_precise}  eta {eta_precise}",
        )
        .map_err(|e| e.to_string())?,
    );
    bar.set_position(trainer.transitions().min(total));
    let rev = git_revision();
    let extra = |cfg: &LocorefConfig| {
        serde_json::json!({
            "git_revision": rev,
            "config_toml": toml::to_string(cfg).unwrap_or_default(),
        })
    };
    let t0 = Instant::now();
    let start_transitions = trainer.transitions();
    while !trainer.done() {
        let s = trainer.iterate()?;
        writeln!(
            log,
            "{}",
            serde_json::to_string(&s).map_err(|e| e.to_string())?
        )
        .and_then(|_| log.flush())
        .map_err(|e| format!("cannot append to {}: {e}", metrics_path.display()))?;
        bar.set_position(s.transitions.min(total));
        bar.set_message(format!(
            "it {} | ep len {} | timeouts {} | reward {:.3} | kl {:.4} | lr {:.1e} | std {:.3} | {:.0} fps | update {:.1} s",
            s.iteration,
            s.mean_episode_length.map_or("-".into(), |v| format!("{v:.0}")),
            s.timeout_fraction.map_or("-".into(), |v| format!("{:.0}%", 100.0 * v)),
            s.mean_reward,
            s.kl,
            s.learning_rate,
            s.policy_std,
            s.env_fps,
            s.update_s
        ));
        if quiet {
            println!(
                "it {:>4}  transitions {:>9}  ep_len {:>6}  timeout {:>5}  falls/1k {:.3}  reward {:.4}  kl {:.4}  akl {:.4}  steps {:>4}  clip {:.3}  ev {}  lr {:.2e}  std {:.3}  fps {:.0}  rollout {:.1}s  update {:.1}s",
                s.iteration,
                s.transitions,
                s.mean_episode_length.map_or("-".into(), |v| format!("{v:.1}")),
                s.timeout_fraction.map_or("-".into(), |v| format!("{:.3}", v)),
                s.falls_per_1000_transitions,
                s.mean_reward,
                s.kl,
                s.approx_kl,
                s.minibatch_steps,
                s.clip_fraction,
                s.explained_variance.map_or("-".into(), |v| format!("{v:.3}")),
                s.learning_rate,
                s.policy_std,
                s.env_fps,
                s.rollout_s,
                s.update_s
            );
        }
        history.push(s);
        if trainer.iteration() % tc.checkpoint_every as u64 == 0 || trainer.done() {
            let ck = trainer.checkpoint(extra(&cfg));
            let ck_path = a
                .out
                .join("checkpoints")
                .join(format!("iter_{:06}.safetensors", trainer.iteration()));
            save_checkpoint(&ck, &ck_path)?;
            prune_checkpoints(&a.out, tc.keep_checkpoints)?;
            on_checkpoint(trainer.iteration(), &ck_path)?;
        }
    }
    bar.finish_and_clear();
    let ck = trainer.checkpoint(extra(&cfg));
    let final_path = a.out.join("final.safetensors");
    save_checkpoint(&ck, &final_path)?;
    let wall = t0.elapsed().as_secs_f64();
    let done = trainer.transitions() - start_transitions;
    let summary = summarize(&history, tc.batch_transitions() as u64, wall, done);
    println!(
        "trained {} iterations / {} transitions in {} this session ({:.0} transitions/s); final checkpoint {}",
        trainer.iteration(),
        trainer.transitions(),
        fmt_duration(wall),
        done as f64 / wall.max(1e-9),
        final_path.display()
    );
    print_summary(&summary);
    if let Some(p) = a.json {
        crate::write_json_atomic(&p, &summary)?;
    }
    Ok(())
}

fn mean_of(xs: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x;
        n += 1;
    }
    (n > 0).then(|| s / n as f64)
}

/// Episode-weighted mean of `f` over the iterations of `part` (iterations without ended
/// episodes contribute nothing).
fn episode_weighted(
    part: &[IterationStats],
    f: impl Fn(&IterationStats) -> Option<f64>,
) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0u64);
    for it in part {
        if let Some(v) = f(it) {
            s += v * it.episodes as f64;
            n += it.episodes;
        }
    }
    (n > 0).then(|| s / n as f64)
}

/// Figures of a range of iterations: episode statistics weighted by episodes, falls per
/// 1000 transitions, reward per transition.
fn window(part: &[IterationStats], batch: u64) -> serde_json::Value {
    // falls = episodes × (1 − timeout fraction), exact (also for logs written before `falls`)
    let falls: u64 = part
        .iter()
        .map(|s| {
            s.timeout_fraction
                .map_or(0, |tf| (s.episodes as f64 * (1.0 - tf)).round() as u64)
        })
        .sum();
    let transitions = part.len() as u64 * batch;
    serde_json::json!({
        "iterations": [part.first().map(|s| s.iteration), part.last().map(|s| s.iteration)],
        "episodes": part.iter().map(|s| s.episodes).sum::<u64>(),
        "falls": falls,
        "falls_per_1000_transitions": 1000.0 * falls as f64 / transitions.max(1) as f64,
        "mean_episode_length": episode_weighted(part, |s| s.mean_episode_length),
        "timeout_fraction": episode_weighted(part, |s| s.timeout_fraction),
        "mean_episode_return": episode_weighted(part, |s| s.mean_episode_return),
        "mean_reward": mean_of(part.iter().map(|s| s.mean_reward)),
    })
}

/// First / last-quarter figures of a run (at least one iteration each).
fn summarize(
    h: &[IterationStats],
    batch: u64,
    wall: f64,
    session_transitions: u64,
) -> serde_json::Value {
    let w = (h.len() / 4).max(1);
    let (first, last) = if h.is_empty() {
        (serde_json::Value::Null, serde_json::Value::Null)
    } else {
        (
            window(&h[..w.min(h.len())], batch),
            window(&h[h.len() - w.min(h.len())..], batch),
        )
    };
    serde_json::json!({
        "iterations": h.last().map(|s| s.iteration),
        "transitions": h.last().map(|s| s.transitions),
        "first_quarter": first,
        "last_quarter": last,
        "mean_rollout_seconds": mean_of(h.iter().map(|s| s.rollout_s)),
        "mean_update_seconds": mean_of(h.iter().map(|s| s.update_s)),
        "mean_env_fps": mean_of(h.iter().map(|s| s.env_fps)),
        "session_wall_seconds": wall,
        "session_transitions": session_transitions,
    })
}

fn print_summary(s: &serde_json::Value) {
    let f = |v: &serde_json::Value, k: &str| {
        v[k].as_f64().map_or("-".to_string(), |x| format!("{x:.3}"))
    };
    for (name, key) in [
        ("first quarter", "first_quarter"),
        ("last quarter", "last_quarter"),
    ] {
        let v = &s[key];
        if v.is_null() {
            continue;
        }
        println!(
            "{name:<14} iterations {:?}: {} episodes, falls/1000 transitions {}, episode length {} steps, timeout fraction {}, reward/step {}",
            v["iterations"].as_array().map(|a| a.iter().map(|x| x.as_u64().unwrap_or(0)).collect::<Vec<_>>()).unwrap_or_default(),
            v["episodes"],
            f(v, "falls_per_1000_transitions"),
            f(v, "mean_episode_length"),
            f(v, "timeout_fraction"),
            f(v, "mean_reward"),
        );
    }
    println!(
        "mean rollout {} s, mean update {} s, env {} transitions/s",
        f(s, "mean_rollout_seconds"),
        f(s, "mean_update_seconds"),
        f(s, "mean_env_fps")
    );
}

/// `locoref plot RUN`: training curves (Fig. 3 layout) as PNG and SVG in the run folder.
pub fn plot(run: &Path, out: Option<&Path>, references: &[PathBuf]) -> Result<(), String> {
    let metrics = read_metrics(&run.join("metrics.jsonl"))?;
    if metrics.is_empty() {
        return Err(format!(
            "{}: metrics.jsonl has no iterations yet",
            run.display()
        ));
    }
    let cfg = LocorefConfig::load(&run.join("config.toml"))?;
    let out = out.unwrap_or(run);
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let curves = locoref_eval::plots::TrainingCurves {
        transitions: metrics.iter().map(|s| s.transitions as f64).collect(),
        episode_length_s: metrics
            .iter()
            .map(|s| {
                s.mean_episode_length
                    .map(|l| l * cfg.env.ticks_per_step as f64 * cfg.controller.gait.dt)
            })
            .collect(),
        timeout_fraction: metrics.iter().map(|s| s.timeout_fraction).collect(),
        mean_reward: metrics.iter().map(|s| s.mean_reward).collect(),
        falls_per_1000: metrics
            .iter()
            .map(|s| {
                // logs written before the field: falls over the iteration's transitions
                let batch = (cfg.train.batch_transitions() as f64).max(1.0);
                let f = if s.falls > 0 || s.episodes == 0 {
                    s.falls as f64
                } else {
                    s.timeout_fraction
                        .map_or(0.0, |tf| (s.episodes as f64 * (1.0 - tf)).round())
                };
                1000.0 * f / batch
            })
            .collect(),
        ceilings: cfg.env.disturbance.ceilings.clone(),
        switches: cfg
            .env
            .disturbance
            .switch_transitions
            .iter()
            .map(|&x| x as f64)
            .collect(),
        title: run.display().to_string(),
    };
    for ext in ["png", "svg"] {
        let p = out.join(format!("training.{ext}"));
        locoref_eval::plots::plot_training_curves(&curves, &p).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    plot_progress(run, out, &curves, references)
}

/// The robustness-vs-transitions figure (`robustness.{png,svg}`) of a run with progress
/// evaluations (`progress.json`, written by `locoref reproduce`), with the grid survival of
/// each reference eval folder as a dashed line.
fn plot_progress(
    run: &Path,
    out: &Path,
    curves: &locoref_eval::plots::TrainingCurves,
    references: &[PathBuf],
) -> Result<(), String> {
    let path = run.join("progress.json");
    if !path.exists() {
        if !references.is_empty() {
            return Err(format!(
                "--reference draws on the robustness curve, but {} has no progress.json \
                 (progress evaluations are made by `locoref reproduce`)",
                run.display()
            ));
        }
        return Ok(());
    }
    let rows: Vec<serde_json::Value> = serde_json::from_str(
        &std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?,
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    if rows.is_empty() {
        return Ok(());
    }
    let num = |r: &serde_json::Value, k: &str| -> Result<f64, String> {
        r[k].as_f64()
            .ok_or_else(|| format!("{}: a row lacks the number `{k}`", path.display()))
    };
    let mut transitions = Vec::new();
    let mut grid_survival = Vec::new();
    for r in &rows {
        transitions.push(num(r, "transitions")?);
        grid_survival.push(num(r, "grid_survival_percent")?);
    }
    let c50 = locoref_eval::Direction::ALL
        .iter()
        .map(|d| {
            let v = rows.iter().map(|r| r["c50"][d.name()].as_f64()).collect();
            (*d, v)
        })
        .collect();
    let mut refs = Vec::new();
    for dir in references {
        let set = locoref_eval::report::load_result_set(dir).map_err(|e| e.to_string())?;
        let g = set.grid_score().map_err(|e| e.to_string())?;
        refs.push((set.controller.clone(), g.mean));
    }
    let curve = locoref_eval::plots::RobustnessCurve {
        transitions,
        grid_survival,
        c50,
        references: refs,
        ceilings: curves.ceilings.clone(),
        switches: curves.switches.clone(),
        title: run.display().to_string(),
    };
    for ext in ["png", "svg"] {
        let p = out.join(format!("robustness.{ext}"));
        locoref_eval::plots::plot_robustness_curve(&curve, &p).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// Falls of one logged iteration (from `falls`, or from the timeout fraction in older logs).
fn falls_of(s: &IterationStats) -> f64 {
    if s.falls > 0 || s.episodes == 0 {
        s.falls as f64
    } else {
        s.timeout_fraction
            .map_or(0.0, |tf| (s.episodes as f64 * (1.0 - tf)).round())
    }
}

/// Figures of iterations `part` of one run: falls per 1000 transitions and means of the
/// per-iteration diagnostics.
fn compare_window(part: &[IterationStats], batch: f64) -> serde_json::Value {
    let n = part.len().max(1) as f64;
    let mean = |f: &dyn Fn(&IterationStats) -> f64| part.iter().map(f).sum::<f64>() / n;
    let ev: Vec<f64> = part.iter().filter_map(|s| s.explained_variance).collect();
    serde_json::json!({
        "iterations": [part.first().map(|s| s.iteration), part.last().map(|s| s.iteration)],
        "falls_per_1000_transitions": 1000.0 * part.iter().map(falls_of).sum::<f64>() / (n * batch),
        "mean_reward": mean(&|s| s.mean_reward),
        "clip_fraction": mean(&|s| s.clip_fraction),
        "approx_kl": mean(&|s| s.approx_kl),
        "learning_rate": mean(&|s| s.learning_rate),
        "minibatch_steps": mean(&|s| s.minibatch_steps as f64),
        "explained_variance": (!ev.is_empty()).then(|| ev.iter().sum::<f64>() / ev.len() as f64),
        "timeout_fraction": episode_weighted(part, |s| s.timeout_fraction),
    })
}

/// `locoref compare-runs RUN...`: training runs side by side at equal transitions — a table
/// per window of iterations and per curriculum phase (falls per 1000 transitions, reward, clip
/// fraction, approximate KL, explained variance) and overlaid curves.
pub fn compare_runs(
    runs: &[PathBuf],
    out: &Path,
    window: usize,
    json: Option<&Path>,
) -> Result<(), String> {
    if runs.len() < 2 {
        return Err("compare-runs needs at least two run folders".into());
    }
    if window == 0 {
        return Err("--window must be at least 1".into());
    }
    let mut logs = Vec::new();
    let mut cfgs = Vec::new();
    for r in runs {
        let m = read_metrics(&r.join("metrics.jsonl"))?;
        if m.is_empty() {
            return Err(format!(
                "{}: metrics.jsonl has no iterations yet",
                r.display()
            ));
        }
        cfgs.push(LocorefConfig::load(&r.join("config.toml"))?);
        logs.push(m);
    }
    let batch = cfgs[0].train.batch_transitions();
    if let Some((r, c)) = runs
        .iter()
        .zip(&cfgs)
        .find(|(_, c)| c.train.batch_transitions() != batch)
    {
        return Err(format!(
            "{}: {} transitions per iteration, the first run {batch}: iterations would not be equal transitions",
            r.display(),
            c.train.batch_transitions()
        ));
    }
    let common = logs.iter().map(|l| l.len()).min().unwrap_or(0);
    let labels: Vec<String> = runs
        .iter()
        .map(|r| {
            r.file_name().map_or_else(
                || r.display().to_string(),
                |n| n.to_string_lossy().to_string(),
            )
        })
        .collect();
    let d = &cfgs[0].env.disturbance;
    let b = batch as f64;
    // windows of equal iterations, and the curriculum phases
    let mut windows = Vec::new();
    let mut start = 0;
    while start < common {
        let end = (start + window).min(common);
        let t_end = logs[0][end - 1].transitions;
        windows.push(serde_json::json!({
            "transitions_end": t_end,
            "ceiling": logs[0][end - 1].disturbance_ceiling,
            "runs": logs.iter().map(|l| compare_window(&l[start..end], b)).collect::<Vec<_>>(),
        }));
        start = end;
    }
    let mut phases = Vec::new();
    for (k, &c) in d.ceilings.iter().enumerate() {
        let idx: Vec<usize> = (0..common)
            .filter(|&i| logs[0][i].disturbance_ceiling == c)
            .collect();
        let (Some(&a), Some(&z)) = (idx.first(), idx.last()) else {
            continue;
        };
        let per_run: Vec<serde_json::Value> = logs
            .iter()
            .map(|l| {
                let part = &l[a..=z];
                let w = window.min(part.len());
                serde_json::json!({
                    "all": compare_window(part, b),
                    "first_window": compare_window(&part[..w], b),
                    "last_window": compare_window(&part[part.len() - w..], b),
                })
            })
            .collect();
        phases.push(serde_json::json!({
            "phase": k + 1,
            "ceiling": c,
            "iterations": [a + 1, z + 1],
            "transitions": [logs[0][a].transitions, logs[0][z].transitions],
            "runs": per_run,
        }));
    }
    let summary = serde_json::json!({
        "runs": runs.iter().map(|r| r.display().to_string()).collect::<Vec<_>>(),
        "labels": labels,
        "common_iterations": common,
        "transitions_per_iteration": batch,
        "windows": windows,
        "phases": phases,
    });
    // Markdown
    let f = |v: &serde_json::Value, k: &str, p: usize| {
        v[k].as_f64()
            .map_or("-".to_string(), |x| format!("{x:.p$}"))
    };
    let mut md = format!(
        "# Training runs compared at equal transitions\n\n{} iterations in common ({} transitions each).\n\n",
        common, batch
    );
    md.push_str("## Per curriculum phase\n\n| phase (ceiling) | iterations | run | falls/1k (all) | first window | last window | reward | clip fraction | approx KL | explained var. |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n");
    for ph in &phases {
        for (label, r) in labels
            .iter()
            .zip(ph["runs"].as_array().into_iter().flatten())
        {
            md.push_str(&format!(
                "| {} ({} m/s) | {}–{} | {label} | {} | {} | {} | {} | {} | {} | {} |\n",
                ph["phase"],
                ph["ceiling"],
                ph["iterations"][0],
                ph["iterations"][1],
                f(&r["all"], "falls_per_1000_transitions", 4),
                f(&r["first_window"], "falls_per_1000_transitions", 4),
                f(&r["last_window"], "falls_per_1000_transitions", 4),
                f(&r["all"], "mean_reward", 4),
                f(&r["all"], "clip_fraction", 3),
                f(&r["all"], "approx_kl", 4),
                f(&r["all"], "explained_variance", 3),
            ));
        }
    }
    md.push_str(&format!(
        "\n## Per {window} iterations\n\n| transitions (M) | ceiling |"
    ));
    for l in &labels {
        md.push_str(&format!(" {l}: falls/1k | reward | clip | EV |"));
    }
    md.push_str("\n|---:|---:|");
    for _ in &labels {
        md.push_str("---:|---:|---:|---:|");
    }
    md.push('\n');
    for w in &windows {
        md.push_str(&format!(
            "| {:.1} | {} |",
            w["transitions_end"].as_f64().unwrap_or(0.0) / 1e6,
            w["ceiling"]
        ));
        for r in w["runs"].as_array().into_iter().flatten() {
            md.push_str(&format!(
                " {} | {} | {} | {} |",
                f(r, "falls_per_1000_transitions", 4),
                f(r, "mean_reward", 4),
                f(r, "clip_fraction", 3),
                f(r, "explained_variance", 3)
            ));
        }
        md.push('\n');
    }
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    atomic_write(&out.join("comparison.md"), md.as_bytes())?;
    let text = serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())? + "\n";
    atomic_write(&out.join("comparison.json"), text.as_bytes())?;
    let cmp = locoref_eval::plots::TrainingComparison {
        runs: labels
            .iter()
            .zip(&logs)
            .map(|(label, l)| locoref_eval::plots::ComparedRun {
                label: label.clone(),
                transitions: l.iter().map(|s| s.transitions as f64).collect(),
                falls_per_1000: l.iter().map(|s| 1000.0 * falls_of(s) / b).collect(),
                mean_reward: l.iter().map(|s| s.mean_reward).collect(),
                clip_fraction: l.iter().map(|s| s.clip_fraction).collect(),
                explained_variance: l.iter().map(|s| s.explained_variance).collect(),
            })
            .collect(),
        switches: d.switch_transitions.iter().map(|&x| x as f64).collect(),
        ceilings: d.ceilings.clone(),
    };
    for ext in ["png", "svg"] {
        let p = out.join(format!("training-comparison.{ext}"));
        locoref_eval::plots::plot_training_comparison(&cmp, &p).map_err(|e| e.to_string())?;
    }
    print!("{md}");
    println!(
        "wrote {}/comparison.{{md,json}} and training-comparison.{{png,svg}}",
        out.display()
    );
    if let Some(p) = json {
        crate::write_json_atomic(p, &summary)?;
    }
    Ok(())
}
