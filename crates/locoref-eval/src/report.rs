//! Results files (JSON, CSV) and Markdown reports (Table IV, c50, per-direction survival).

use crate::grid::{magnitude_key, Direction};
use crate::io::{atomic_write, create_dir_all, read_to_string};
use crate::runner::InstanceResults;
use crate::stats::{
    c50_deltas, full_survival_through, grid_score, instance_c50, nominal_means, DirectionC50,
    MeanSd, NominalRecord, ResultSet, C50,
};
use crate::EvalError;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Format tag of results files.
pub const RESULTS_FORMAT: &str = "locoref-eval-results-v1";
/// File name of the results JSON inside a results folder.
pub const RESULTS_FILE: &str = "results.json";
/// File name of the results CSV inside a results folder.
pub const RESULTS_CSV: &str = "results.csv";
/// File name of the Markdown report inside a results folder.
pub const REPORT_FILE: &str = "report.md";
/// File of a results folder with its nominal (undisturbed full-trajectory) episodes.
pub const NOMINAL_FILE: &str = "nominal.json";

/// Derived numbers written next to the raw data for readers that do not recompute them.
#[derive(Debug, Serialize)]
struct Summary {
    grid_score: MeanSd,
    grid_scores: Vec<f64>,
    c50: Vec<crate::stats::DirectionC50>,
    undisturbed: Option<MeanSd>,
}

#[derive(Serialize)]
struct ResultsOut<'a> {
    format: &'static str,
    controller: &'a str,
    summary: Summary,
    instances: &'a [InstanceResults],
}

#[derive(Deserialize)]
struct ResultsIn {
    format: String,
    controller: String,
    instances: Vec<InstanceResults>,
}

/// The results JSON of a set: format tag, controller, a derived `summary`, and every instance's cells.
pub fn results_json(set: &ResultSet) -> Result<String, EvalError> {
    let out = ResultsOut {
        format: RESULTS_FORMAT,
        controller: &set.controller,
        summary: Summary {
            grid_score: set.grid_score()?,
            grid_scores: set.grid_scores(),
            c50: set.c50_by_direction()?,
            undisturbed: set.undisturbed_survival(),
        },
        instances: &set.instances,
    };
    serde_json::to_string_pretty(&out).map_err(|e| EvalError::InvalidResults {
        path: None,
        field: "instances".into(),
        reason: format!("cannot serialise: {e}"),
    })
}

/// Parses and validates a results JSON (`summary` is ignored and recomputed on demand).
pub fn parse_results_json(text: &str, path: Option<&Path>) -> Result<ResultSet, EvalError> {
    let path_buf = path.map(Path::to_path_buf);
    let bad = |field: String, reason: String| EvalError::InvalidResults {
        path: path_buf.clone(),
        field,
        reason,
    };
    let raw: ResultsIn = serde_json::from_str(text).map_err(|e| {
        bad(
            format!("line {} column {}", e.line(), e.column()),
            e.to_string(),
        )
    })?;
    if raw.format != RESULTS_FORMAT {
        return Err(bad(
            "format".into(),
            format!("is `{}`, expected `{RESULTS_FORMAT}`", raw.format),
        ));
    }
    for (k, inst) in raw.instances.iter().enumerate() {
        inst.validate(&format!("instances[{k}]"))
            .map_err(|e| e.with_path(path))?;
    }
    let set = ResultSet::new(raw.controller, raw.instances);
    set.check_consistent()
        .map_err(|e| bad("instances".into(), e.to_string()))?;
    Ok(set)
}

/// Writes the results JSON atomically.
pub fn write_results_json(set: &ResultSet, path: &Path) -> Result<(), EvalError> {
    atomic_write(path, results_json(set)?.as_bytes())
}

