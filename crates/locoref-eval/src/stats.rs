//! Statistics: cell survival, grid score (eq. 11), mean ± SD across instances, c50, nominal metrics.

use crate::grid::{magnitude_key, Direction};
use crate::runner::{InstanceResults, SURVIVAL_THRESHOLD_PCT};
use crate::EvalError;
use serde::{Deserialize, Serialize};

/// All instances (training seeds) of one controller or ablation arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultSet {
    /// Controller / arm name shown in tables and legends.
    pub controller: String,
    /// One entry per instance (training seed, or the single fixed controller).
    pub instances: Vec<InstanceResults>,
}

/// Mean and sample standard deviation (n − 1 denominator) of a set of values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanSd {
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample SD; `None` when there is only one value.
    pub sd: Option<f64>,
    /// Number of values.
    pub n: usize,
}

impl MeanSd {
    /// Mean and sample SD of `values`; `None` when `values` is empty.
    pub fn from_values(values: &[f64]) -> Option<MeanSd> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let sd = (n >= 2).then(|| {
            let ss: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
            (ss / (n - 1) as f64).sqrt()
        });
        Some(MeanSd { mean, sd, n })
    }

    /// "m ± s" with `decimals` decimals, or just "m" for a single value.
    pub fn format(&self, decimals: usize) -> String {
        match self.sd {
            Some(sd) => format!("{:.*} ± {:.*}", decimals, self.mean, decimals, sd),
            None => format!("{:.*}", decimals, self.mean),
        }
    }
}

/// Grid score G_k = (1/N) Σ_d Σ_j s_{k,d,j} over the N scored cells (eq. 11; N = 60 on the paper grid).
///
/// Undisturbed and extension cells are excluded. Returns 0 for an instance without cells.
pub fn grid_score(instance: &InstanceResults) -> f64 {
    if instance.cells.is_empty() {
        return 0.0;
    }
    instance.cells.iter().map(|c| c.survival_pct).sum::<f64>() / instance.cells.len() as f64
}

/// Survival percentage of one cell of one instance (`None` if the cell is not in its grid).
pub fn cell_survival(
    instance: &InstanceResults,
    direction: Direction,
    magnitude: f64,
) -> Option<f64> {
    instance.cell(direction, magnitude).map(|c| c.survival_pct)
}

/// Survival of one cell aggregated across instances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CellSummary {
    /// Direction.
    pub direction: Direction,
    /// Magnitude (m/s).
    pub magnitude: f64,
    /// Survival % mean and sample SD across instances.
    pub survival: MeanSd,
}

/// One point of a survival curve aggregated across instances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Magnitude (m/s).
    pub magnitude: f64,
    /// Survival % mean and sample SD across instances.
    pub survival: MeanSd,
    /// Whether this point comes from the c50 extension (not part of the grid score).
    pub extension: bool,
}

/// The survival threshold c50 of one curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct C50 {
    /// Interpolated magnitude (m/s), or the largest tested magnitude when censored.
    pub value: f64,
    /// True when the curve never drops below 50 %: the threshold lies beyond `value`.
    pub censored: bool,
}

/// c50 of one direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DirectionC50 {
    /// Direction.
    pub direction: Direction,
    /// Its threshold.
    pub c50: C50,
}

/// Difference in c50 between an arm and a reference for one direction (Fig. 5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct C50Delta {
    /// Direction.
    pub direction: Direction,
    /// Reference threshold.
    pub reference: C50,
    /// Arm threshold.
    pub arm: C50,
    /// arm − reference (m/s).
    pub delta: f64,
    /// True when either side is censored, so `delta` is only a bound.
    pub censored: bool,
}

