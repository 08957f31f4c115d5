//! The ground of an episode (`[terrain]`): the paper's plane, or a heightfield generated per
//! episode — random relief (`rough`), a ramp (`slope`) or a staircase (`steps`).
//!
//! The heightfield is a rectangle laid along the robot's starting heading: `back` metres behind
//! the spawn point to `length − back` ahead, `width` across, sampled every `resolution` metres.
//! A square of half-side `flat_start` around the spawn point is flat at z = 0, so the robot is
//! spawned exactly as on the plane; the terrain begins at its edge. Heights are a function of
//! the along-heading coordinate s and the lateral one t (both from the spawn point):
//!
//! - `rough`: value noise, uniform heights in [−amplitude/2, amplitude/2] at the nodes of a
//!   lattice of spacing `cell` (s = i·cell, t = j·cell), bilinear between them, blended in over
//!   one cell from the flat square's edge; the lattice values come from a hash of the
//!   episode's terrain seed and the node, so the ground needs no storage of its own;
//! - `slope`: h = ±tan(angle)·(|s| − flat_start)·sign(s) beyond the flat square, rising ahead
//!   (`up`) or falling ahead (`down`) — one straight ramp through the start;
//! - `steps`: h = ±step_height·⌈(|s| − flat_start)/step_run⌉·sign(s): the first riser at
//!   the flat square's edge, one every `step_run` metres (a riser spans one grid cell).
//!
//! Per episode the terrain seed is drawn from the environment's terrain stream (its own, so the
//! initial states, commands and pushes are those of the plane) and the field is turned to the
//! episode's initial yaw: every controller evaluated on an episode meets the same ground. The
//! samples are rewritten in place in the simulation's own model copy (no allocation). The
//! elevation scale and the grid are fixed by the configuration, so one compiled model serves
//! every episode and environment ([`model_for`]).

use locoref_model::{Go2Model, Go2Sim, Heightfield};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::Mutex;

/// Mixed into an environment's seed for its terrain stream.
const TERRAIN_STREAM: u64 = 0x7e44_a1f0_9d3c_5b21;
/// Most samples a terrain heightfield may have (the grid is stored per environment).
pub const MAX_SAMPLES: usize = 4_000_000;
/// The elevation scale of a field whose heights are all zero (MuJoCo needs it positive).
const FLAT_SCALE: f64 = 1e-6;

/// The kind of ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerrainKind {
    /// MuJoCo's infinite plane at z = 0 (the paper).
    #[default]
    Plane,
    /// Random relief (`amplitude`, `cell`).
    Rough,
    /// A ramp (`angle_deg`, `direction`).
    Slope,
    /// A staircase (`step_height`, `step_run`, `direction`).
    Steps,
}

/// Whether a slope or staircase rises or falls ahead of the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SlopeDirection {
    /// Rising along the starting heading.
    #[default]
    Up,
    /// Falling along the starting heading.
    Down,
}

impl SlopeDirection {
    /// +1 up, −1 down.
    pub fn sign(self) -> f64 {
        match self {
            SlopeDirection::Up => 1.0,
            SlopeDirection::Down => -1.0,
        }
    }
}

/// `[terrain]`: the ground of every episode (see the module docs). The default is the plane,
/// and the paper's configuration writes no `[terrain]` at all.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerrainConfig {
    /// The kind of ground.
    pub kind: TerrainKind,
    /// Length of the field along the starting heading (m).
    pub length: f64,
    /// How much of `length` lies behind the spawn point (m).
    pub back: f64,
    /// Width of the field across the starting heading (m), centred on the spawn point.
    pub width: f64,
    /// Grid spacing of the heightfield (m).
    pub resolution: f64,
    /// Half-side of the flat square at z = 0 around the spawn point (m).
    pub flat_start: f64,
    /// `rough`: peak-to-peak height of the relief (m).
    pub amplitude: f64,
    /// `rough`: spacing of the random lattice (m), at least `resolution`.
    pub cell: f64,
    /// `slope`: inclination (degrees), in (0, 45].
    pub angle_deg: f64,
    /// `slope`, `steps`: rising or falling ahead.
    pub direction: SlopeDirection,
    /// `steps`: riser height (m).
    pub step_height: f64,
    /// `steps`: tread depth (m).
    pub step_run: f64,
    /// Depth of the heightfield's solid below its lowest possible point (m).
    pub base_depth: f64,
}

impl Default for TerrainConfig {
    fn default() -> Self {
        Self {
            kind: TerrainKind::Plane,
            length: 24.0,
            back: 4.0,
            width: 6.0,
            resolution: 0.05,
            flat_start: 0.5,
            amplitude: 0.02,
            cell: 0.1,
            angle_deg: 10.0,
            direction: SlopeDirection::Up,
            step_height: 0.05,
            step_run: 0.3,
            base_depth: 0.2,
        }
    }
}