/// Reads and validates a results JSON, naming the file in every error.
pub fn read_results_json(path: &Path) -> Result<ResultSet, EvalError> {
    parse_results_json(&read_to_string(path)?, Some(path))
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// CSV with one row per instance × cell (kind = grid, undisturbed or extension).
pub fn results_csv(set: &ResultSet) -> String {
    let mut out = String::from(
        "controller,instance,base_seed,kind,direction,magnitude,episodes,survived,survival_pct\n",
    );
    for inst in &set.instances {
        let rows = inst
            .cells
            .iter()
            .map(|c| ("grid", c))
            .chain(inst.undisturbed.iter().map(|c| ("undisturbed", c)))
            .chain(inst.extension.iter().map(|c| ("extension", c)));
        for (kind, c) in rows {
            let _ = writeln!(
                out,
                "{},{},{},{kind},{},{},{},{},{}",
                csv_field(&set.controller),
                csv_field(&inst.instance),
                inst.base_seed,
                c.direction
                    .map_or_else(|| "none".to_string(), Direction::name),
                c.magnitude,
                c.episodes,
                c.survived,
                c.survival_pct
            );
        }
    }
    out
}

/// Writes the CSV atomically.
pub fn write_results_csv(set: &ResultSet, path: &Path) -> Result<(), EvalError> {
    atomic_write(path, results_csv(set).as_bytes())
}

/// Writes `results.json`, `results.csv` and `report.md` into `dir` (created if needed).
pub fn save_result_set(set: &ResultSet, dir: &Path) -> Result<(), EvalError> {
    create_dir_all(dir)?;
    write_results_json(set, &dir.join(RESULTS_FILE))?;
    write_results_csv(set, &dir.join(RESULTS_CSV))?;
    atomic_write(&dir.join(REPORT_FILE), markdown_report(set)?.as_bytes())
}

/// Loads a result set from a results folder (its `results.json`) or from a JSON file path.
pub fn load_result_set(path: &Path) -> Result<ResultSet, EvalError> {
    let file: PathBuf = if path.is_dir() {
        path.join(RESULTS_FILE)
    } else {
        path.to_path_buf()
    };
    read_results_json(&file)
}

/// Formats a magnitude with one decimal when that is exact, else up to three.
pub fn format_magnitude(m: f64) -> String {
    if magnitude_key(m) % 100 == 0 {
        format!("{m:.1}")
    } else if magnitude_key(m) % 10 == 0 {
        format!("{m:.2}")
    } else {
        format!("{m:.3}")
    }
}

/// Formats a c50: "4.19", or "> 5.0" when right-censored at 5.0 m/s.
pub fn format_c50(c: &C50) -> String {
    if c.censored {
        format!("> {}", format_magnitude(c.value))
    } else {
        format!("{:.2}", c.value)
    }
}

/// A name from the data (a controller, an instance) as literal Markdown text: `\`, `|`, `[`,
/// `]` and `` ` `` are escaped and `<`, `>` become entities, so a name can neither end a table
/// cell nor become a link, code or HTML.
pub fn md_text(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    for c in name.chars() {
        match c {
            '\\' | '|' | '[' | ']' | '`' => {
                out.push('\\');
                out.push(c);
            }
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '\n' | '\r' => out.push(' '),
            _ => out.push(c),
        }
    }
    out
}

fn table(out: &mut String, header: &[String], rows: &[Vec<String>]) {
    let _ = writeln!(out, "| {} |", header.join(" | "));
    let seps: Vec<&str> = header
        .iter()
        .enumerate()
        .map(|(i, _)| if i == 0 { "---" } else { "---:" })
        .collect();
    let _ = writeln!(out, "| {} |", seps.join(" | "));
    for r in rows {
        let _ = writeln!(out, "| {} |", r.join(" | "));
    }
    out.push('\n');
}

fn grid_description(set: &ResultSet) -> String {
    let Some(first) = set.instances.first() else {
        return "no instances".into();
    };
    let g = &first.grid;
    let mags = &g.magnitudes;
    format!(
        "{} directions × {} magnitudes ({}–{} {}) = {} cells, {} episodes per cell and instance",
        g.directions.len(),
        mags.len(),
        format_magnitude(mags[0]),
        format_magnitude(*mags.last().expect("validated non-empty")),
        magnitude_unit(&g.directions),
        g.num_grid_cells(),
        g.episodes_per_cell
    )
}

/// The directions of the report's columns: the paper's six when every set ran only those
/// (the paper's tables, unchanged), else every set's directions in order of first appearance.
pub fn table_directions(sets: &[ResultSet]) -> Vec<Direction> {
    let mut dirs: Vec<Direction> = Vec::new();
    for s in sets {
        for d in s.directions() {
            if !dirs.contains(&d) {
                dirs.push(d);
            }
        }
    }
    if dirs.iter().all(|d| d.is_paper()) {
        Direction::ALL.to_vec()
    } else {
        dirs
    }
}

/// Unit of the sets' magnitudes: rad/s when every direction is a rotational kick, else m/s.
fn magnitude_unit(dirs: &[Direction]) -> &'static str {
    if !dirs.is_empty()
        && dirs
            .iter()
            .all(|d| d.kind() == crate::grid::DirectionKind::Angular)
    {
        "rad/s"
    } else {
        "m/s"
    }
}

