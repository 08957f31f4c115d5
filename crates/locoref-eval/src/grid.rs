//! The disturbance grid: directions, magnitudes, cells and per-episode seeds.

use crate::EvalError;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// One of the six signed cardinal disturbance directions, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// +x (body forward).
    Forward,
    /// -x.
    Backward,
    /// +y (body left).
    Left,
    /// -y.
    Right,
    /// +z (body up).
    Up,
    /// -z.
    Down,
}

impl Direction {
    /// All six directions in the paper's order (Fwd, Back, Left, Right, Up, Down).
    pub const ALL: [Direction; 6] = [
        Direction::Forward,
        Direction::Backward,
        Direction::Left,
        Direction::Right,
        Direction::Up,
        Direction::Down,
    ];

    /// Body-frame unit vector: forward +x, left +y, up +z.
    pub fn unit_vector(self) -> [f64; 3] {
        match self {
            Direction::Forward => [1.0, 0.0, 0.0],
            Direction::Backward => [-1.0, 0.0, 0.0],
            Direction::Left => [0.0, 1.0, 0.0],
            Direction::Right => [0.0, -1.0, 0.0],
            Direction::Up => [0.0, 0.0, 1.0],
            Direction::Down => [0.0, 0.0, -1.0],
        }
    }

    /// Lower-case name used in JSON, CSV and file names ("forward", ...).
    pub fn name(self) -> &'static str {
        match self {
            Direction::Forward => "forward",
            Direction::Backward => "backward",
            Direction::Left => "left",
            Direction::Right => "right",
            Direction::Up => "up",
            Direction::Down => "down",
        }
    }

    /// Short column label used in tables and figures (Fwd, Back, Left, Right, Up, Down).
    pub fn short_label(self) -> &'static str {
        match self {
            Direction::Forward => "Fwd",
            Direction::Backward => "Back",
            Direction::Left => "Left",
            Direction::Right => "Right",
            Direction::Up => "Up",
            Direction::Down => "Down",
        }
    }

    /// Position in [`Direction::ALL`] (0..6).
    pub fn index(self) -> usize {
        match self {
            Direction::Forward => 0,
            Direction::Backward => 1,
            Direction::Left => 2,
            Direction::Right => 3,
            Direction::Up => 4,
            Direction::Down => 5,
        }
    }
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Direction {
    type Err = EvalError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let lower = s.trim().to_ascii_lowercase();
        Direction::ALL
            .into_iter()
            .find(|d| d.name() == lower || d.short_label().to_ascii_lowercase() == lower)
            .ok_or_else(|| EvalError::InvalidArgument {
                name: "direction",
                reason: format!(
                    "unknown direction `{s}` (expected forward, backward, left, right, up or down)"
                ),
            })
    }
}

/// How far the c50 extension continues past the grid's largest magnitude.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExtensionSpec {
    /// Magnitude increment beyond the grid's largest magnitude (m/s).
    pub step: f64,
    /// Largest extension magnitude (m/s, inclusive).
    pub max: f64,
}

/// The evaluation grid: directions × magnitudes, episodes per cell, undisturbed control, extension.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// Disturbance directions, in table order.
    pub directions: Vec<Direction>,
    /// Disturbance magnitudes |Δv_b| in m/s, strictly ascending.
    pub magnitudes: Vec<f64>,
    /// Episodes per cell (also per undisturbed and extension cell).
    pub episodes_per_cell: u32,
    /// Whether the undisturbed control condition is run (excluded from the grid score).
    pub include_undisturbed: bool,
    /// Optional c50 extension beyond the largest magnitude (excluded from the grid score).
    pub extension: Option<ExtensionSpec>,
}

/// Magnitudes are identified by their value rounded to this many units per m/s (millimetres per second).
const MAG_UNITS_PER_MPS: f64 = 1000.0;

impl GridSpec {
    /// The paper's protocol: 6 directions × 0.5..=5.0 m/s in 0.5 steps × 100 episodes, undisturbed, extension to 8 m/s.
    pub fn paper() -> Self {
        GridSpec {
            directions: Direction::ALL.to_vec(),
            magnitudes: (1..=10).map(|i| i as f64 * 0.5).collect(),
            episodes_per_cell: 100,
            include_undisturbed: true,
            extension: Some(ExtensionSpec {
                step: 0.5,
                max: 8.0,
            }),
        }
    }