impl TerrainConfig {
    /// Whether this is the default (the plane with the default parameters; not serialized).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Whether the ground is the plane.
    pub fn is_plane(&self) -> bool {
        self.kind == TerrainKind::Plane
    }

    /// Checks sizes and the kind's parameters; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.is_plane() {
            return Ok(());
        }
        let positive = [
            ("length", self.length),
            ("width", self.width),
            ("resolution", self.resolution),
            ("base_depth", self.base_depth),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("terrain.{name} must be finite and > 0, got {v}"));
            }
        }
        for (name, v) in [("back", self.back), ("flat_start", self.flat_start)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("terrain.{name} must be finite and >= 0, got {v}"));
            }
        }
        if self.back >= self.length {
            return Err(format!(
                "terrain.back ({}) must be less than terrain.length ({})",
                self.back, self.length
            ));
        }
        if 2.0 * self.flat_start >= self.width {
            return Err(format!(
                "terrain.flat_start ({}) must be less than half of terrain.width ({})",
                self.flat_start, self.width
            ));
        }
        let (nrow, ncol) = self.grid();
        if nrow < 2 || ncol < 2 || nrow * ncol > MAX_SAMPLES {
            return Err(format!(
                "terrain: a {}×{} grid (length/resolution × width/resolution) must have at least \
                 2×2 and at most {MAX_SAMPLES} samples",
                ncol, nrow
            ));
        }
        match self.kind {
            TerrainKind::Plane => {}
            TerrainKind::Rough => {
                if !(self.amplitude.is_finite() && self.amplitude >= 0.0) {
                    return Err(format!(
                        "terrain.amplitude must be finite and >= 0 m, got {}",
                        self.amplitude
                    ));
                }
                if !(self.cell.is_finite() && self.cell >= self.resolution) {
                    return Err(format!(
                        "terrain.cell must be at least terrain.resolution ({} m), got {}",
                        self.resolution, self.cell
                    ));
                }
            }
            TerrainKind::Slope => {
                if !(self.angle_deg > 0.0 && self.angle_deg <= 45.0) {
                    return Err(format!(
                        "terrain.angle_deg must be in (0, 45] degrees, got {}",
                        self.angle_deg
                    ));
                }
            }
            TerrainKind::Steps => {
                if !(self.step_height.is_finite() && self.step_height > 0.0) {
                    return Err(format!(
                        "terrain.step_height must be finite and > 0 m, got {}",
                        self.step_height
                    ));
                }
                if !(self.step_run.is_finite() && self.step_run >= 2.0 * self.resolution) {
                    return Err(format!(
                        "terrain.step_run must be at least two grid cells (2 × {} m), got {}",
                        self.resolution, self.step_run
                    ));
                }
            }
        }
        Ok(())
    }

    /// Grid size (rows across the heading, columns along it).
    pub fn grid(&self) -> (usize, usize) {
        let n = |len: f64| (len / self.resolution).round().max(1.0) as usize + 1;
        (n(self.width), n(self.length))
    }

    /// Farthest distance from the spawn point along the heading inside the field (m).
    fn reach(&self) -> f64 {
        let (_, ncol) = self.grid();
        let len = (ncol - 1) as f64 * self.resolution;
        self.back.max(len - self.back)
    }

    /// The lowest and highest height this configuration can generate (m).
    pub fn height_bounds(&self) -> (f64, f64) {
        let beyond = (self.reach() - self.flat_start).max(0.0);
        let h = match self.kind {
            TerrainKind::Plane => 0.0,
            TerrainKind::Rough => 0.5 * self.amplitude,
            TerrainKind::Slope => self.angle_deg.to_radians().tan() * beyond,
            TerrainKind::Steps => self.step_height * (beyond / self.step_run).ceil(),
        };
        (-h, h)
    }

    /// The heightfield geometry every episode shares: the grid, its extent and the elevation
    /// scale (heights all at the lowest bound but one sample at the highest, which fixes the
    /// scale when compiled).
    fn base_heightfield(&self) -> Heightfield {
        let (nrow, ncol) = self.grid();
        let (lo, hi) = self.height_bounds();
        let mut heights = vec![0.0; nrow * ncol];
        heights[0] = (hi - lo).max(FLAT_SCALE);
        Heightfield {
            nrow,
            ncol,
            half_x: 0.5 * (ncol - 1) as f64 * self.resolution,
            half_y: 0.5 * (nrow - 1) as f64 * self.resolution,
            base_depth: self.base_depth,
            heights,
        }
    }

    /// The height (m) of the generated ground at (s, t) from the spawn point (s along the
    /// starting heading, t to its left) for terrain seed `seed` (see the module docs).
    pub fn height(&self, seed: u64, s: f64, t: f64) -> f64 {
        let beyond = |u: f64| (u.abs() - self.flat_start).max(0.0);
        match self.kind {
            TerrainKind::Plane => 0.0,
            TerrainKind::Rough => {
                let edge = s.abs().max(t.abs()) - self.flat_start;
                let blend = (edge / self.cell).clamp(0.0, 1.0);
                if blend == 0.0 {
                    return 0.0;
                }
                let (u, v) = (s / self.cell, t / self.cell);
                let (i, j) = (u.floor(), v.floor());
                let (fu, fv) = (u - i, v - j);
                let (i, j) = (i as i64, j as i64);
                let node =
                    |di: i64, dj: i64| self.amplitude * (lattice_unit(seed, i + di, j + dj) - 0.5);
                let h = (1.0 - fu) * (1.0 - fv) * node(0, 0)
                    + fu * (1.0 - fv) * node(1, 0)
                    + (1.0 - fu) * fv * node(0, 1)
                    + fu * fv * node(1, 1);
                blend * h
            }
            TerrainKind::Slope => {
                self.direction.sign() * self.angle_deg.to_radians().tan() * beyond(s) * s.signum()
            }
            TerrainKind::Steps => {
                let n = (beyond(s) / self.step_run).ceil();
                self.direction.sign() * self.step_height * n * s.signum()
            }
        }
    }
}