/// Markdown report of one result set (same layout as [`compare`] with one column).
pub fn markdown_report(set: &ResultSet) -> Result<String, EvalError> {
    compare(std::slice::from_ref(set))
}

/// Markdown report rendering several result sets side by side (`locoref report results/A results/B`).
///
/// Sections: grid survival (Table IV style), c50 per direction, Δc50 against the first set (when
/// there are several), undisturbed survival, per-instance scores and c50, the cell that varies
/// most across instances (sets with several), and survival by direction.
pub fn compare(sets: &[ResultSet]) -> Result<String, EvalError> {
    if sets.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "result_sets",
            reason: "at least one result set is needed".into(),
        });
    }
    for s in sets {
        s.check_consistent()?;
    }
    let dirs = table_directions(sets);
    let unit = magnitude_unit(&dirs);
    let mut out = String::from("# Disturbance-survival report\n\n");
    for s in sets {
        let _ = writeln!(
            out,
            "- **{}**: {}",
            md_text(&s.controller),
            grid_description(s)
        );
    }
    out.push('\n');

    grid_survival_markdown(&mut out, sets)?;
    c50_markdown(&mut out, sets, &dirs, unit)?;
    if sets.len() >= 2 {
        c50_delta_markdown(&mut out, sets, &dirs, unit)?;
    }
    undisturbed_markdown(&mut out, sets);
    per_instance_markdown(&mut out, sets, &dirs, unit);
    seed_variation_markdown(&mut out, sets, unit)?;
    direction_markdown(&mut out, sets, &dirs)?;
    recovery_markdown(&mut out, sets, &dirs);
    Ok(out)
}

/// "Grid survival": Table IV, mean ± SD across instances.
fn grid_survival_markdown(out: &mut String, sets: &[ResultSet]) -> Result<(), EvalError> {
    out.push_str("## Grid survival\n\n");
    out.push_str(
        "Mean survival over the scored disturbance cells (eq. 11); mean ± sample SD across instances where a controller has several, else the single value. Undisturbed and extension cells are excluded.\n\n",
    );
    let mut rows = Vec::new();
    for s in sets {
        rows.push(vec![
            md_text(&s.controller),
            s.instances.len().to_string(),
            s.grid_score()?.format(2),
        ]);
    }
    table(
        out,
        &[
            "Controller".into(),
            "Instances".into(),
            "Grid survival (%)".into(),
        ],
        &rows,
    );
    Ok(())
}

/// "c50": per set and direction, on the mean survival curve.
fn c50_markdown(
    out: &mut String,
    sets: &[ResultSet],
    dirs: &[Direction],
    unit: &str,
) -> Result<(), EvalError> {
    let _ = writeln!(out, "## c50 ({unit})\n");
    out.push_str(
        "Linear interpolation at the first downward crossing of 50 % on the mean survival curve (extension cells included); \"> x\" = right-censored at the largest tested magnitude x; \"–\" = direction not run.\n\n",
    );
    let mut rows = Vec::new();
    for s in sets {
        let c = s.c50_by_direction()?;
        let mut row = vec![md_text(&s.controller)];
        for &d in dirs {
            row.push(
                c.iter()
                    .find(|x| x.direction == d)
                    .map_or("–".to_string(), |x| format_c50(&x.c50)),
            );
        }
        rows.push(row);
    }
    table(out, &dir_header("Controller", dirs), &rows);
    Ok(())
}