/// c50 by linear interpolation at the FIRST downward crossing of 50 % of `points` (magnitude, survival %).
///
/// * Points are sorted by magnitude first. The crossing is the first point with survival < 50 %;
///   c50 interpolates linearly between it and the previous point (whose survival is ≥ 50 %).
///   Later recrossings are ignored.
/// * If already the first point is below 50 %, the interpolation starts from an implied 100 %
///   survival at magnitude 0 (no disturbance, no fall), i.e. c50 = 50·m₁ / (100 − s₁).
/// * If no point is below 50 %, the result is right-censored at the largest magnitude.
/// * Returns `None` for an empty curve.
pub fn c50_from_curve(points: &[(f64, f64)]) -> Option<C50> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let last = pts.last()?.0;
    let t = SURVIVAL_THRESHOLD_PCT;
    let mut prev = (0.0, 100.0);
    for &(m, s) in &pts {
        if s < t {
            let (m0, s0) = prev;
            let value = m0 + (s0 - t) / (s0 - s) * (m - m0);
            return Some(C50 {
                value,
                censored: false,
            });
        }
        prev = (m, s);
    }
    Some(C50 {
        value: last,
        censored: true,
    })
}

/// c50 of one instance in one direction over its grid curve followed by its own extension points.
pub fn instance_c50(instance: &InstanceResults, direction: Direction) -> Option<C50> {
    let mut pts = instance.grid_curve(direction);
    pts.extend(instance.extension_curve(direction));
    c50_from_curve(&pts)
}

/// The largest scored magnitude through which an instance survived every episode of every
/// direction (the paper's "survives every episode in every direction through 2.0 m/s"): every
/// cell at or below it is at 100 %. `None` when a cell of the smallest magnitude already lost
/// an episode (or the grid has no cells).
pub fn full_survival_through(instance: &InstanceResults) -> Option<f64> {
    let mut mags: Vec<f64> = instance.cells.iter().map(|c| c.magnitude).collect();
    mags.sort_by(f64::total_cmp);
    mags.dedup_by(|a, b| magnitude_key(*a) == magnitude_key(*b));
    let mut through = None;
    for m in mags {
        let all_survived = instance
            .cells
            .iter()
            .filter(|c| magnitude_key(c.magnitude) == magnitude_key(m))
            .all(|c| c.survived == c.episodes);
        if !all_survived {
            break;
        }
        through = Some(m);
    }
    through
}

impl ResultSet {
    /// Creates a result set.
    pub fn new(controller: impl Into<String>, instances: Vec<InstanceResults>) -> Self {
        ResultSet {
            controller: controller.into(),
            instances,
        }
    }

    /// Checks that there is at least one instance and that all share directions and magnitudes.
    pub fn check_consistent(&self) -> Result<(), EvalError> {
        let what = || format!("result set `{}`", self.controller);
        let first = self
            .instances
            .first()
            .ok_or_else(|| EvalError::Inconsistent {
                what: what(),
                reason: "has no instances".into(),
            })?;
        let keys = |i: &InstanceResults| -> Vec<u64> {
            i.grid
                .magnitudes
                .iter()
                .map(|&m| magnitude_key(m))
                .collect()
        };
        for (k, inst) in self.instances.iter().enumerate().skip(1) {
            if inst.grid.directions != first.grid.directions || keys(inst) != keys(first) {
                return Err(EvalError::Inconsistent {
                    what: what(),
                    reason: format!(
                        "instance {k} (`{}`) was run on a different grid than instance 0 (`{}`)",
                        inst.instance, first.instance
                    ),
                });
            }
        }
        for (k, inst) in self.instances.iter().enumerate() {
            if let Some(dup) = self.instances[..k]
                .iter()
                .find(|o| o.instance == inst.instance)
            {
                return Err(EvalError::Inconsistent {
                    what: what(),
                    reason: format!("instance id `{}` appears twice", dup.instance),
                });
            }
        }
        Ok(())
    }

    /// Directions of the (shared) grid; empty for a set without instances.
    pub fn directions(&self) -> Vec<Direction> {
        self.instances
            .first()
            .map(|i| i.grid.directions.clone())
            .unwrap_or_default()
    }

    /// Grid magnitudes of the (shared) grid.
    pub fn magnitudes(&self) -> Vec<f64> {
        self.instances
            .first()
            .map(|i| i.grid.magnitudes.clone())
            .unwrap_or_default()
    }

    /// Per-instance grid scores G_k, in instance order.
    pub fn grid_scores(&self) -> Vec<f64> {
        self.instances.iter().map(grid_score).collect()
    }

