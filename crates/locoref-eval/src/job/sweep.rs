//! Push-duration sweeps: one evaluation per force-pulse duration, the sweep summary
//! (`sweep.json`) and its comparison across result sets.

use super::*;

/// Folder of one pulse duration inside a duration sweep's output folder: `duration-0.200`.
pub fn duration_dir(duration: f64) -> String {
    format!("duration-{duration:.3}")
}

/// File of a duration sweep's summary inside its output folder.
pub const SWEEP_FILE: &str = "sweep.json";

/// Why a duration sweep refuses rotational kicks.
const SWEEP_NOT_ANGULAR: &str =
    "a duration sweep runs force pulses; it cannot be combined with the angular-jump disturbance";

/// Checks the pulse durations of a sweep: positive, finite, at least one tick apart.
pub fn check_durations(durations: &[f64]) -> Result<(), EvalError> {
    for (i, &d) in durations.iter().enumerate() {
        if !(d.is_finite() && d > 0.0) {
            return Err(EvalError::setting(
                "durations",
                format!("{d} is not a positive pulse duration in seconds"),
            ));
        }
        if durations[..i]
            .iter()
            .any(|&o| duration_dir(o) == duration_dir(d))
        {
            return Err(EvalError::setting(
                "durations",
                format!("{d} s is listed twice"),
            ));
        }
    }
    Ok(())
}

/// The disturbance mode of a job with pulse `durations`: `mode` without a sweep; force pulses
/// for a sweep (from the default velocity jump or force pulse; a rotational kick is refused).
pub fn sweep_disturbance(
    mode: DisturbanceMode,
    durations: &[f64],
) -> Result<DisturbanceMode, EvalError> {
    if durations.is_empty() {
        return Ok(mode);
    }
    check_durations(durations)?;
    match mode {
        DisturbanceMode::AngularJump => Err(EvalError::setting("durations", SWEEP_NOT_ANGULAR)),
        DisturbanceMode::VelocityJump | DisturbanceMode::ForcePulse => {
            Ok(DisturbanceMode::ForcePulse)
        }
    }
}

/// One evaluation per pulse duration (each a complete eval folder, sharded, cached and
/// resumable like any), then `sweep.json`, `report.md` and the c50-against-duration figure.
pub(super) fn run_duration_sweep(
    job: &EvalJob,
    on_event: &(dyn Fn(&EvalEvent) + Sync),
) -> Result<EvalOutcome, EvalError> {
    check_durations(&job.durations)?;
    if job.disturbance == DisturbanceMode::AngularJump {
        return Err(EvalError::setting("durations", SWEEP_NOT_ANGULAR));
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
pub fn read_sweep(dir: &Path) -> Result<(SweepSummary, Vec<(f64, ResultSet)>), EvalError> {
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
        .map(|p| Ok((p.duration, report::load_result_set(&dir.join(&p.dir))?)))
        .collect::<Result<Vec<_>, EvalError>>()?;
    Ok((summary, sets))
}

/// The c50-against-duration table of sweeps (Markdown).
pub(super) fn sweep_markdown(
    sweeps: &[(String, Vec<(f64, ResultSet)>)],
) -> Result<String, EvalError> {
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
                set.grid_score()?.format(2)
            ));
            for &d in &dirs {
                let c = set.c50(d)?;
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

pub(super) fn write_sweep_outputs(
    out: &Path,
    done: Vec<(f64, ResultSet)>,
    wall_s: f64,
) -> Result<EvalOutcome, EvalError> {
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
            grid_survival_percent: set.grid_score()?.mean,
            c50: set.c50_by_direction()?,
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
    io::atomic_write(&out.join(report::REPORT_FILE), md.as_bytes())?;
    let fig: Vec<plots::DurationSweep> = sweeps
        .into_iter()
        .map(|(name, points)| plots::DurationSweep { name, points })
        .collect();
    for ext in ["png", "svg"] {
        plots::plot_c50_durations(&fig, &out.join(format!("c50_duration.{ext}")))?;
    }
    Ok(EvalOutcome::Sweep {
        summary: value,
        report_md: md,
        wall_s,
        out: out.to_path_buf(),
    })
}

/// Duration sweeps side by side: c50 against duration per direction (comparison.md) and
/// one line per sweep in c50_duration.{png,svg}.
pub(super) fn compare_sweeps(
    paths: &[PathBuf],
    out: Option<&Path>,
) -> Result<(String, serde_json::Value), EvalError> {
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
            plots::plot_c50_durations(&fig, &dir.join(format!("c50_duration.{ext}")))?;
        }
    }
    Ok((md, json))
}