/// "Δc50": every set after the first against the first.
fn c50_delta_markdown(
    out: &mut String,
    sets: &[ResultSet],
    dirs: &[Direction],
    unit: &str,
) -> Result<(), EvalError> {
    let reference = &sets[0];
    let _ = writeln!(
        out,
        "## Δc50 relative to {} ({unit})\n",
        md_text(&reference.controller)
    );
    out.push_str(
        "Arm minus reference; \"*\" = at least one of the two thresholds is censored, so the difference is a bound.\n\n",
    );
    let mut rows = Vec::new();
    for s in &sets[1..] {
        let deltas = c50_deltas(reference, s)?;
        let mut row = vec![md_text(&s.controller)];
        for &d in dirs {
            row.push(
                deltas
                    .iter()
                    .find(|x| x.direction == d)
                    .map_or("–".to_string(), |x| {
                        format!("{:+.2}{}", x.delta, if x.censored { "*" } else { "" })
                    }),
            );
        }
        rows.push(row);
    }
    table(out, &dir_header("Controller", dirs), &rows);
    Ok(())
}

/// "Undisturbed survival": per set, with its episode count.
fn undisturbed_markdown(out: &mut String, sets: &[ResultSet]) {
    out.push_str("## Undisturbed survival\n\n");
    let mut rows = Vec::new();
    for s in sets {
        let eps: u32 = s
            .instances
            .iter()
            .filter_map(|i| i.undisturbed.as_ref().map(|u| u.episodes))
            .sum();
        rows.push(vec![
            md_text(&s.controller),
            s.undisturbed_survival()
                .map_or("not run".to_string(), |m| m.format(2)),
            eps.to_string(),
        ]);
    }
    table(
        out,
        &[
            "Controller".into(),
            "Undisturbed survival (%)".into(),
            "Episodes".into(),
        ],
        &rows,
    );
}

/// "Per-instance results": grid survival, c50, "100 % through" and undisturbed episodes.
fn per_instance_markdown(out: &mut String, sets: &[ResultSet], dirs: &[Direction], unit: &str) {
    out.push_str("## Per-instance results\n\n");
    let _ = writeln!(
        out,
        "Grid survival and c50 ({unit}) of each instance on its own curve; \"100 % through\" is the largest magnitude at and below which every episode of every direction survived (\"none\": an episode was lost at the smallest).\n"
    );
    let mut header = vec![
        "Controller".to_string(),
        "Instance".into(),
        "Base seed".into(),
        "Grid survival (%)".into(),
    ];
    header.extend(dirs.iter().map(|d| format!("c50 {}", d.short_label())));
    header.push(format!("100 % through ({unit})"));
    header.push("Undisturbed".into());
    let mut rows = Vec::new();
    for s in sets {
        for inst in &s.instances {
            let mut row = vec![
                md_text(&s.controller),
                md_text(&inst.instance),
                inst.base_seed.to_string(),
                format!("{:.2}", grid_score(inst)),
            ];
            for &d in dirs {
                row.push(instance_c50(inst, d).map_or("–".to_string(), |c| format_c50(&c)));
            }
            row.push(full_survival_through(inst).map_or("none".to_string(), format_magnitude));
            row.push(
                inst.undisturbed
                    .as_ref()
                    .map_or("not run".to_string(), |u| {
                        format!("{}/{}", u.survived, u.episodes)
                    }),
            );
            rows.push(row);
        }
    }
    table(out, &header, &rows);
}

