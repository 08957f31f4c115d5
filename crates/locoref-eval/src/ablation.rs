//! The training-time channel-ablation study (Sec. III-D, IV-C): each arm's result set against
//! the unablated reference, beside the paper's numbers, with Fig. 5 (grid-survival change and
//! Δc50 per direction) and Fig. 6 (nominal behaviour over undisturbed episodes).
//!
//! An arm's folder without `results.json` (not trained or evaluated yet) is *pending*: it keeps
//! its row with the paper's numbers, so the same command covers the study while it fills in.
//! The nominal episodes are rerun from each set's policy (its `eval-setup.json` and the
//! results' base seed), which gives the commanded speeds as well; where the folder's
//! `nominal.json` exists the rerun must reproduce it exactly.

use crate::controller::ControllerRef;
use crate::grid::Direction;
use crate::job::{build_runner, read_setup, NOMINAL_DURATION_S};
use crate::plots::palette::SeriesKind;
use crate::plots::{self, AblationFigure, AblationRow};
use crate::report::{self, md_text, NOMINAL_FILE};
use crate::stats::{c50_deltas, nominal_means, NominalRecord, ResultSet};
use crate::{io, EvalError};
use locoref_env::config::ActionGroup;
use locoref_model::Go2Model;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The paper's ablation figures as shipped (configs/paper-ablations.toml).
pub const PAPER_ABLATIONS_TOML: &str = include_str!("../../../configs/paper-ablations.toml");

/// Undisturbed episodes per set when its folder records none (the paper's five).
pub const DEFAULT_NOMINAL_EPISODES: u32 = 5;

/// The paper's channel-ablation results (configs/paper-ablations.toml).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperAblations {
    /// Grid survival of the unablated reference (%).
    pub reference_grid_survival: f64,
    /// Backward c50 of the unablated reference, from the extension (m/s).
    pub reference_backward_c50: f64,
    /// The directions of every arm's `c50_delta`, in order.
    pub directions: Vec<String>,
    /// The arms, in the figure's order.
    pub arm: Vec<PaperArm>,
}

/// One arm of [`PaperAblations`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperArm {
    /// The action group held neutral.
    pub group: ActionGroup,
    /// The arm's label in tables and figures.
    pub label: String,
    /// Grid-survival change against the reference (percentage points).
    pub grid_survival_delta: f64,
    /// c50 change per direction of [`PaperAblations::directions`] (m/s).
    pub c50_delta: Vec<f64>,
    /// Whether the paper's text ties this row of the Δc50 table to the arm (else its order).
    pub named_in_text: bool,
}

impl PaperAblations {
    /// The shipped figures.
    pub fn builtin() -> Result<Self, EvalError> {
        Self::from_toml_str(
            PAPER_ABLATIONS_TOML,
            "configs/paper-ablations.toml (built in)",
        )
    }

    /// Reads a file of the form of configs/paper-ablations.toml.
    pub fn load(path: &Path) -> Result<Self, EvalError> {
        let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
            path: path.to_path_buf(),
            op: "read",
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and checks the figures (`origin` names the text in errors).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, EvalError> {
        let bad = |reason: String| EvalError::InvalidArgument {
            name: "paper",
            reason: format!("{origin}: {reason}"),
        };
        let p: PaperAblations = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        p.paper_directions().map_err(|e| bad(e.to_string()))?;
        for (i, a) in p.arm.iter().enumerate() {
            if a.c50_delta.len() != p.directions.len() {
                return Err(bad(format!(
                    "arm `{}`: {} c50 deltas for {} directions",
                    a.label,
                    a.c50_delta.len(),
                    p.directions.len()
                )));
            }
            if p.arm[..i].iter().any(|b| b.group == a.group) {
                return Err(bad(format!("arm `{}`: its group appears twice", a.label)));
            }
        }
        Ok(p)
    }

    /// The directions of the c50 deltas.
    pub fn paper_directions(&self) -> Result<Vec<Direction>, EvalError> {
        self.directions.iter().map(|d| d.parse()).collect()
    }

    /// The paper's arm of `group`.
    pub fn arm(&self, group: ActionGroup) -> Option<&PaperArm> {
        self.arm.iter().find(|a| a.group == group)
    }
}

/// One direction's c50 change of an arm.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DirectionDelta {
    /// The direction's name.
    pub direction: String,
    /// Measured arm − reference (m/s); `None` while the arm is pending.
    pub delta: Option<f64>,
    /// Whether either measured c50 is censored (the delta only a bound).
    pub censored: Option<bool>,
    /// The paper's change (m/s).
    pub paper: f64,
    /// Whether the measured and the paper's change have the same sign.
    pub sign_agrees: Option<bool>,
}