    /// A quick smoke-test grid: 6 directions × {1, 2, 3, 4} m/s × 10 episodes, undisturbed, extension to 6 m/s.
    pub fn quick() -> Self {
        GridSpec {
            directions: Direction::ALL.to_vec(),
            magnitudes: vec![1.0, 2.0, 3.0, 4.0],
            episodes_per_cell: 10,
            include_undisturbed: true,
            extension: Some(ExtensionSpec {
                step: 1.0,
                max: 6.0,
            }),
        }
    }

    /// Checks that directions are distinct, magnitudes positive and strictly ascending, and so on.
    pub fn validate(&self) -> Result<(), EvalError> {
        let bad = |field: &str, reason: String| EvalError::InvalidGrid {
            field: field.to_string(),
            reason,
        };
        if self.directions.is_empty() {
            return Err(bad("directions", "is empty".into()));
        }
        for (i, d) in self.directions.iter().enumerate() {
            if self.directions[..i].contains(d) {
                return Err(bad("directions", format!("`{d}` is listed twice")));
            }
        }
        if self.magnitudes.is_empty() {
            return Err(bad("magnitudes", "is empty".into()));
        }
        for (i, &m) in self.magnitudes.iter().enumerate() {
            if !m.is_finite() || m <= 0.0 {
                return Err(bad(
                    &format!("magnitudes[{i}]"),
                    format!("{m} is not a positive finite speed"),
                ));
            }
            if i > 0 && magnitude_key(m) <= magnitude_key(self.magnitudes[i - 1]) {
                return Err(bad(
                    &format!("magnitudes[{i}]"),
                    format!(
                        "{m} does not exceed the previous magnitude {} by at least 0.001 m/s (magnitudes must be strictly ascending)",
                        self.magnitudes[i - 1]
                    ),
                ));
            }
        }
        if self.episodes_per_cell == 0 {
            return Err(bad("episodes_per_cell", "must be at least 1".into()));
        }
        if let Some(ext) = &self.extension {
            if !ext.step.is_finite() || magnitude_key(ext.step) == 0 || ext.step < 0.0 {
                return Err(bad(
                    "extension.step",
                    format!("{} is not a positive step of at least 0.001 m/s", ext.step),
                ));
            }
            if !ext.max.is_finite() || ext.max <= self.max_magnitude() {
                return Err(bad(
                    "extension.max",
                    format!(
                        "{} must exceed the largest grid magnitude {}",
                        ext.max,
                        self.max_magnitude()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Largest grid magnitude (m/s); 0 for an empty grid.
    pub fn max_magnitude(&self) -> f64 {
        self.magnitudes.iter().copied().fold(0.0, f64::max)
    }

    /// Number of scored cells (directions × magnitudes; undisturbed and extension excluded).
    pub fn num_grid_cells(&self) -> usize {
        self.directions.len() * self.magnitudes.len()
    }

    /// Scored cells, direction-major (all magnitudes of the first direction, then the next, ...).
    pub fn grid_cells(&self) -> Vec<CellSpec> {
        self.directions
            .iter()
            .flat_map(|&d| self.magnitudes.iter().map(move |&m| CellSpec::new(d, m)))
            .collect()
    }

    /// The undisturbed control cell, when the grid includes it.
    pub fn undisturbed_cell(&self) -> Option<CellSpec> {
        self.include_undisturbed.then(CellSpec::undisturbed)
    }

    /// Extension magnitudes, ascending: max + step, max + 2 step, ... up to `extension.max` inclusive.
    pub fn extension_magnitudes(&self) -> Vec<f64> {
        let Some(ext) = &self.extension else {
            return Vec::new();
        };
        let base = self.max_magnitude();
        let limit = magnitude_key(ext.max);
        let mut out = Vec::new();
        if !(ext.step.is_finite() && ext.step > 0.0) {
            return out;
        }
        for k in 1.. {
            let m = round_magnitude(base + k as f64 * ext.step);
            if magnitude_key(m) > limit {
                break;
            }
            out.push(m);
        }
        out
    }
}

/// Rounds a magnitude to the 0.001 m/s resolution that identifies cells.
pub fn round_magnitude(m: f64) -> f64 {
    (m * MAG_UNITS_PER_MPS).round() / MAG_UNITS_PER_MPS
}

/// Integer identity of a magnitude: its value in mm/s, rounded.
pub fn magnitude_key(m: f64) -> u64 {
    (m * MAG_UNITS_PER_MPS).round().max(0.0) as u64
}

/// One evaluation condition: a direction and magnitude, or the undisturbed control.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CellSpec {
    /// Disturbance direction; `None` is the undisturbed control.
    pub direction: Option<Direction>,
    /// Disturbance magnitude |Δv_b| in m/s (0 for the undisturbed control).
    pub magnitude: f64,
}

impl CellSpec {
    /// A disturbed cell.
    pub fn new(direction: Direction, magnitude: f64) -> Self {
        CellSpec {
            direction: Some(direction),
            magnitude,
        }
    }

    /// The undisturbed control cell (no velocity change).
    pub fn undisturbed() -> Self {
        CellSpec {
            direction: None,
            magnitude: 0.0,
        }
    }

    /// Body-frame velocity change Δv_b (m/s) applied at onset, eq. (10); zero when undisturbed.
    pub fn dv_b(&self) -> [f64; 3] {
        match self.direction {
            None => [0.0; 3],
            Some(d) => d.unit_vector().map(|c| c * self.magnitude),
        }
    }

    /// Whether two cells denote the same condition (same direction, magnitude equal to 0.001 m/s).
    pub fn same_cell(&self, other: &CellSpec) -> bool {
        self.direction == other.direction && self.key() == other.key()
    }

    /// 64-bit cell identity used in seed derivation: (direction code << 32) | magnitude in mm/s.
    ///
    /// Direction codes: 0 undisturbed, 1 forward, 2 backward, 3 left, 4 right, 5 up, 6 down.
    pub fn key(&self) -> u64 {
        match self.direction {
            None => 0,
            Some(d) => {
                ((d.index() as u64 + 1) << 32) | (magnitude_key(self.magnitude) & 0xFFFF_FFFF)
            }
        }
    }

    /// Human-readable label, e.g. `left 4.000 m/s` or `undisturbed`.
    pub fn label(&self) -> String {
        match self.direction {
            None => "undisturbed".to_string(),
            Some(d) => format!("{d} {:.3} m/s", self.magnitude),
        }
    }

    /// File-name stem, e.g. `left_4.000` or `undisturbed`.
    pub fn file_stem(&self) -> String {
        match self.direction {
            None => "undisturbed".to_string(),
            Some(d) => format!("{d}_{:.3}", round_magnitude(self.magnitude)),
        }
    }
}

/// SplitMix64 finalizer (Steele, Lea & Flood 2014): a bijective 64-bit mix.
///
/// `z = x + 0x9E3779B97F4A7C15; z = (z ^ z>>30) * 0xBF58476D1CE4E5B9; z = (z ^ z>>27) * 0x94D049BB133111EB; z ^ z>>31`.
pub fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// 64-bit FNV-1a hash of a byte string (offset basis 0xcbf29ce484222325, prime 0x100000001b3).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Deterministic seed of one episode, independent of execution order and thread count.
///
/// `seed = m(m(m(base_seed) ^ fnv1a64(instance)) ^ episode)` with `m` = [`splitmix64`].
///
/// The seed does not depend on the cell: episode `i` of every cell (grid, extension or
/// undisturbed) starts from the same initial pose, joint angles, command, onset and noise
/// stream, and the cells differ only in the disturbance applied at onset (common random
/// numbers). Per-cell survival estimates are unchanged in expectation; differences between
/// cells are measured with less variance; and a runner may simulate the pre-disturbance part of
/// episode `i` once and branch it into every cell.
pub fn episode_seed(base_seed: u64, instance: &str, episode: u32) -> u64 {
    let h = splitmix64(base_seed);
    let h = splitmix64(h ^ fnv1a64(instance.as_bytes()));
    splitmix64(h ^ episode as u64)
}