/// "Survival by direction": one table per direction, magnitudes × sets.
fn direction_markdown(
    out: &mut String,
    sets: &[ResultSet],
    dirs: &[Direction],
) -> Result<(), EvalError> {
    out.push_str("## Survival by direction (%)\n\n");
    out.push_str(
        "Mean ± sample SD across instances; rows marked (ext.) are c50 extension cells, excluded from the grid score.\n\n",
    );
    for &d in dirs {
        let curves: Vec<Vec<crate::stats::CurvePoint>> = sets
            .iter()
            .map(|s| s.mean_curve(d, true))
            .collect::<Result<_, _>>()?;
        if curves.iter().all(Vec::is_empty) {
            continue;
        }
        let mut mags: Vec<(f64, bool)> = curves
            .iter()
            .flatten()
            .map(|p| (p.magnitude, p.extension))
            .collect();
        mags.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        mags.dedup_by(|a, b| magnitude_key(a.0) == magnitude_key(b.0));
        let _ = writeln!(out, "### {}\n", capitalise(&d.name()));
        let mut header = vec![match d.kind() {
            crate::grid::DirectionKind::Linear => "Δv (m/s)".to_string(),
            crate::grid::DirectionKind::Angular => "Δω (rad/s)".to_string(),
        }];
        header.extend(sets.iter().map(|s| md_text(&s.controller)));
        let mut rows = Vec::new();
        for (m, _) in mags {
            let any_ext = curves
                .iter()
                .flatten()
                .any(|p| magnitude_key(p.magnitude) == magnitude_key(m) && p.extension);
            let mut row = vec![format!(
                "{}{}",
                format_magnitude(m),
                if any_ext { " (ext.)" } else { "" }
            )];
            for c in &curves {
                row.push(
                    c.iter()
                        .find(|p| magnitude_key(p.magnitude) == magnitude_key(m))
                        .map_or("–".to_string(), |p| p.survival.format(1)),
                );
            }
            rows.push(row);
        }
        table(out, &header, &rows);
    }
    Ok(())
}

/// A table header: `first`, then each direction's short label.
fn dir_header(first: &str, dirs: &[Direction]) -> Vec<String> {
    std::iter::once(first.to_string())
        .chain(dirs.iter().map(|d| d.short_label()))
        .collect()
}

/// Each instance's own c50 in direction `d`, in instance order (instances without one left out).
fn instance_c50s(set: &ResultSet, d: Direction) -> Vec<C50> {
    set.instances
        .iter()
        .filter_map(|i| instance_c50(i, d))
        .collect()
}

/// The per-instance c50 thresholds of one direction as "lo to hi" (or the one value when they
/// agree), lowest first; "–" when no instance has one.
fn c50_span(set: &ResultSet, d: Direction) -> String {
    let mut c = instance_c50s(set, d);
    c.sort_by(|a, b| {
        a.value
            .total_cmp(&b.value)
            .then(a.censored.cmp(&b.censored))
    });
    match (c.first(), c.last()) {
        (Some(lo), Some(hi)) if lo == hi => format_c50(lo),
        (Some(lo), Some(hi)) => format!("{} to {}", format_c50(lo), format_c50(hi)),
        _ => "–".into(),
    }
}

/// The seed-variation section (sets with several instances): the scored cell whose survival
/// varies most across instances, and the span of the instances' own c50 in its direction.
fn seed_variation_markdown(
    out: &mut String,
    sets: &[ResultSet],
    unit: &str,
) -> Result<(), EvalError> {
    let mut rows = Vec::new();
    for s in sets {
        if let Some(c) = s.most_variable_cell()? {
            rows.push(vec![
                md_text(&s.controller),
                s.instances.len().to_string(),
                format!("{:.1}", c.survival.sd.unwrap_or(f64::NAN)),
                format!(
                    "{} {} {unit} ({})",
                    c.direction.name(),
                    format_magnitude(c.magnitude),
                    c.survival.format(1)
                ),
                c50_span(s, c.direction),
            ]);
        }
    }
    if rows.is_empty() {
        return Ok(());
    }
    out.push_str("## Variation across instances\n\n");
    let _ = writeln!(
        out,
        "The scored cell whose survival varies most across a set's instances (largest sample SD, percentage points; the cell's mean ± SD in brackets), and the instances' own c50 ({unit}) in that direction, lowest to highest.\n"
    );
    table(
        out,
        &[
            "Controller".into(),
            "Instances".into(),
            "Largest per-cell SD (pp)".into(),
            "Cell".into(),
            "Instance c50 in its direction".into(),
        ],
        &rows,
    );
    Ok(())
}

