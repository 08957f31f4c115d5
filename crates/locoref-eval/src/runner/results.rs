//! What a run produces: episode outcomes and records, cell results, instance results.

use crate::grid::{CellSpec, Direction, GridSpec};
use crate::recovery::{CellRecovery, RecoveryRecord};
use crate::EvalError;
use serde::{Deserialize, Serialize};

/// What one simulated episode produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeOutcome {
    /// Whether the episode completed the post-disturbance window without a fall.
    pub survived: bool,
    /// Why it failed (e.g. "roll", "base_contact"), if it did.
    pub fall_reason: Option<String>,
    /// Time of the fall (s after episode start), if it fell.
    pub fall_time: Option<f64>,
    /// How a surviving episode returned to its command (only when recovery is measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovery: Option<RecoveryRecord>,
}

/// One episode as stored in caches and results: its index, seed and outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Episode index inside its cell (0-based).
    pub index: u32,
    /// Seed the runner was given.
    pub seed: u64,
    /// Whether the episode survived.
    pub survived: bool,
    /// Fall reason, if any.
    pub fall_reason: Option<String>,
    /// Fall time (s), if any.
    pub fall_time: Option<f64>,
    /// Return to the commanded motion of a surviving episode (only when measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovery: Option<RecoveryRecord>,
}

/// All episodes of one cell with their survival count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellResult {
    /// Disturbance direction (`null` for the undisturbed control).
    pub direction: Option<Direction>,
    /// Disturbance magnitude (m/s).
    pub magnitude: f64,
    /// Number of episodes.
    pub episodes: u32,
    /// Number of surviving episodes.
    pub survived: u32,
    /// 100 · survived / episodes.
    pub survival_pct: f64,
    /// Recovery statistics of the surviving episodes (only when measured; absent otherwise,
    /// so such a cell serialises as before).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovery: Option<CellRecovery>,
    /// Every episode, in index order.
    pub outcomes: Vec<EpisodeRecord>,
}

impl CellResult {
    /// Builds a cell result from its episode records (in index order).
    pub fn from_records(cell: &CellSpec, outcomes: Vec<EpisodeRecord>) -> Self {
        let episodes = outcomes.len() as u32;
        let survived = outcomes.iter().filter(|o| o.survived).count() as u32;
        let recovered: Vec<RecoveryRecord> = outcomes
            .iter()
            .filter(|o| o.survived)
            .filter_map(|o| o.recovery)
            .collect();
        CellResult {
            direction: cell.direction,
            magnitude: cell.magnitude,
            episodes,
            survived,
            survival_pct: pct(survived, episodes),
            recovery: CellRecovery::from_records(&recovered),
            outcomes,
        }
    }

    /// The cell this result belongs to.
    pub fn cell(&self) -> CellSpec {
        CellSpec {
            direction: self.direction,
            magnitude: self.magnitude,
        }
    }

    /// Checks the stored counts against the episode list; `field` prefixes error field names.
    pub fn check_consistent(&self, field: &str) -> Result<(), EvalError> {
        let bad = |f: &str, reason: String| EvalError::InvalidResults {
            path: None,
            field: format!("{field}.{f}"),
            reason,
        };
        if self.outcomes.len() != self.episodes as usize {
            return Err(bad(
                "episodes",
                format!(
                    "is {} but {} outcomes are listed",
                    self.episodes,
                    self.outcomes.len()
                ),
            ));
        }
        for (i, o) in self.outcomes.iter().enumerate() {
            if o.index as usize != i {
                return Err(bad(
                    &format!("outcomes[{i}].index"),
                    format!("is {}, expected {i}", o.index),
                ));
            }
        }
        let survived = self.outcomes.iter().filter(|o| o.survived).count() as u32;
        if survived != self.survived {
            return Err(bad(
                "survived",
                format!(
                    "is {} but {survived} listed outcomes survived",
                    self.survived
                ),
            ));
        }
        let expect = pct(self.survived, self.episodes);
        if (self.survival_pct - expect).abs() > 1e-6 {
            return Err(bad(
                "survival_pct",
                format!(
                    "is {} but survived/episodes gives {expect}",
                    self.survival_pct
                ),
            ));
        }
        Ok(())
    }
}