/// One arm of the study: measured (with its folder's result set) or pending.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmOutcome {
    /// The action group held neutral.
    pub group: ActionGroup,
    /// The paper's label of the arm.
    pub label: String,
    /// `measured` or `pending`.
    pub status: &'static str,
    /// The arm's results folder, when named on the command line.
    pub folder: Option<PathBuf>,
    /// The result set's name.
    pub set: Option<String>,
    /// Measured grid survival (%).
    pub grid_survival: Option<f64>,
    /// Measured change against the reference (percentage points).
    pub grid_survival_delta: Option<f64>,
    /// The paper's change (percentage points).
    pub paper_grid_survival_delta: f64,
    /// Whether the measured and the paper's change have the same sign.
    pub sign_agrees: Option<bool>,
    /// Undisturbed episodes survived (%).
    pub undisturbed_survival: Option<f64>,
    /// c50 changes per direction of the paper's table.
    pub c50_delta: Vec<DirectionDelta>,
}

/// One set's nominal episodes (Fig. 6).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NominalSet {
    /// The set's name (the reference or an arm).
    pub set: String,
    /// Its episodes.
    pub episodes: Vec<NominalRecord>,
    /// Each episode's commanded forward speed (m/s).
    pub commanded_speed: Vec<f64>,
    /// `reproduced` (rerun, equal to the folder's nominal.json), `computed` (rerun; the folder
    /// has none) or `recorded` (the folder's nominal.json: a policy file named in its
    /// eval-setup.json is not on this machine; the commands are still drawn from the seeds).
    pub source: &'static str,
}

/// The study: the reference, every arm, the nominal episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AblationStudy {
    /// The reference's name.
    pub reference: String,
    /// The reference's folder.
    pub reference_folder: PathBuf,
    /// The reference's grid survival (%).
    pub reference_grid_survival: f64,
    /// The paper's reference grid survival (%).
    pub paper_reference_grid_survival: f64,
    /// The reference's c50 per direction of the paper's table (m/s; censored flag).
    pub reference_c50: Vec<(String, f64, bool)>,
    /// The paper's reference backward c50 (m/s).
    pub paper_reference_backward_c50: f64,
    /// The arms in the paper's order.
    pub arms: Vec<ArmOutcome>,
    /// The nominal episodes of the reference and the measured arms.
    pub nominal: Vec<NominalSet>,
}

/// The action group an arm folder evaluates: the single `env.ablations` entry of its
/// eval-setup.json, else the one its set or folder name denotes ([`SeriesKind::of_name`]).
fn arm_group(dir: &Path, set: Option<&ResultSet>) -> Result<ActionGroup, EvalError> {
    if let Some(setup) = read_setup(dir).map_err(|e| EvalError::setting("arms", e.to_string()))? {
        let groups: Vec<ActionGroup> = setup
            .instances
            .iter()
            .flat_map(|i| i.config.env.ablations.iter().copied())
            .collect();
        if let Some(&g) = groups.first() {
            if groups.iter().any(|&h| h != g)
                || setup
                    .instances
                    .iter()
                    .any(|i| i.config.env.ablations.len() != 1)
            {
                return Err(EvalError::InvalidArgument {
                    name: "arms",
                    reason: format!(
                        "{}: its instances hold {groups:?} neutral; an arm holds one action group",
                        dir.display()
                    ),
                });
            }
            return Ok(g);
        }
    }
    let names = set
        .map(|s| s.controller.clone())
        .into_iter()
        .chain(dir.file_name().map(|n| n.to_string_lossy().into_owned()));
    for n in names {
        if let SeriesKind::Ablation(g) = SeriesKind::of_name(&n) {
            return Ok(g);
        }
    }
    Err(EvalError::InvalidArgument {
        name: "arms",
        reason: format!(
            "{}: cannot tell which action group it holds neutral (no env.ablations in its \
             eval-setup.json, and no arm in its name: no-foothold, ablate-force-grid, …)",
            dir.display()
        ),
    })
}

