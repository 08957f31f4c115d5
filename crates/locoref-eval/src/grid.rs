//! The disturbance grid: directions, magnitudes, cells and per-episode seeds.

use crate::EvalError;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// What a direction's vector changes at onset: the base's linear velocity (a push, eq. 10) or
/// its body-frame angular velocity (a rotational kick).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DirectionKind {
    /// Δv_b, linear velocity (m/s).
    Linear,
    /// Δω_b, angular velocity about the body axes (rad/s).
    Angular,
}

impl DirectionKind {
    /// Unit of a magnitude of this kind ("m/s" or "rad/s").
    pub fn unit(self) -> &'static str {
        match self {
            DirectionKind::Linear => "m/s",
            DirectionKind::Angular => "rad/s",
        }
    }
}

/// Direction components are stored in units of 10⁻⁹, so a direction has an exact identity
/// (equality, hashing, cache names) and the cardinal axes are exact.
const DIR_UNITS: f64 = 1e9;

/// A disturbance direction: a body-frame unit vector of linear (push) or angular (kick)
/// velocity change, with a readable name.
///
/// The paper's six ([`Direction::ALL`]) are the signed body axes of linear velocity; they keep
/// their names (forward, …) and serialise as before (a bare name). Any other direction
/// serialises as `{"name", "kind", "vector"}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Direction {
    kind: DirectionKind,
    units: [i64; 3],
}

const fn axis(kind: DirectionKind, i: usize, sign: i64) -> Direction {
    let mut units = [0i64; 3];
    units[i] = sign * DIR_UNITS as i64;
    Direction { kind, units }
}

#[allow(non_upper_case_globals)]
impl Direction {
    /// +x (body forward).
    pub const Forward: Direction = axis(DirectionKind::Linear, 0, 1);
    /// -x.
    pub const Backward: Direction = axis(DirectionKind::Linear, 0, -1);
    /// +y (body left).
    pub const Left: Direction = axis(DirectionKind::Linear, 1, 1);
    /// -y.
    pub const Right: Direction = axis(DirectionKind::Linear, 1, -1);
    /// +z (body up).
    pub const Up: Direction = axis(DirectionKind::Linear, 2, 1);
    /// -z.
    pub const Down: Direction = axis(DirectionKind::Linear, 2, -1);
    /// +roll: angular velocity about +x (left side up).
    pub const RollPos: Direction = axis(DirectionKind::Angular, 0, 1);
    /// -roll.
    pub const RollNeg: Direction = axis(DirectionKind::Angular, 0, -1);
    /// +pitch: angular velocity about +y (nose down).
    pub const PitchPos: Direction = axis(DirectionKind::Angular, 1, 1);
    /// -pitch.
    pub const PitchNeg: Direction = axis(DirectionKind::Angular, 1, -1);
    /// +yaw: angular velocity about +z (turning left).
    pub const YawPos: Direction = axis(DirectionKind::Angular, 2, 1);
    /// -yaw.
    pub const YawNeg: Direction = axis(DirectionKind::Angular, 2, -1);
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

    /// The six rotational kicks: ± roll, ± pitch, ± yaw (body axes).
    pub const ANGULAR: [Direction; 6] = [
        Direction::RollPos,
        Direction::RollNeg,
        Direction::PitchPos,
        Direction::PitchNeg,
        Direction::YawPos,
        Direction::YawNeg,
    ];

    /// The direction of body-frame vector `v` (normalised); refuses a zero or non-finite one.
    pub fn from_vector(kind: DirectionKind, v: [f64; 3]) -> Result<Direction, EvalError> {
        let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if !norm.is_finite() || v.iter().any(|c| !c.is_finite()) {
            return Err(EvalError::InvalidArgument {
                name: "direction",
                reason: format!("vector {v:?} is not finite"),
            });
        }
        if norm < 1e-6 {
            return Err(EvalError::InvalidArgument {
                name: "direction",
                reason: format!("vector {v:?} is (nearly) zero and has no direction"),
            });
        }
        let units = v.map(|c| (c / norm * DIR_UNITS).round() as i64);
        Ok(Direction { kind, units })
    }

