//! Training runs as figures and tables: the training curves of a run (Fig. 3 layout), its
//! robustness-vs-transitions curve, and runs compared at equal transitions (what `locoref
//! plot` and `locoref compare-runs` write).

use crate::{io, plots, EvalError};
use locoref_rl::run::{episode_weighted, read_metrics};
use locoref_rl::IterationStats;
use locoref_rl::LocorefConfig;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    io::atomic_write(path, bytes)
}

/// The training curves (Fig. 3) of one run folder, titled `title`, and the iterations whose
/// episode length and timeout fraction are left out ([`staggered_iterations`]).
fn load_training_curves(
    run: &Path,
    title: String,
) -> Result<(plots::TrainingCurves, Staggered), EvalError> {
    let metrics = read_metrics(&run.join("metrics.jsonl"))?;
    if metrics.is_empty() {
        return Err(EvalError::from(format!(
            "{}: metrics.jsonl has no iterations yet",
            run.display()
        )));
    }
    let cfg = LocorefConfig::load(&run.join("config.toml"))?;
    let staggered = staggered_iterations(&metrics, &cfg);
    let ended = |s: &IterationStats| !staggered.iterations.contains(&s.iteration);
    let curves = plots::TrainingCurves {
        transitions: metrics.iter().map(|s| s.transitions as f64).collect(),
        episode_length_s: metrics
            .iter()
            .map(|s| {
                s.mean_episode_length
                    .filter(|_| ended(s))
                    .map(|l| l * cfg.env.ticks_per_step as f64 * cfg.controller.gait.dt)
            })
            .collect(),
        timeout_fraction: metrics
            .iter()
            .map(|s| s.timeout_fraction.filter(|_| ended(s)))
            .collect(),
        mean_reward: metrics.iter().map(|s| s.mean_reward).collect(),
        falls_per_1000: metrics
            .iter()
            .map(|s| {
                // logs written before the field: falls over the iteration's transitions
                let batch = (cfg.train.batch_transitions() as f64).max(1.0);
                1000.0 * falls_of(s) / batch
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
        title,
    };
    Ok((curves, staggered))
}

/// The iterations (by number) whose ended episodes may include episodes that began part-way
/// through their time limit: with `env.random_initial_time`, every start of the pool (the
/// run's first iteration, and each resume, which starts fresh episodes) staggers the first
/// episodes, and those end within `time_limit` of the start, after fewer steps than they
/// count as — a timeout after a few steps. Their mean length and timeout fraction are not the
/// policy's (Fig. 3 leaves them out). A start is the run's first iteration or one whose mean
/// length is below what its timeouts alone require (an episode begun at its start times out
/// after exactly `time_limit`); it and the next iterations up to `time_limit` of rollout are
/// marked.
fn staggered_iterations(metrics: &[IterationStats], cfg: &LocorefConfig) -> Staggered {
    let mut marked = Staggered::default();
    if !cfg.env.random_initial_time {
        return marked;
    }
    let step_s = cfg.env.ticks_per_step as f64 * cfg.controller.gait.dt;
    let limit_steps = (cfg.env.time_limit / step_s).round();
    let span = (limit_steps / cfg.train.rollout_steps.max(1) as f64).ceil() as u64;
    let mut until = 0;
    for s in metrics {
        let short = match (s.mean_episode_length, s.timeout_fraction) {
            (Some(len), Some(f)) => len < f * limit_steps - 1.0,
            _ => false,
        };
        if s.iteration > until && (s.iteration == 1 || short) {
            until = s.iteration + span - 1;
            marked.starts.push(s.iteration);
        }
        if s.iteration <= until {
            marked.iterations.insert(s.iteration);
        }
    }
    marked
}

/// What [`staggered_iterations`] finds in a run's log.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Staggered {
    /// The first iteration of each pool start found.
    pub starts: Vec<u64>,
    /// The iterations left out of the episode panels (each start's and those after it).
    pub iterations: BTreeSet<u64>,
}

/// A run's folder name (its label in figures of several runs).
fn run_label(run: &Path) -> String {
    run.file_name().map_or_else(
        || run.display().to_string(),
        |n| n.to_string_lossy().to_string(),
    )
}

/// `locoref plot RUN`: training curves (Fig. 3 layout) as PNG and SVG in the run folder (or
/// `out`), and the robustness curve if the run has progress evaluations.
pub fn plot_run(
    run: &Path,
    out: Option<&Path>,
    references: &[PathBuf],
) -> Result<RunsPlot, EvalError> {
    let (curves, staggered) = load_training_curves(run, run.display().to_string())?;
    let out = out.unwrap_or(run);
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let mut result = RunsPlot {
        staggered: vec![(run.to_path_buf(), staggered)],
        ..RunsPlot::default()
    };
    let written = &mut result.written;
    for ext in ["png", "svg"] {
        let p = out.join(format!("training.{ext}"));
        plots::plot_training_curves(&curves, &p).map_err(|e| e.to_string())?;
        written.push(p);
    }
    let refs = reference_scores(references)?;
    match load_progress(run, &curves)? {
        Some(mut curve) => {
            curve.references = refs;
            for ext in ["png", "svg"] {
                let p = out.join(format!("robustness.{ext}"));
                plots::plot_robustness_curve(&curve, &p).map_err(|e| e.to_string())?;
                written.push(p);
            }
        }
        None if !references.is_empty() => {
            return Err(EvalError::setting(
                "references",
                format!(
                    "they are drawn on the robustness curve, but {} has no progress.json \
                     (progress evaluations are made by `locoref reproduce`)",
                    run.display()
                ),
            ))
        }
        None => {}
    }
    Ok(result)
}

/// Figures of several runs (the paper's three seeds), written by `locoref plot RUN RUN ...
/// --out DIR`.
#[derive(Debug, Clone, Default)]
pub struct RunsPlot {
    /// The files written.
    pub written: Vec<PathBuf>,
    /// Runs left out of the robustness figure because they have no progress evaluation yet.
    pub without_progress: Vec<PathBuf>,
    /// Per run, the iterations whose episode length and timeout fraction Fig. 3 leaves out:
    /// those in which the staggered first episodes of a pool start (the run's start, each
    /// resume) end.
    pub staggered: Vec<(PathBuf, Staggered)>,
}

impl RunsPlot {
    /// One line per run with iterations left out of the episode panels: how many, after how
    /// many pool starts (first iterations named).
    pub fn staggered_text(&self) -> String {
        let mut out = String::new();
        for (run, st) in &self.staggered {
            if st.iterations.is_empty() {
                continue;
            }
            let v: Vec<u64> = st.iterations.iter().copied().collect();
            out.push_str(&format!(
                "{}: episode length and timeout fraction of {} iteration(s) left out, where the \
                 staggered first episodes of {} pool start(s) end (iterations {})\n",
                run.display(),
                v.len(),
                st.starts.len(),
                ranges_text(&v)
            ));
        }
        out
    }
}

/// `locoref plot RUN RUN ... --out DIR`: Fig. 3 with one curve per run (`training.{png,svg}`)
/// and, for the runs with progress evaluations, their robustness curves in one figure with
/// the mean across runs (`robustness.{png,svg}`). Each run is labelled by its folder name; the
/// curriculum shaded is the first run's.
pub fn plot_runs(
    runs: &[PathBuf],
    out: &Path,
    references: &[PathBuf],
) -> Result<RunsPlot, EvalError> {
    if runs.is_empty() {
        return Err("plot needs at least one run folder".into());
    }
    let mut curves = Vec::new();
    let mut result = RunsPlot::default();
    for r in runs {
        let (c, staggered) = load_training_curves(r, run_label(r))?;
        curves.push(c);
        result.staggered.push((r.clone(), staggered));
    }
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let set = plots::TrainingCurvesSet {
        title: runs_title(&curves.iter().map(|c| c.title.clone()).collect::<Vec<_>>()),
        runs: curves,
    };
    for ext in ["png", "svg"] {
        let p = out.join(format!("training.{ext}"));
        plots::plot_training_curves_set(&set, &p).map_err(|e| e.to_string())?;
        result.written.push(p);
    }
    let mut progress = Vec::new();
    for (r, c) in runs.iter().zip(&set.runs) {
        match load_progress(r, c)? {
            Some(p) => progress.push(p),
            None => result.without_progress.push(r.clone()),
        }
    }
    if progress.is_empty() {
        if !references.is_empty() {
            return Err(EvalError::setting(
                "references",
                "they are drawn on the robustness curve, but none of the runs has a progress.json \
                 with evaluations (progress evaluations are made by `locoref reproduce`)",
            ));
        }
        return Ok(result);
    }
    let first = &set.runs[0];
    let rset = plots::RobustnessCurveSet {
        title: runs_title(&progress.iter().map(|c| c.title.clone()).collect::<Vec<_>>()),
        runs: progress,
        references: reference_scores(references)?,
        ceilings: first.ceilings.clone(),
        switches: first.switches.clone(),
    };
    for ext in ["png", "svg"] {
        let p = out.join(format!("robustness.{ext}"));
        plots::plot_robustness_curve_set(&rset, &p).map_err(|e| e.to_string())?;
        result.written.push(p);
    }
    Ok(result)
}

/// Title of a figure of several runs: the run's label for one, else "N runs".
fn runs_title(labels: &[String]) -> String {
    match labels {
        [one] => one.clone(),
        _ => format!("{} runs", labels.len()),
    }
}

/// The grid survival of each reference eval folder (controller name, %).
fn reference_scores(references: &[PathBuf]) -> Result<Vec<(String, f64)>, EvalError> {
    let mut refs = Vec::new();
    for dir in references {
        let set = crate::report::load_result_set(dir).map_err(|e| e.to_string())?;
        let g = set.grid_score().map_err(|e| e.to_string())?;
        refs.push((set.controller.clone(), g.mean));
    }
    Ok(refs)
}

/// The robustness-vs-transitions curve of a run from its progress evaluations
/// (`progress.json`, written by `locoref reproduce`), titled and shaded like `curves`; `None`
/// when the run has none yet. References are left empty.
fn load_progress(
    run: &Path,
    curves: &plots::TrainingCurves,
) -> Result<Option<plots::RobustnessCurve>, EvalError> {
    let path = run.join("progress.json");
    if !path.exists() {
        return Ok(None);
    }
    let rows: Vec<serde_json::Value> = serde_json::from_str(&crate::io::read_text(
        &path,
        "training progress file",
        locoref_io::MAX_JSON_FILE_BYTES,
    )?)
    .map_err(|e| format!("{}: {e}", path.display()))?;
    if rows.is_empty() {
        return Ok(None);
    }
    let num = |r: &serde_json::Value, k: &str| -> Result<f64, EvalError> {
        r[k].as_f64().ok_or_else(|| {
            EvalError::from(format!("{}: a row lacks the number `{k}`", path.display()))
        })
    };
    let mut transitions = Vec::new();
    let mut grid_survival = Vec::new();
    for r in &rows {
        transitions.push(num(r, "transitions")?);
        grid_survival.push(num(r, "grid_survival_percent")?);
    }
    let c50 = crate::Direction::ALL
        .iter()
        .map(|d| {
            let v = rows.iter().map(|r| r["c50"][d.name()].as_f64()).collect();
            (*d, v)
        })
        .collect();
    Ok(Some(plots::RobustnessCurve {
        transitions,
        grid_survival,
        c50,
        references: Vec::new(),
        ceilings: curves.ceilings.clone(),
        switches: curves.switches.clone(),
        title: curves.title.clone(),
    }))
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

/// Sorted numbers as ranges: [3, 4, 5, 9] → "3–5, 9".
fn ranges_text(v: &[u64]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < v.len() {
        let mut e = k;
        while e + 1 < v.len() && v[e + 1] == v[e] + 1 {
            e += 1;
        }
        parts.push(if e == k {
            v[k].to_string()
        } else {
            format!("{}–{}", v[k], v[e])
        });
        k = e + 1;
    }
    parts.join(", ")
}

/// `locoref compare-runs RUN...`: training runs side by side at equal transitions — a table
/// per window of iterations and per curriculum phase (falls per 1000 transitions, reward, clip
/// fraction, approximate KL, explained variance) and overlaid curves, written to `out`
/// (comparison.{md,json}, training-comparison.{png,svg}); returns the Markdown and the figures.
pub fn compare_runs(
    runs: &[PathBuf],
    out: &Path,
    window: usize,
) -> Result<(String, serde_json::Value), EvalError> {
    if runs.len() < 2 {
        return Err("compare-runs needs at least two run folders".into());
    }
    if window == 0 {
        return Err(EvalError::setting("window", "must be at least 1"));
    }
    let (logs, cfgs) = load_runs(runs)?;
    let batch = cfgs[0].train.batch_transitions();
    let al = align_iterations(&logs);
    let labels: Vec<String> = runs.iter().map(|r| run_label(r)).collect();
    let d = &cfgs[0].env.disturbance;
    let b = batch as f64;
    let windows = window_rows(&al.aligned, window, b);
    let phases = phase_rows(&al, &d.ceilings, window, b);
    let summary = serde_json::json!({
        "runs": runs.iter().map(|r| r.display().to_string()).collect::<Vec<_>>(),
        "labels": labels,
        "common_iterations": al.iterations.len(),
        "missing_iterations": al.missing,
        "transitions_per_iteration": batch,
        "windows": windows,
        "phases": phases,
    });
    let md = comparison_markdown(&labels, &al, &phases, &windows, batch, window);
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    atomic_write(&out.join("comparison.md"), md.as_bytes())?;
    let text = serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())? + "\n";
    atomic_write(&out.join("comparison.json"), text.as_bytes())?;
    let cmp = plots::TrainingComparison {
        runs: labels
            .iter()
            .zip(&logs)
            .map(|(label, l)| plots::ComparedRun {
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
        plots::plot_training_comparison(&cmp, &p).map_err(|e| e.to_string())?;
    }
    Ok((md, summary))
}

/// Each run's metrics log and configuration; every run must have logged an iteration and
/// use the first run's transitions per iteration (so equal iterations are equal transitions).
fn load_runs(
    runs: &[PathBuf],
) -> Result<(Vec<Vec<IterationStats>>, Vec<LocorefConfig>), EvalError> {
    let mut logs = Vec::new();
    let mut cfgs = Vec::new();
    for r in runs {
        let m = read_metrics(&r.join("metrics.jsonl"))?;
        if m.is_empty() {
            return Err(EvalError::from(format!(
                "{}: metrics.jsonl has no iterations yet",
                r.display()
            )));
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
        return Err(EvalError::from(format!(
            "{}: {} transitions per iteration, the first run {batch}: iterations would not be equal transitions",
            r.display(),
            c.train.batch_transitions()
        )));
    }
    Ok((logs, cfgs))
}

/// The iterations every run logged, each run's rows at them, and what each run lacks.
struct Aligned {
    /// Iteration numbers common to every run, ascending.
    iterations: Vec<u64>,
    /// Per run: its rows at `iterations`.
    aligned: Vec<Vec<IterationStats>>,
    /// Per run: the iterations it lacks up to the last common one.
    missing: Vec<Vec<u64>>,
}

/// Matches the runs' logs by iteration number (a log can lack some: one rewritten under its
/// running job); a number logged twice counts once, its last line.
fn align_iterations(logs: &[Vec<IterationStats>]) -> Aligned {
    let by_iteration: Vec<BTreeMap<u64, &IterationStats>> = logs
        .iter()
        .map(|l| l.iter().map(|s| (s.iteration, s)).collect())
        .collect();
    let common_its: Vec<u64> = by_iteration[0]
        .keys()
        .copied()
        .filter(|i| by_iteration[1..].iter().all(|m| m.contains_key(i)))
        .collect();
    let last_common = common_its.last().copied().unwrap_or(0);
    // iterations a run lacks up to the last common one
    let missing: Vec<Vec<u64>> = by_iteration
        .iter()
        .map(|m| {
            (1..=last_common)
                .filter(|i| !m.contains_key(i))
                .collect::<Vec<u64>>()
        })
        .collect();
    let aligned: Vec<Vec<IterationStats>> = by_iteration
        .iter()
        .map(|m| common_its.iter().map(|i| m[i].clone()).collect())
        .collect();
    Aligned {
        iterations: common_its,
        aligned,
        missing,
    }
}

/// Rows of equal iterations, `window` at a time.
fn window_rows(aligned: &[Vec<IterationStats>], window: usize, b: f64) -> Vec<serde_json::Value> {
    let common = aligned[0].len();
    let mut windows = Vec::new();
    let mut start = 0;
    while start < common {
        let end = (start + window).min(common);
        let t_end = aligned[0][end - 1].transitions;
        windows.push(serde_json::json!({
            "transitions_end": t_end,
            "ceiling": aligned[0][end - 1].disturbance_ceiling,
            "runs": aligned.iter().map(|l| compare_window(&l[start..end], b)).collect::<Vec<_>>(),
        }));
        start = end;
    }
    windows
}

/// One row per curriculum phase (disturbance ceiling): the whole phase, its first and its last
/// window.
fn phase_rows(al: &Aligned, ceilings: &[f64], window: usize, b: f64) -> Vec<serde_json::Value> {
    let (aligned, common_its) = (&al.aligned, &al.iterations);
    let common = common_its.len();
    let mut phases = Vec::new();
    for (k, &c) in ceilings.iter().enumerate() {
        let idx: Vec<usize> = (0..common)
            .filter(|&i| aligned[0][i].disturbance_ceiling == c)
            .collect();
        let (Some(&a), Some(&z)) = (idx.first(), idx.last()) else {
            continue;
        };
        let per_run: Vec<serde_json::Value> = aligned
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
            "iterations": [common_its[a], common_its[z]],
            "transitions": [aligned[0][a].transitions, aligned[0][z].transitions],
            "runs": per_run,
        }));
    }
    phases
}

/// comparison.md: per curriculum phase, then per window of iterations.
fn comparison_markdown(
    labels: &[String],
    al: &Aligned,
    phases: &[serde_json::Value],
    windows: &[serde_json::Value],
    batch: usize,
    window: usize,
) -> String {
    let (common, missing) = (al.iterations.len(), &al.missing);
    let f = |v: &serde_json::Value, k: &str, p: usize| {
        v[k].as_f64()
            .map_or("-".to_string(), |x| format!("{x:.p$}"))
    };
    let mut md = format!(
        "# Training runs compared at equal transitions\n\n{} iterations in common ({} transitions each).\n\n",
        common, batch
    );
    for (label, m) in labels.iter().zip(missing) {
        if !m.is_empty() {
            md.push_str(&format!(
                "{} lacks iteration(s) {} of its log: left out of every run's rows here (the figure draws each log as it is).\n\n",
                crate::report::md_text(label),
                ranges_text(m)
            ));
        }
    }
    md.push_str("## Per curriculum phase\n\n| phase (ceiling) | iterations | run | falls/1k (all) | first window | last window | reward | clip fraction | approx KL | explained var. |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n");
    for ph in phases {
        for (label, r) in labels
            .iter()
            .zip(ph["runs"].as_array().into_iter().flatten())
        {
            md.push_str(&format!(
                "| {} ({} m/s) | {}–{} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                ph["phase"],
                ph["ceiling"],
                ph["iterations"][0],
                ph["iterations"][1],
                crate::report::md_text(label),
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
    for l in labels {
        md.push_str(&format!(
            " {}: falls/1k | reward | clip | EV |",
            crate::report::md_text(l)
        ));
    }
    md.push_str("\n|---:|---:|");
    for _ in labels {
        md.push_str("---:|---:|---:|---:|");
    }
    md.push('\n');
    for w in windows {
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
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn iteration(k: u64, len: Option<f64>, timeout: Option<f64>) -> IterationStats {
        IterationStats {
            iteration: k,
            transitions: 131_072 * k,
            mean_episode_length: len,
            timeout_fraction: timeout,
            ..Default::default()
        }
    }

    #[test]
    fn pool_starts_mark_the_iterations_their_staggered_episodes_end_in() {
        // 20 s limit at 100 Hz: 2000 steps; 512 steps per rollout: four iterations per start
        let mut cfg = LocorefConfig::default();
        cfg.sim.env.time_limit = 20.0;
        cfg.sim.env.ticks_per_step = 5;
        cfg.sim.controller.gait.dt = 0.002;
        cfg.train.rollout_steps = 512;
        cfg.sim.env.random_initial_time = true;
        let mut log: Vec<_> = (1..=20)
            .map(|k| iteration(k, Some(1700.0), Some(0.7)))
            .collect();
        // a resume at 11: timeouts after a few hundred steps (seed 2's iteration 231)
        log[10] = iteration(11, Some(276.0), Some(0.83));
        // all timeouts at exactly the limit, and an iteration in which nothing ended: no start
        log[16] = iteration(17, Some(2000.0), Some(1.0));
        log[17] = iteration(18, None, None);
        // a log lacking iteration 2 still marks 3 and 4
        log.remove(1);
        let st = staggered_iterations(&log, &cfg);
        assert_eq!(st.starts, [1, 11]);
        let marked: Vec<u64> = st.iterations.into_iter().collect();
        assert_eq!(marked, [1, 3, 4, 11, 12, 13, 14]);
        // just below the timeouts' bound (by more than a step): a start
        log[16] = iteration(18, Some(1998.5), Some(1.0));
        let marked: Vec<u64> = staggered_iterations(&log, &cfg)
            .iterations
            .into_iter()
            .collect();
        assert_eq!(marked, [1, 3, 4, 11, 12, 13, 14, 18, 19, 20]);
        // a longer rollout covers the limit in fewer iterations
        cfg.train.rollout_steps = 1000;
        let marked: Vec<u64> = staggered_iterations(&log, &cfg)
            .iterations
            .into_iter()
            .collect();
        assert_eq!(marked, [1, 11, 12, 18, 19]);
        // without staggered starts nothing is left out
        cfg.sim.env.random_initial_time = false;
        assert_eq!(staggered_iterations(&log, &cfg), Staggered::default());
    }
}