/// Reruns a results folder's nominal episodes from its policies: per instance of its
/// eval-setup.json, as many episodes as its nominal.json holds (else
/// [`DEFAULT_NOMINAL_EPISODES`]) under the results' base seed, named as the set.
pub fn nominal_from_folder(
    dir: &Path,
    set: &ResultSet,
    model: &Go2Model,
) -> Result<NominalSet, EvalError> {
    let invalid = |reason: String| EvalError::InvalidResults {
        path: Some(dir.to_path_buf()),
        field: "nominal".into(),
        reason,
    };
    let setup = read_setup(dir)
        .map_err(|e| invalid(e.to_string()))?
        .ok_or_else(|| invalid("no eval-setup.json: cannot rerun its controllers".into()))?;
    let recorded = {
        let p = dir.join(NOMINAL_FILE);
        if p.exists() {
            Some(report::read_nominal_json(&p)?)
        } else {
            None
        }
    };
    let per_instance = match &recorded {
        Some(r) if !setup.instances.is_empty() => (r.len() / setup.instances.len()) as u32,
        _ => DEFAULT_NOMINAL_EPISODES,
    };
    let (mut episodes, mut commanded) = (Vec::new(), Vec::new());
    let mut missing_policy = false;
    for (k, inst) in setup.instances.iter().enumerate() {
        let results = set
            .instances
            .iter()
            .find(|i| i.instance == inst.instance)
            .ok_or_else(|| invalid(format!("instance `{}` has no results", inst.instance)))?;
        let controller: ControllerRef = inst
            .controller
            .parse()
            .map_err(|e: String| invalid(format!("instance `{}`: {e}", inst.instance)))?;
        let absent = controller
            .policy_path()
            .ok()
            .flatten()
            .filter(|p| !p.exists());
        if let (Some(path), Some(rec)) = (&absent, &recorded) {
            // the recorded episodes of this instance, with the commands their seeds draw
            let n = per_instance as usize;
            let mine = rec.get(k * n..(k + 1) * n).ok_or_else(|| {
                invalid(format!(
                    "{NOMINAL_FILE} holds no episodes of instance `{}` (and {} is not here to rerun them)",
                    inst.instance,
                    path.display()
                ))
            })?;
            let runner = crate::env_runner::EnvRunner::new(
                model,
                &inst.config,
                crate::env_runner::ControllerKind::Backbone,
            );
            episodes.extend(mine.iter().cloned());
            commanded.extend(runner.nominal_commands(
                per_instance,
                NOMINAL_DURATION_S,
                results.base_seed,
            ));
            missing_policy = true;
            continue;
        }
        let built = build_runner(
            &controller,
            Some(&inst.config),
            &[],
            None,
            Some(&inst.instance),
            model,
        )
        .map_err(|e| invalid(e.to_string()))?;
        if built.fingerprint != inst.fingerprint {
            return Err(invalid(format!(
                "instance `{}`: its controller is not the one evaluated (fingerprint {} ≠ {})",
                inst.instance, built.fingerprint, inst.fingerprint
            )));
        }
        for (mut r, v) in
            built
                .runner
                .nominal_commanded(per_instance, NOMINAL_DURATION_S, results.base_seed)
        {
            r.controller.clone_from(&set.controller);
            episodes.push(r);
            commanded.push(v);
        }
    }
    let source = match recorded {
        Some(_) if missing_policy => "recorded",
        Some(r) if r == episodes => "reproduced",
        Some(_) => {
            return Err(invalid(format!(
                "rerunning its nominal episodes does not reproduce {NOMINAL_FILE} (another \
                 locoref build or policy file?)"
            )))
        }
        None => "computed",
    };
    Ok(NominalSet {
        set: set.controller.clone(),
        episodes,
        commanded_speed: commanded,
        source,
    })
}