    /// The horizontal linear direction at `heading` radians from body forward, counter-clockwise
    /// (towards left).
    pub fn heading(heading: f64) -> Direction {
        let d = Direction::from_vector(DirectionKind::Linear, [heading.cos(), heading.sin(), 0.0]);
        d.expect("a heading is a unit vector")
    }

    /// Linear push or rotational kick.
    pub fn kind(self) -> DirectionKind {
        self.kind
    }

    /// Body-frame unit vector: forward +x, left +y, up +z (for a kick: the rotation axis).
    pub fn unit_vector(self) -> [f64; 3] {
        self.units.map(|u| u as f64 / DIR_UNITS)
    }

    /// Heading in the body's horizontal plane, degrees in [0, 360) counter-clockwise from
    /// forward, when this is a horizontal linear direction.
    pub fn heading_deg(self) -> Option<f64> {
        if self.kind != DirectionKind::Linear || self.units[2] != 0 {
            return None;
        }
        let v = self.unit_vector();
        let deg = v[1].atan2(v[0]).to_degrees();
        Some(if deg < -1e-9 {
            deg + 360.0
        } else {
            deg.max(0.0)
        })
    }

    fn axis_index(self) -> Option<usize> {
        let set = match self.kind {
            DirectionKind::Linear => &Direction::ALL,
            DirectionKind::Angular => &Direction::ANGULAR,
        };
        set.iter().position(|&d| d == self)
    }

    /// Whether this is one of the paper's six ([`Direction::ALL`]).
    pub fn is_paper(self) -> bool {
        self.kind == DirectionKind::Linear && self.axis_index().is_some()
    }

    /// Name used in JSON, CSV and file names: forward, …, down; roll_pos, …, yaw_neg;
    /// `heading_022.5` (a horizontal push, degrees); `vec_<x>_<y>_<z>` / `rot_<x>_<y>_<z>`
    /// (any other push or kick, four decimals).
    pub fn name(self) -> String {
        const LINEAR: [&str; 6] = ["forward", "backward", "left", "right", "up", "down"];
        const ANGULAR: [&str; 6] = [
            "roll_pos",
            "roll_neg",
            "pitch_pos",
            "pitch_neg",
            "yaw_pos",
            "yaw_neg",
        ];
        if let Some(i) = self.axis_index() {
            return match self.kind {
                DirectionKind::Linear => LINEAR[i],
                DirectionKind::Angular => ANGULAR[i],
            }
            .to_string();
        }
        if let Some(h) = self.heading_deg() {
            return format!("heading_{h:05.1}");
        }
        let v = self.unit_vector();
        let prefix = match self.kind {
            DirectionKind::Linear => "vec",
            DirectionKind::Angular => "rot",
        };
        format!("{prefix}_{:.4}_{:.4}_{:.4}", v[0], v[1], v[2])
    }

    /// Short column label used in tables and figures (Fwd, Back, …; Roll+, …; 22.5°; the name).
    pub fn short_label(self) -> String {
        const LINEAR: [&str; 6] = ["Fwd", "Back", "Left", "Right", "Up", "Down"];
        const ANGULAR: [&str; 6] = ["Roll+", "Roll-", "Pitch+", "Pitch-", "Yaw+", "Yaw-"];
        if let Some(i) = self.axis_index() {
            return match self.kind {
                DirectionKind::Linear => LINEAR[i],
                DirectionKind::Angular => ANGULAR[i],
            }
            .to_string();
        }
        match self.heading_deg() {
            Some(h) => format!("{h:.1}°"),
            None => self.name(),
        }
    }

    /// Position in [`Direction::ALL`] (linear) or [`Direction::ANGULAR`] (0..6); 6 for any
    /// other direction.
    pub fn index(self) -> usize {
        self.axis_index().unwrap_or(6)
    }