/// A uniform value in [0, 1) for lattice node (i, j) of terrain seed `seed` (SplitMix64 of the
/// three mixed together).
pub fn lattice_unit(seed: u64, i: i64, j: i64) -> f64 {
    let mut z = seed
        ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ (j as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    for _ in 0..2 {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
    }
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// The environment's terrain stream for `seed`.
pub fn terrain_rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ TERRAIN_STREAM)
}

/// Draws an episode's terrain seed from the terrain stream.
pub fn draw_seed(rng: &mut ChaCha8Rng) -> u64 {
    rng.random()
}

/// Compiled heightfield models, one per grid geometry (a pool's environments share one).
static MODELS: Mutex<Vec<(Heightfield, Go2Model)>> = Mutex::new(Vec::new());

/// The model an environment with terrain `cfg` runs on: `model` itself for the plane, else the
/// Go2 on the configuration's heightfield (compiled once per process and geometry).
pub fn model_for(model: &Go2Model, cfg: &TerrainConfig) -> Result<Go2Model, String> {
    if cfg.is_plane() {
        return Ok(model.clone());
    }
    cfg.validate()?;
    let hf = cfg.base_heightfield();
    let mut cache = MODELS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, m)) = cache.iter().find(|(h, _)| *h == hf) {
        return Ok(m.clone());
    }
    let m = Go2Model::load_heightfield(&hf).map_err(|e| format!("terrain: {e}"))?;
    cache.push((hf, m.clone()));
    Ok(m)
}

/// Generates the episode's ground into `sim`'s floor heightfield: the field laid along `yaw`
/// from the spawn point `start_xy`, heights from terrain seed `seed`. Allocation-free.
pub fn generate(
    cfg: &TerrainConfig,
    sim: &mut Go2Sim,
    seed: u64,
    start_xy: [f64; 2],
    yaw: f64,
) -> Result<(), String> {
    let Some(hf) = sim.floor_heightfield() else {
        return Err(
            "terrain: the simulation's floor is a plane (build the environment's model \
                    with locoref_env::terrain::model_for)"
                .into(),
        );
    };
    let (nrow, ncol) = cfg.grid();
    if (hf.nrow, hf.ncol) != (nrow, ncol) {
        return Err(format!(
            "terrain: the model's heightfield is {}×{}, the configuration's {}×{}",
            hf.ncol, hf.nrow, ncol, nrow
        ));
    }
    let (lo, _) = cfg.height_bounds();
    let scale = hf.scale;
    let centre = 0.5 * (ncol - 1) as f64 * cfg.resolution - cfg.back;
    let (sin, cos) = yaw.sin_cos();
    let pos_w = [start_xy[0] + cos * centre, start_xy[1] + sin * centre, lo];
    let half_y = 0.5 * (nrow - 1) as f64 * cfg.resolution;
    sim.set_floor_heightfield(pos_w, yaw, |data| {
        for r in 0..nrow {
            let t = r as f64 * cfg.resolution - half_y;
            for k in 0..ncol {
                let s = k as f64 * cfg.resolution - cfg.back;
                data[r * ncol + k] = ((cfg.height(seed, s, t) - lo) / scale) as f32;
            }
        }
    })
}

/// The ground height (world z, m) under the world point (x, y) of a simulation whose floor is a
/// heightfield turned about z only; `None` on the plane or outside the field.
pub fn ground_height_w(sim: &Go2Sim, x: f64, y: f64) -> Option<f64> {
    let hf = sim.floor_heightfield()?;
    let [w, _, _, z] = hf.quat_w;
    let yaw = 2.0 * z.atan2(w);
    let (sin, cos) = yaw.sin_cos();
    let (dx, dy) = (x - hf.pos_w[0], y - hf.pos_w[1]);
    hf.height_local(cos * dx + sin * dy, -sin * dx + cos * dy)
}