/// The study of `arms` against `reference` (results folders; an arm folder without results
/// is pending) beside `paper`; with `out`, writes ablation.{md,json}, fig5_ablation.{png,svg},
/// fig6_nominal.{png,svg} and nominal.json (every episode with its commanded speed) there.
pub fn ablation_study(
    reference: &Path,
    arms: &[PathBuf],
    paper: &PaperAblations,
    out: Option<&Path>,
) -> Result<(String, AblationStudy), EvalError> {
    let dirs = paper.paper_directions()?;
    let ref_set = report::load_result_set(reference)?;
    let ref_c50 = ref_set.c50_by_direction()?;
    let model = Go2Model::load_default().map_err(|e| EvalError::InvalidArgument {
        name: "model",
        reason: e.to_string(),
    })?;
    let mut nominal = vec![nominal_from_folder(reference, &ref_set, &model)?];
    // measured or pending arms by group, from the command line
    let mut given: Vec<(ActionGroup, PathBuf, Option<ResultSet>)> = Vec::new();
    for dir in arms {
        let has = dir.join(report::RESULTS_FILE).exists() || dir.is_file();
        let set = if has {
            Some(report::load_result_set(dir)?)
        } else {
            None
        };
        let g = arm_group(dir, set.as_ref())?;
        if paper.arm(g).is_none() {
            return Err(EvalError::InvalidArgument {
                name: "arms",
                reason: format!("{}: the paper has no {g:?} arm", dir.display()),
            });
        }
        if given.iter().any(|(h, _, _)| *h == g) {
            return Err(EvalError::InvalidArgument {
                name: "arms",
                reason: format!("{}: a second folder of the {g:?} arm", dir.display()),
            });
        }
        given.push((g, dir.clone(), set));
    }
    let ref_grid = ref_set.grid_score()?.mean;
    let mut outcomes = Vec::new();
    for pa in &paper.arm {
        let found = given.iter().find(|(g, _, _)| *g == pa.group);
        let folder = found.map(|(_, d, _)| d.clone());
        let set = found.and_then(|(_, _, s)| s.as_ref());
        let deltas = match set {
            Some(s) => Some(c50_deltas(&ref_set, s)?),
            None => None,
        };
        let c50_delta = dirs
            .iter()
            .zip(&pa.c50_delta)
            .map(|(&d, &p)| {
                let m = deltas
                    .as_ref()
                    .and_then(|ds| ds.iter().find(|x| x.direction == d));
                DirectionDelta {
                    direction: d.name(),
                    delta: m.map(|x| x.delta),
                    censored: m.map(|x| x.censored),
                    paper: p,
                    sign_agrees: m.map(|x| same_sign(x.delta, p)),
                }
            })
            .collect();
        let grid = match set {
            Some(s) => Some(s.grid_score()?.mean),
            None => None,
        };
        let delta = grid.map(|g| g - ref_grid);
        if let Some(s) = set {
            nominal.push(nominal_from_folder(
                folder.as_deref().expect("a measured arm has a folder"),
                s,
                &model,
            )?);
        }
        outcomes.push(ArmOutcome {
            group: pa.group,
            label: pa.label.clone(),
            status: if set.is_some() { "measured" } else { "pending" },
            folder,
            set: set.map(|s| s.controller.clone()),
            grid_survival: grid,
            grid_survival_delta: delta,
            paper_grid_survival_delta: pa.grid_survival_delta,
            sign_agrees: delta.map(|d| same_sign(d, pa.grid_survival_delta)),
            undisturbed_survival: set.and_then(|s| s.undisturbed_survival()).map(|m| m.mean),
            c50_delta,
        });
    }
    let study = AblationStudy {
        reference: ref_set.controller.clone(),
        reference_folder: reference.to_path_buf(),
        reference_grid_survival: ref_grid,
        paper_reference_grid_survival: paper.reference_grid_survival,
        reference_c50: dirs
            .iter()
            .filter_map(|&d| {
                ref_c50
                    .iter()
                    .find(|c| c.direction == d)
                    .map(|c| (d.name(), c.c50.value, c.c50.censored))
            })
            .collect(),
        paper_reference_backward_c50: paper.reference_backward_c50,
        arms: outcomes,
        nominal,
    };
    let md = study_markdown(&study, &dirs);
    if let Some(dir) = out {
        write_outputs(&study, &dirs, &md, dir)?;
    }
    Ok((md, study))
}