    /// Sort key: the paper's six first in table order, then kicks, then the rest by vector.
    fn order_key(self) -> (u8, usize, [i64; 3]) {
        match (self.kind, self.axis_index()) {
            (DirectionKind::Linear, Some(i)) => (0, i, [0; 3]),
            (DirectionKind::Angular, Some(i)) => (1, i, [0; 3]),
            (DirectionKind::Linear, None) => (2, 0, self.units),
            (DirectionKind::Angular, None) => (3, 0, self.units),
        }
    }
}

impl PartialOrd for Direction {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Direction {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.order_key().cmp(&other.order_key())
    }
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

impl FromStr for Direction {
    type Err = EvalError;

    /// Parses a name as [`Direction::name`] or [`Direction::short_label`] writes it.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let lower = s.trim().to_ascii_lowercase();
        if let Some(d) = Direction::ALL
            .into_iter()
            .chain(Direction::ANGULAR)
            .find(|d| d.name() == lower || d.short_label().to_ascii_lowercase() == lower)
        {
            return Ok(d);
        }
        let bad = || EvalError::InvalidArgument {
            name: "direction",
            reason: format!(
                "unknown direction `{s}` (expected forward, backward, left, right, up, down, \
                 roll_pos, …, yaw_neg, heading_<degrees>, vec_<x>_<y>_<z> or rot_<x>_<y>_<z>)"
            ),
        };
        if let Some(h) = lower.strip_prefix("heading_") {
            let deg: f64 = h.parse().map_err(|_| bad())?;
            if !deg.is_finite() {
                return Err(bad());
            }
            return Ok(Direction::heading(deg.to_radians()));
        }
        let (kind, rest) = if let Some(r) = lower.strip_prefix("vec_") {
            (DirectionKind::Linear, r)
        } else if let Some(r) = lower.strip_prefix("rot_") {
            (DirectionKind::Angular, r)
        } else {
            return Err(bad());
        };
        let c: Vec<f64> = rest
            .split('_')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|_| bad())?;
        let [x, y, z] = c[..] else { return Err(bad()) };
        Direction::from_vector(kind, [x, y, z])
    }
}

/// Serialised form of a direction: a paper direction's bare name, or name, kind and vector.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum DirectionRepr {
    Name(String),
    Full {
        name: String,
        kind: DirectionKind,
        vector: [f64; 3],
    },
}