/// c50 per direction as JSON: `{direction: {"c50": m/s, "censored": bool}}`.
pub fn c50_json(c50: &[DirectionC50]) -> serde_json::Value {
    c50.iter()
        .map(|d| {
            (
                d.direction.name().to_string(),
                serde_json::json!({"c50": d.c50.value, "censored": d.c50.censored}),
            )
        })
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// The figures of [`compare`] as JSON with plain keys (`locoref report --json`): per set the
/// grid survival mean ± sample SD, c50 on the mean curve, undisturbed survival and the cell
/// that varies most across instances (`null` for one instance); per instance its own grid
/// survival, c50, 100 %-through magnitude and undisturbed episodes.
pub fn compare_json(sets: &[ResultSet]) -> Result<serde_json::Value, EvalError> {
    let mut out = Vec::new();
    for s in sets {
        let g = s.grid_score()?;
        let dirs = s.directions();
        let instances: Vec<serde_json::Value> = s
            .instances
            .iter()
            .map(|inst| {
                let c50: Vec<DirectionC50> = dirs
                    .iter()
                    .filter_map(|&d| {
                        instance_c50(inst, d).map(|c50| DirectionC50 { direction: d, c50 })
                    })
                    .collect();
                serde_json::json!({
                    "instance": inst.instance,
                    "base_seed": inst.base_seed,
                    "grid_survival_percent": grid_score(inst),
                    "c50": c50_json(&c50),
                    "full_survival_through": full_survival_through(inst),
                    "undisturbed_survived": inst.undisturbed.as_ref().map(|u| u.survived),
                    "undisturbed_episodes": inst.undisturbed.as_ref().map(|u| u.episodes),
                })
            })
            .collect();
        let most_variable = s.most_variable_cell()?.map(|c| {
            let c50: Vec<serde_json::Value> = instance_c50s(s, c.direction)
                .into_iter()
                .map(|x| serde_json::json!({"c50": x.value, "censored": x.censored}))
                .collect();
            serde_json::json!({
                "direction": c.direction.name(),
                "magnitude": c.magnitude,
                "survival_mean_percent": c.survival.mean,
                "survival_sd_percent": c.survival.sd,
                "instance_c50": c50,
            })
        });
        out.push(serde_json::json!({
            "controller": s.controller,
            "most_variable_cell": most_variable,
            "grid_survival_percent": g.mean,
            "grid_survival_sd_percent": g.sd,
            "undisturbed_survival_percent": s.undisturbed_survival().map(|m| m.mean),
            "c50": c50_json(&s.c50_by_direction()?),
            "instances": instances,
        }));
    }
    Ok(serde_json::json!({ "sets": out }))
}

/// The recovery section: per set, direction and magnitude, the surviving episodes' recovery
/// time, peak lateral displacement and absolute final heading error (median and 90th
/// percentile, pooled over instances). Written only when some cell measured recovery.
fn recovery_markdown(out: &mut String, sets: &[ResultSet], dirs: &[Direction]) {
    if !sets
        .iter()
        .flat_map(|s| &s.instances)
        .flat_map(|i| i.cells.iter().chain(&i.undisturbed))
        .any(|c| c.recovery.is_some())
    {
        return;
    }
    out.push_str("## Return to the commanded motion (surviving episodes)\n\n");
    out.push_str(
        "Recovery time: first time after onset from which forward speed stays within the band around the command and yaw rate within its band for the hold time (see the recovery configuration); \"≥\" = the quantile falls on episodes censored at the window's end. Lateral: peak distance from the pre-push path (the line through the base at onset along its heading). Heading: |final heading − heading at onset|. Median / 90th percentile, pooled over instances. Survival stays the primary outcome.\n\n",
    );
    let header: Vec<String> = [
        "Set",
        "Direction",
        "Magnitude",
        "Survivors",
        "Censored",
        "Recovery time (s) median / p90",
        "Peak lateral (m) median / p90",
        "|Heading error| (rad) median / p90",
    ]
    .map(String::from)
    .to_vec();
    let mut rows = Vec::new();
    for s in sets {
        let cells_of = |d: Option<Direction>, m: f64| -> Vec<&crate::runner::CellResult> {
            s.instances
                .iter()
                .flat_map(|i| i.cells.iter().chain(&i.undisturbed))
                .filter(|c| c.direction == d && magnitude_key(c.magnitude) == magnitude_key(m))
                .collect()
        };
        let mut conds: Vec<(Option<Direction>, f64)> = vec![(None, 0.0)];
        for &d in dirs {
            for m in s.magnitudes() {
                conds.push((Some(d), m));
            }
        }
        for (d, m) in conds {
            let records: Vec<crate::recovery::RecoveryRecord> = cells_of(d, m)
                .iter()
                .flat_map(|c| c.outcomes.iter())
                .filter(|o| o.survived)
                .filter_map(|o| o.recovery)
                .collect();
            let Some(r) = crate::recovery::CellRecovery::from_records(&records) else {
                continue;
            };
            let ge = |b: bool| if b { "≥ " } else { "" };
            rows.push(vec![
                md_text(&s.controller),
                d.map_or("undisturbed".to_string(), |d| d.name()),
                d.map_or("–".to_string(), |_| format_magnitude(m)),
                r.episodes.to_string(),
                r.censored.to_string(),
                format!(
                    "{}{:.2} / {}{:.2}",
                    ge(r.recovery_time_censored[0]),
                    r.recovery_time.median,
                    ge(r.recovery_time_censored[1]),
                    r.recovery_time.p90
                ),
                format!("{:.3} / {:.3}", r.peak_lateral.median, r.peak_lateral.p90),
                format!(
                    "{:.3} / {:.3}",
                    r.abs_final_heading_error.median, r.abs_final_heading_error.p90
                ),
            ]);
        }
    }
    table(out, &header, &rows);
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().chain(c).collect(),
        None => String::new(),
    }
}