/// Whether two changes point the same way (a zero agrees with nothing but zero).
fn same_sign(a: f64, b: f64) -> bool {
    a.signum() == b.signum() || (a == 0.0 && b == 0.0)
}

fn signed(v: f64) -> String {
    format!("{v:+.2}").replace('-', "−")
}

/// The study as Markdown: the arms beside the paper, their c50 changes, the nominal means.
pub fn study_markdown(s: &AblationStudy, dirs: &[Direction]) -> String {
    let mut md = String::new();
    md.push_str(&format!(
        "# Channel ablations against the unablated reference\n\nReference `{}`: grid survival \
         {:.2} % (the paper's reference: {:.2} %).\n\n",
        md_text(&s.reference),
        s.reference_grid_survival,
        s.paper_reference_grid_survival
    ));
    md.push_str("| arm | status | grid survival (%) | Δ grid (points) | paper Δ | same sign | undisturbed (%) |\n");
    md.push_str("|---|---|---:|---:|---:|:---:|---:|\n");
    for a in &s.arms {
        let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("—".into(), f);
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            md_text(&a.label),
            a.status,
            opt(a.grid_survival, &|v| format!("{v:.2}")),
            opt(a.grid_survival_delta, &signed),
            signed(a.paper_grid_survival_delta),
            a.sign_agrees.map_or("—", |b| if b { "yes" } else { "no" }),
            opt(a.undisturbed_survival, &|v| format!("{v:.0}")),
        ));
    }
    md.push_str("\nΔc50 per direction (m/s, arm − reference; paper in parentheses; * censored, a bound only):\n\n| arm |");
    for d in dirs {
        md.push_str(&format!(" {} |", d.short_label()));
    }
    md.push_str("\n|---|");
    md.push_str(&"---:|".repeat(dirs.len()));
    md.push('\n');
    for a in &s.arms {
        md.push_str(&format!("| {} |", md_text(&a.label)));
        for d in &a.c50_delta {
            let ours = match (d.delta, d.censored) {
                (Some(v), Some(c)) => format!("{}{}", signed(v), if c { "*" } else { "" }),
                _ => "pending".into(),
            };
            md.push_str(&format!(" {ours} ({}) |", signed(d.paper)));
        }
        md.push('\n');
    }
    md.push_str(&format!(
        "\nReference c50 (m/s): {} (paper backward, from the extension: {:.2}).\n",
        s.reference_c50
            .iter()
            .map(|(d, v, c)| format!("{d} {}{v:.2}", if *c { "> " } else { "" }))
            .collect::<Vec<_>>()
            .join(", "),
        s.paper_reference_backward_c50
    ));
    md.push_str("\n## Nominal locomotion (Fig. 6)\n\n| set | episodes | commanded v_x (m/s) | forward speed (m/s) | torque RMS (N·m) | mean abs power (W) | CoT_abs | episodes from |\n|---|---:|---:|---:|---:|---:|---:|---|\n");
    for n in &s.nominal {
        let m = &nominal_means(&n.episodes)[0];
        let cmd = n.commanded_speed.iter().sum::<f64>() / n.commanded_speed.len().max(1) as f64;
        md.push_str(&format!(
            "| {} | {} | {cmd:.3} | {:.3} | {:.2} | {:.0} | {:.2} | {} |\n",
            md_text(&n.set),
            m.episodes,
            m.forward_speed,
            m.torque_rms,
            m.mean_abs_power,
            m.cost_of_transport,
            n.source
        ));
    }
    md
}