    /// Mean ± sample SD of G_k across instances (Table IV).
    pub fn grid_score(&self) -> Result<MeanSd, EvalError> {
        self.check_consistent()?;
        Ok(MeanSd::from_values(&self.grid_scores()).expect("non-empty"))
    }

    /// Per-cell survival mean and sample SD across instances, direction-major.
    pub fn cell_summaries(&self) -> Result<Vec<CellSummary>, EvalError> {
        self.check_consistent()?;
        let mut out = Vec::new();
        for d in self.directions() {
            for p in self.mean_curve(d, false)? {
                out.push(CellSummary {
                    direction: d,
                    magnitude: p.magnitude,
                    survival: p.survival,
                });
            }
        }
        Ok(out)
    }

    /// The scored cell whose survival varies most across instances: the largest sample SD
    /// (Sec. IV-A's "maximum per-cell standard deviation"), the first such cell in
    /// direction-major order on a tie; `None` with a single instance.
    pub fn most_variable_cell(&self) -> Result<Option<CellSummary>, EvalError> {
        let mut best: Option<(f64, CellSummary)> = None;
        for c in self.cell_summaries()? {
            let Some(sd) = c.survival.sd else {
                return Ok(None);
            };
            if best.is_none_or(|(b, _)| sd > b) {
                best = Some((sd, c));
            }
        }
        Ok(best.map(|(_, c)| c))
    }

    /// Mean survival curve of one direction across instances, optionally followed by extension points.
    ///
    /// An extension magnitude is included only if every instance has it; the curve stops at the
    /// first extension magnitude some instance lacks (that instance already dropped below 50 %
    /// earlier, or its extension ended), so c50 is then censored there if not yet crossed.
    pub fn mean_curve(
        &self,
        direction: Direction,
        include_extension: bool,
    ) -> Result<Vec<CurvePoint>, EvalError> {
        self.check_consistent()?;
        if !self.directions().contains(&direction) {
            return Ok(Vec::new());
        }
        let mut out = Vec::new();
        for m in self.magnitudes() {
            let vals: Vec<f64> = self
                .instances
                .iter()
                .map(|i| cell_survival(i, direction, m))
                .collect::<Option<Vec<f64>>>()
                .ok_or_else(|| EvalError::Inconsistent {
                    what: format!("result set `{}`", self.controller),
                    reason: format!("some instance lacks cell {direction} {m} m/s"),
                })?;
            out.push(CurvePoint {
                magnitude: m,
                survival: MeanSd::from_values(&vals).expect("non-empty"),
                extension: false,
            });
        }
        if include_extension {
            let mut mags: Vec<f64> = self
                .instances
                .iter()
                .flat_map(|i| i.extension_curve(direction).into_iter().map(|p| p.0))
                .collect();
            mags.sort_by(|a, b| a.total_cmp(b));
            mags.dedup_by(|a, b| magnitude_key(*a) == magnitude_key(*b));
            for m in mags {
                let vals: Option<Vec<f64>> = self
                    .instances
                    .iter()
                    .map(|i| {
                        i.extension_curve(direction)
                            .into_iter()
                            .find(|p| magnitude_key(p.0) == magnitude_key(m))
                            .map(|p| p.1)
                    })
                    .collect();
                let Some(vals) = vals else { break };
                out.push(CurvePoint {
                    magnitude: m,
                    survival: MeanSd::from_values(&vals).expect("non-empty"),
                    extension: true,
                });
            }
        }
        Ok(out)
    }

    /// c50 of every grid direction on the mean curve, extension points included.
    pub fn c50_by_direction(&self) -> Result<Vec<DirectionC50>, EvalError> {
        let mut out = Vec::new();
        for d in self.directions() {
            let pts: Vec<(f64, f64)> = self
                .mean_curve(d, true)?
                .iter()
                .map(|p| (p.magnitude, p.survival.mean))
                .collect();
            if let Some(c50) = c50_from_curve(&pts) {
                out.push(DirectionC50 { direction: d, c50 });
            }
        }
        Ok(out)
    }