/// Markdown table of per-controller nominal means (speed, torque RMS, power, CoT), or a line
/// saying that no undisturbed trial was run.
pub fn nominal_markdown(records: &[NominalRecord]) -> String {
    if records.is_empty() {
        return "No undisturbed trials were run (the nominal trial count is 0).\n".into();
    }
    let mut out = String::new();
    let rows: Vec<Vec<String>> = nominal_means(records)
        .into_iter()
        .map(|m| {
            vec![
                md_text(&m.controller),
                if m.fell > 0 {
                    format!("{} ({} fell)", m.episodes, m.fell)
                } else {
                    m.episodes.to_string()
                },
                format!("{:.3}", m.forward_speed),
                format!("{:.2}", m.torque_rms),
                format!("{:.1}", m.mean_abs_power),
                format!("{:.3}", m.cost_of_transport),
            ]
        })
        .collect();
    table(
        &mut out,
        &[
            "Controller".into(),
            "Trials".into(),
            "Forward speed (m/s)".into(),
            "Torque RMS (N·m)".into(),
            "Abs. power (W)".into(),
            "CoT".into(),
        ],
        &rows,
    );
    if records.iter().any(|r| r.fell) {
        out.push_str(
            "\nMeans over the trials that did not fall (where every trial of a controller fell, \
             over all of them).\n",
        );
    }
    out
}

/// Writes nominal records as a JSON array atomically.
pub fn write_nominal_json(records: &[NominalRecord], path: &Path) -> Result<(), EvalError> {
    let text = serde_json::to_string_pretty(records).map_err(|e| EvalError::InvalidResults {
        path: Some(path.to_path_buf()),
        field: "nominal".into(),
        reason: format!("cannot serialise: {e}"),
    })?;
    atomic_write(path, text.as_bytes())
}

/// Reads nominal records from a JSON array, naming the file on error.
pub fn read_nominal_json(path: &Path) -> Result<Vec<NominalRecord>, EvalError> {
    let text = read_to_string(path)?;
    serde_json::from_str(&text).map_err(|e| EvalError::InvalidResults {
        path: Some(path.to_path_buf()),
        field: format!("line {} column {}", e.line(), e.column()),
        reason: e.to_string(),
    })
}