fn write_outputs(
    s: &AblationStudy,
    dirs: &[Direction],
    md: &str,
    dir: &Path,
) -> Result<(), EvalError> {
    io::create_dir_all(dir)?;
    io::atomic_write(&dir.join("ablation.md"), md.as_bytes())?;
    let mut json = serde_json::to_string_pretty(s).map_err(|e| EvalError::InvalidArgument {
        name: "study",
        reason: e.to_string(),
    })?;
    json.push('\n');
    io::atomic_write(&dir.join("ablation.json"), json.as_bytes())?;
    let fig5 = AblationFigure {
        reference: s.reference.clone(),
        directions: dirs.to_vec(),
        rows: s
            .arms
            .iter()
            .map(|a| AblationRow {
                label: a.label.clone(),
                series: a.set.clone().unwrap_or_else(|| a.label.clone()),
                grid_delta: a.grid_survival_delta,
                paper_grid_delta: a.paper_grid_survival_delta,
                c50: a
                    .c50_delta
                    .iter()
                    .map(|d| d.delta.zip(d.censored))
                    .collect(),
                paper_c50: a.c50_delta.iter().map(|d| d.paper).collect(),
            })
            .collect(),
    };
    let records: Vec<NominalRecord> = s.nominal.iter().flat_map(|n| n.episodes.clone()).collect();
    let commanded: Vec<(String, f64)> = s
        .nominal
        .iter()
        .flat_map(|n| n.commanded_speed.iter().map(|&v| (n.set.clone(), v)))
        .collect();
    for ext in ["png", "svg"] {
        plots::plot_ablation(&fig5, &dir.join(format!("fig5_ablation.{ext}")))?;
        plots::plot_nominal_commanded(
            &records,
            &commanded,
            &dir.join(format!("fig6_nominal.{ext}")),
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_paper_figures_load_and_match_the_text() {
        let p = PaperAblations::builtin().unwrap();
        assert_eq!(p.arm.len(), 5);
        let sum: f64 = p.arm.iter().map(|a| a.grid_survival_delta).sum();
        // 10.83 + 2.37 + 1.50 + 1.12 + 0.57 points (Sec. IV-C)
        assert!((sum + 16.39).abs() < 1e-9, "{sum}");
        let foot = p.arm(ActionGroup::Foothold).unwrap();
        let dirs = p.paper_directions().unwrap();
        let at =
            |a: &PaperArm, d: Direction| a.c50_delta[dirs.iter().position(|&x| x == d).unwrap()];
        assert_eq!(at(foot, Direction::Left), -1.19);
        assert_eq!(at(foot, Direction::Down), 0.31);
        let cadence = p.arm(ActionGroup::Cadence).unwrap();
        assert_eq!(at(cadence, Direction::Up), -0.62);
        // the only arm with a backward loss
        for a in &p.arm {
            assert_eq!(
                at(a, Direction::Backward) < 0.0,
                a.group == ActionGroup::Cadence
            );
        }
    }

    #[test]
    fn bad_paper_files_are_refused_with_the_reason() {
        let text = PAPER_ABLATIONS_TOML.replacen("0.31]", "]", 1);
        let e = PaperAblations::from_toml_str(&text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.toml") && e.contains("5 c50 deltas for 6 directions"),
            "{e}"
        );
        let text = PAPER_ABLATIONS_TOML.replacen("\"down\"", "\"sideways\"", 1);
        assert!(PaperAblations::from_toml_str(&text, "x.toml").is_err());
        let text = PAPER_ABLATIONS_TOML.replacen("group = \"height\"", "group = \"force\"", 1);
        let e = PaperAblations::from_toml_str(&text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("twice"), "{e}");
    }

    #[test]
    fn signs_agree_only_when_they_point_the_same_way() {
        assert!(same_sign(-8.38, -10.83));
        assert!(!same_sign(0.33, -0.31));
        assert!(!same_sign(0.0, -0.1));
    }
}