fn pct(survived: u32, episodes: u32) -> f64 {
    if episodes == 0 {
        0.0
    } else {
        100.0 * survived as f64 / episodes as f64
    }
}

/// Everything one controller instance (one training seed, or one fixed controller) produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstanceResults {
    /// Instance id (e.g. "seed0"); part of every episode seed.
    pub instance: String,
    /// Base evaluation seed; part of every episode seed.
    pub base_seed: u64,
    /// The grid that was run.
    pub grid: GridSpec,
    /// The undisturbed control cell, when run.
    pub undisturbed: Option<CellResult>,
    /// Scored cells, in [`GridSpec::grid_cells`] order.
    pub cells: Vec<CellResult>,
    /// c50 extension cells (beyond the largest magnitude; not scored), direction-major, ascending.
    pub extension: Vec<CellResult>,
}

impl InstanceResults {
    /// The scored cell for `direction` at `magnitude` (to 0.001 m/s).
    pub fn cell(&self, direction: Direction, magnitude: f64) -> Option<&CellResult> {
        let want = CellSpec::new(direction, magnitude);
        self.cells.iter().find(|c| c.cell().same_cell(&want))
    }

    /// Survival curve of one direction over the grid magnitudes: (magnitude, survival %).
    pub fn grid_curve(&self, direction: Direction) -> Vec<(f64, f64)> {
        self.cells
            .iter()
            .filter(|c| c.direction == Some(direction))
            .map(|c| (c.magnitude, c.survival_pct))
            .collect()
    }

    /// Extension points of one direction: (magnitude, survival %), ascending.
    pub fn extension_curve(&self, direction: Direction) -> Vec<(f64, f64)> {
        self.extension
            .iter()
            .filter(|c| c.direction == Some(direction))
            .map(|c| (c.magnitude, c.survival_pct))
            .collect()
    }

    /// Checks internal consistency against the stored grid; `field` prefixes error field names.
    pub fn validate(&self, field: &str) -> Result<(), EvalError> {
        let bad = |f: String, reason: String| EvalError::InvalidResults {
            path: None,
            field: f,
            reason,
        };
        self.grid
            .validate()
            .map_err(|e| bad(format!("{field}.grid"), e.to_string()))?;
        let expected = self.grid.grid_cells();
        if self.cells.len() != expected.len() {
            return Err(bad(
                format!("{field}.cells"),
                format!(
                    "{} cells listed, the grid has {}",
                    self.cells.len(),
                    expected.len()
                ),
            ));
        }
        for (i, (c, e)) in self.cells.iter().zip(&expected).enumerate() {
            let f = format!("{field}.cells[{i}]");
            if !c.cell().same_cell(e) {
                return Err(bad(
                    f,
                    format!("is {}, expected {}", c.cell().label(), e.label()),
                ));
            }
            c.check_consistent(&f)?;
        }
        match (&self.undisturbed, self.grid.include_undisturbed) {
            (Some(u), _) => {
                if u.direction.is_some() {
                    return Err(bad(
                        format!("{field}.undisturbed.direction"),
                        "must be null".into(),
                    ));
                }
                u.check_consistent(&format!("{field}.undisturbed"))?;
            }
            (None, true) => {
                return Err(bad(
                    format!("{field}.undisturbed"),
                    "missing although grid.include_undisturbed is true".into(),
                ))
            }
            (None, false) => {}
        }
        let max_key = crate::grid::magnitude_key(self.grid.max_magnitude());
        for (i, c) in self.extension.iter().enumerate() {
            let f = format!("{field}.extension[{i}]");
            if c.direction.is_none() || crate::grid::magnitude_key(c.magnitude) <= max_key {
                return Err(bad(
                    f,
                    format!(
                        "{} is not beyond the largest grid magnitude",
                        c.cell().label()
                    ),
                ));
            }
            c.check_consistent(&f)?;
        }
        Ok(())
    }
}
