//! `locoref report`: result folders side by side, written as comparison.{md,json} and
//! figures.

use super::*;

/// The side-by-side comparison of result folders (or results.json files) as Markdown and as
/// JSON with plain keys ([`report::compare_json`]; duration sweeps: their sweep.json
/// contents); with `out`, also written there as comparison.md and comparison.json with the
/// survival and c50-delta figures.
pub fn compare_results(
    paths: &[PathBuf],
    out: Option<&Path>,
) -> Result<(String, serde_json::Value), EvalError> {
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
        .map(|p| report::load_result_set(p))
        .collect::<Result<_, _>>()?;
    let mut md = report::compare(&sets)?;
    let mut json = report::compare_json(&sets)?;
    // the sets' undisturbed trials (nominal.json, where the evaluation ran any): the speed a
    // controller tracks, beside how often it survives
    let mut nominal = Vec::new();
    for p in paths {
        let f = p.join(report::NOMINAL_FILE);
        if f.exists() {
            nominal.extend(report::read_nominal_json(&f)?);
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
            plots::plot_survival_curves(&sets, &dir.join(format!("survival.{ext}")))?;
            if sets.len() > 1 {
                plots::plot_c50_deltas(
                    &sets[0],
                    &sets[1..],
                    &dir.join(format!("c50_delta.{ext}")),
                )?;
            }
            if sets.iter().all(has_polar) {
                plots::plot_c50_polar(&sets, &dir.join(format!("c50_polar.{ext}")))?;
            }
            if sets.iter().any(has_recovery) {
                plots::plot_recovery(&sets, &dir.join(format!("recovery.{ext}")))?;
            }
        }
    }
    Ok((md, json))
}

/// Writes comparison.md and comparison.json into `dir` (atomically).
pub(super) fn write_comparison(
    dir: &Path,
    md: &str,
    json: &serde_json::Value,
) -> Result<(), EvalError> {
    io::create_dir_all(dir)?;
    io::atomic_write(&dir.join("comparison.md"), md.as_bytes())?;
    let mut text = serde_json::to_string_pretty(json).map_err(|e| e.to_string())?;
    text.push('\n');
    io::atomic_write(&dir.join("comparison.json"), text.as_bytes())
}

/// Whether a set's directions call for the polar c50 figure: three or more horizontal pushes,
/// not only the paper's six.
pub(super) fn has_polar(set: &ResultSet) -> bool {
    let dirs = set.directions();
    dirs.iter().filter(|d| d.heading_deg().is_some()).count() >= 3
        && dirs.iter().any(|d| !d.is_paper())
}

/// Whether a set measured recovery in some cell.
pub(super) fn has_recovery(set: &ResultSet) -> bool {
    set.instances
        .iter()
        .flat_map(|i| i.cells.iter().chain(&i.undisturbed))
        .any(|c| c.recovery.is_some())
}