impl Serialize for Direction {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.is_paper() {
            return s.serialize_str(&self.name());
        }
        DirectionRepr::Full {
            name: self.name(),
            kind: self.kind,
            vector: self.unit_vector(),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Direction {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        match DirectionRepr::deserialize(d)? {
            DirectionRepr::Name(n) => n.parse().map_err(D::Error::custom),
            DirectionRepr::Full { name, kind, vector } => {
                let dir = Direction::from_vector(kind, vector).map_err(D::Error::custom)?;
                if dir.name() != name {
                    return Err(D::Error::custom(format!(
                        "direction `{name}` has vector {vector:?}, which is `{}`",
                        dir.name()
                    )));
                }
                Ok(dir)
            }
        }
    }
}

/// A set of disturbance directions as `--directions` spells it.
///
/// * `cardinal`: the paper's six (linear) — or, for rotational kicks, ± roll, pitch, yaw;
/// * `horizontal:N`: N unit vectors evenly spaced in the body's horizontal plane, starting
///   forward, counter-clockwise (`horizontal:4` is forward, left, backward, right: the paper's
///   cells exactly);
/// * `x,y,z;x,y,z;…`: explicit body-frame vectors, normalised.
pub fn parse_directions(spec: &str, kind: DirectionKind) -> Result<Vec<Direction>, EvalError> {
    let bad = |reason: String| EvalError::InvalidArgument {
        name: "directions",
        reason,
    };
    let s = spec.trim();
    let dirs = if s.eq_ignore_ascii_case("cardinal") {
        match kind {
            DirectionKind::Linear => Direction::ALL.to_vec(),
            DirectionKind::Angular => Direction::ANGULAR.to_vec(),
        }
    } else if let Some(n) = s.strip_prefix("horizontal:") {
        if kind != DirectionKind::Linear {
            return Err(bad(format!(
                "`{s}`: horizontal directions are pushes; a rotational kick takes `cardinal` or vectors"
            )));
        }
        let n: u32 = n
            .trim()
            .parse()
            .map_err(|_| bad(format!("`{s}`: N in horizontal:N must be a whole number")))?;
        if n == 0 {
            return Err(bad("`horizontal:0`: N must be at least 1".into()));
        }
        (0..n)
            .map(|k| Direction::heading(std::f64::consts::TAU * k as f64 / n as f64))
            .collect()
    } else {
        let mut out = Vec::new();
        for (i, part) in s.split(';').enumerate() {
            let c: Vec<f64> = part
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    bad(format!(
                        "`{s}`: vector {} (`{part}`) is not three numbers x,y,z (or use cardinal or horizontal:N)",
                        i + 1
                    ))
                })?;
            let [x, y, z] = c[..] else {
                return Err(bad(format!(
                    "`{s}`: vector {} (`{part}`) has {} components, expected 3",
                    i + 1,
                    c.len()
                )));
            };
            let d = Direction::from_vector(kind, [x, y, z])
                .map_err(|e| bad(format!("`{s}`: vector {}: {e}", i + 1)))?;
            out.push(d);
        }
        out
    };
    for (i, d) in dirs.iter().enumerate() {
        if let Some(j) = dirs[..i].iter().position(|o| o.name() == d.name()) {
            return Err(bad(format!(
                "`{s}`: vectors {} and {} are the same direction `{d}`",
                j + 1,
                i + 1
            )));
        }
    }
    Ok(dirs)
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

    /// The rotational-kick grid: ± roll, pitch, yaw × 2..=20 rad/s in 2 rad/s steps × 100
    /// episodes, undisturbed, extension to 40 rad/s (a range that brackets the backbone's
    /// c50 about roll and pitch; see docs/results/beyond-paper/).
    pub fn angular() -> Self {
        GridSpec {
            directions: Direction::ANGULAR.to_vec(),
            magnitudes: (1..=10).map(|i| 2.0 * i as f64).collect(),
            episodes_per_cell: 100,
            include_undisturbed: true,
            extension: Some(ExtensionSpec {
                step: 2.0,
                max: 40.0,
            }),
        }
    }

    /// The quick rotational-kick grid: ± roll, pitch, yaw × {4, 8, 12, 16} rad/s × 10
    /// episodes, undisturbed, extension to 32 rad/s.
    pub fn angular_quick() -> Self {
        GridSpec {
            directions: Direction::ANGULAR.to_vec(),
            magnitudes: vec![4.0, 8.0, 12.0, 16.0],
            episodes_per_cell: 10,
            include_undisturbed: true,
            extension: Some(ExtensionSpec {
                step: 4.0,
                max: 32.0,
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
            if self.directions[..i].iter().any(|o| o.name() == d.name()) {
                return Err(bad("directions", format!("`{d}` is listed twice")));
            }
            if d.kind() != self.directions[0].kind() {
                return Err(bad(
                    "directions",
                    format!("`{d}` mixes pushes and rotational kicks in one grid"),
                ));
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
    /// Direction codes: 0 undisturbed, 1 forward, 2 backward, 3 left, 4 right, 5 up, 6 down;
    /// any other direction: 7 + the low 31 bits of the FNV-1a hash of its name.
    pub fn key(&self) -> u64 {
        match self.direction {
            None => 0,
            Some(d) => {
                let code = if d.is_paper() {
                    d.index() as u64 + 1
                } else {
                    7 + (fnv1a64(d.name().as_bytes()) & 0x7FFF_FFFF)
                };
                (code << 32) | (magnitude_key(self.magnitude) & 0xFFFF_FFFF)
            }
        }
    }

    /// Human-readable label, e.g. `left 4.000 m/s` or `undisturbed`.
    pub fn label(&self) -> String {
        match self.direction {
            None => "undisturbed".to_string(),
            Some(d) => format!("{d} {:.3} {}", self.magnitude, d.kind().unit()),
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

pub use locoref_io::fnv1a64;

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