    /// c50 of one direction on the mean curve (extension included), if the direction was run.
    pub fn c50(&self, direction: Direction) -> Result<Option<C50>, EvalError> {
        Ok(self
            .c50_by_direction()?
            .into_iter()
            .find(|x| x.direction == direction)
            .map(|x| x.c50))
    }

    /// Undisturbed survival % across the instances that ran the control condition.
    pub fn undisturbed_survival(&self) -> Option<MeanSd> {
        let vals: Vec<f64> = self
            .instances
            .iter()
            .filter_map(|i| i.undisturbed.as_ref().map(|u| u.survival_pct))
            .collect();
        MeanSd::from_values(&vals)
    }
}

/// Per-direction c50 differences `arm − reference` for the directions both sets ran (Fig. 5).
pub fn c50_deltas(reference: &ResultSet, arm: &ResultSet) -> Result<Vec<C50Delta>, EvalError> {
    let r = reference.c50_by_direction()?;
    let a = arm.c50_by_direction()?;
    Ok(r.iter()
        .filter_map(|rc| {
            a.iter()
                .find(|ac| ac.direction == rc.direction)
                .map(|ac| C50Delta {
                    direction: rc.direction,
                    reference: rc.c50,
                    arm: ac.c50,
                    delta: ac.c50.value - rc.c50.value,
                    censored: rc.c50.censored || ac.c50.censored,
                })
        })
        .collect())
}

/// One undisturbed full-trajectory trial's nominal characteristics (Fig. 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NominalRecord {
    /// Controller / arm name.
    pub controller: String,
    /// Trial index.
    pub episode: u32,
    /// Realised forward speed (m/s).
    pub forward_speed: f64,
    /// Joint-torque RMS (N·m).
    pub torque_rms: f64,
    /// Mean absolute mechanical power Σ|τ·q̇| (W).
    pub mean_abs_power: f64,
    /// Mechanical cost of transport ∫Σ|τ q̇| dt / (m g D_xy).
    pub cost_of_transport: f64,
    /// The trial ended in a fall before its duration; its figures cover the time until then.
    /// Written only when true (files from before the field read as `false`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fell: bool,
}

/// Per-controller means of the nominal characteristics, over the trials that did not fall
/// (the speed a controller tracks; a fallen trial's figures are of a shorter walk). Where
/// every trial fell, over all of them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NominalMeans {
    /// Controller / arm name.
    pub controller: String,
    /// Number of trials.
    pub episodes: usize,
    /// Trials that ended in a fall (written only when some did).
    #[serde(default, skip_serializing_if = "is_zero_count")]
    pub fell: usize,
    /// Mean forward speed (m/s).
    pub forward_speed: f64,
    /// Mean torque RMS (N·m).
    pub torque_rms: f64,
    /// Mean absolute power (W).
    pub mean_abs_power: f64,
    /// Mean cost of transport.
    pub cost_of_transport: f64,
}

fn is_zero_count(n: &usize) -> bool {
    *n == 0
}

/// Per-controller means, controllers in order of first appearance.
pub fn nominal_means(records: &[NominalRecord]) -> Vec<NominalMeans> {
    let mut names: Vec<&str> = Vec::new();
    for r in records {
        if !names.contains(&r.controller.as_str()) {
            names.push(&r.controller);
        }
    }
    names
        .into_iter()
        .map(|name| {
            let all: Vec<&NominalRecord> =
                records.iter().filter(|r| r.controller == name).collect();
            let fell = all.iter().filter(|r| r.fell).count();
            let rs: Vec<&NominalRecord> = if fell < all.len() {
                all.iter().copied().filter(|r| !r.fell).collect()
            } else {
                all.clone()
            };
            let n = rs.len() as f64;
            let mean = |f: fn(&NominalRecord) -> f64| rs.iter().map(|r| f(r)).sum::<f64>() / n;
            NominalMeans {
                controller: name.to_string(),
                episodes: all.len(),
                fell,
                forward_speed: mean(|r| r.forward_speed),
                torque_rms: mean(|r| r.torque_rms),
                mean_abs_power: mean(|r| r.mean_abs_power),
                cost_of_transport: mean(|r| r.cost_of_transport),
            }
        })
        .collect()
}
