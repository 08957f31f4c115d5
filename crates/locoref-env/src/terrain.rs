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
    /// A kind drawn per episode from `[terrain.mix]` (plane, rough, slope, steps), its
    /// difficulty scaled by the mix's curriculum level and its direction drawn up or down.
    /// A training distribution: an evaluation meets the plane ([`TerrainConfig::for_evaluation`]).
    Mix,
}

/// The kinds a mix draws from, in the order of [`TerrainMix::weights`].
pub const MIX_KINDS: [TerrainKind; 4] = [
    TerrainKind::Plane,
    TerrainKind::Rough,
    TerrainKind::Slope,
    TerrainKind::Steps,
];

/// Grid spacing of `steps` in the short spelling (`steps:H`, m): a riser spans one grid cell,
/// so at 2 cm it is nearly vertical (the quick suite's staircase, docs/results/terrain).
pub const STEPS_RESOLUTION: f64 = 0.02;
/// Field length of `steps` in the short spelling (m): 16 m keeps the finer grid's samples few.
pub const STEPS_LENGTH: f64 = 16.0;
/// Field width of `steps` in the short spelling (m).
pub const STEPS_WIDTH: f64 = 3.0;

/// `[terrain.mix]`: with `kind = "mix"`, the kind of each episode's ground is drawn with these
/// weights, and its difficulty (relief amplitude, slope angle, step height) is the configured
/// value times a factor drawn uniformly in [0, level], the level rising with training
/// transitions as the push curriculum's ceiling does (`env.disturbance.switch_transitions`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TerrainMix {
    /// Relative weights of plane, rough, slope and steps.
    pub weights: [f64; 4],
    /// Curriculum level (fraction of the configured difficulty, in [0, 1]) per stage.
    pub levels: Vec<f64>,
    /// Global transition counts at which the next stage starts (one fewer than `levels`).
    pub switch_transitions: Vec<u64>,
}

impl Default for TerrainMix {
    fn default() -> Self {
        Self {
            weights: [1.0, 1.0, 1.0, 1.0],
            levels: vec![1.0],
            switch_transitions: Vec::new(),
        }
    }
}

impl TerrainMix {
    /// The curriculum level after `global_transitions` transitions.
    pub fn level(&self, global_transitions: u64) -> f64 {
        let stage = self
            .switch_transitions
            .iter()
            .filter(|&&s| global_transitions >= s)
            .count();
        self.levels[stage.min(self.levels.len() - 1)]
    }

    fn validate(&self) -> Result<(), String> {
        if self.weights.iter().any(|w| !(w.is_finite() && *w >= 0.0))
            || self.weights.iter().sum::<f64>() <= 0.0
        {
            return Err(format!(
                "terrain.mix.weights (plane, rough, slope, steps) must be finite, >= 0 and not \
                 all 0, got {:?}",
                self.weights
            ));
        }
        if self.levels.is_empty() || self.levels.iter().any(|l| !(0.0..=1.0).contains(l)) {
            return Err(format!(
                "terrain.mix.levels must be a non-empty list of values in [0, 1], got {:?}",
                self.levels
            ));
        }
        if self.switch_transitions.len() + 1 != self.levels.len()
            || self.switch_transitions.windows(2).any(|w| w[0] > w[1])
        {
            return Err(format!(
                "terrain.mix.switch_transitions must be non-decreasing with one entry fewer \
                 than terrain.mix.levels ({}), got {:?}",
                self.levels.len(),
                self.switch_transitions
            ));
        }
        Ok(())
    }
}

/// One episode's ground: the terrain seed, the kind (never [`TerrainKind::Mix`]), the factor
/// on the configured difficulty, and whether it rises or falls ahead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeGround {
    /// Seed of the relief.
    pub seed: u64,
    /// The kind of ground.
    pub kind: TerrainKind,
    /// Factor on `amplitude`, `angle_deg` and `step_height` (1 outside a mix).
    pub scale: f64,
    /// Rising or falling ahead (slope, steps).
    pub direction: SlopeDirection,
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
    /// `mix`: the kinds' weights and the difficulty curriculum.
    pub mix: TerrainMix,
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
            mix: TerrainMix::default(),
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
            TerrainKind::Mix => {
                self.mix.validate()?;
                for (kind, w) in MIX_KINDS.iter().zip(self.mix.weights) {
                    if w > 0.0 {
                        self.validate_kind(*kind)?;
                    }
                }
            }
            kind => self.validate_kind(kind)?,
        }
        Ok(())
    }

    /// Checks the parameters of one kind.
    fn validate_kind(&self, kind: TerrainKind) -> Result<(), String> {
        match kind {
            TerrainKind::Plane | TerrainKind::Mix => {}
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
        let h = match self.kind {
            TerrainKind::Mix => MIX_KINDS
                .iter()
                .zip(self.mix.weights)
                .filter(|(_, w)| *w > 0.0)
                .map(|(k, _)| self.kind_bound(*k))
                .fold(0.0, f64::max),
            kind => self.kind_bound(kind),
        };
        (-h, h)
    }

    /// The largest |height| ground of `kind` at full difficulty can reach (m).
    fn kind_bound(&self, kind: TerrainKind) -> f64 {
        let beyond = (self.reach() - self.flat_start).max(0.0);
        match kind {
            TerrainKind::Plane | TerrainKind::Mix => 0.0,
            TerrainKind::Rough => 0.5 * self.amplitude,
            TerrainKind::Slope => self.angle_deg.to_radians().tan() * beyond,
            TerrainKind::Steps => self.step_height * (beyond / self.step_run).ceil(),
        }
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
        self.ground_height(&self.fixed_ground(seed), s, t)
    }

    /// The episode ground of a fixed kind (not a mix) with terrain seed `seed`.
    pub fn fixed_ground(&self, seed: u64) -> EpisodeGround {
        EpisodeGround {
            seed,
            kind: self.kind,
            scale: 1.0,
            direction: self.direction,
        }
    }

    /// Draws an episode's ground from the terrain stream: its seed, and with `kind = "mix"`
    /// its kind, difficulty (uniform in [0, level] of the configured one at
    /// `global_transitions`) and direction. Outside a mix only the seed is drawn.
    pub fn draw_episode(&self, rng: &mut ChaCha8Rng, global_transitions: u64) -> EpisodeGround {
        let seed = draw_seed(rng);
        if self.kind != TerrainKind::Mix {
            return self.fixed_ground(seed);
        }
        let w = &self.mix.weights;
        let total: f64 = w.iter().sum();
        let mut x = rng.random_range(0.0..total);
        let mut kind = TerrainKind::Plane;
        for (k, wk) in MIX_KINDS.iter().zip(w) {
            if *wk > 0.0 {
                kind = *k;
                if x < *wk {
                    break;
                }
                x -= wk;
            }
        }
        let scale = self.mix.level(global_transitions) * rng.random_range(0.0..=1.0);
        let direction = if rng.random_bool(0.5) {
            SlopeDirection::Up
        } else {
            SlopeDirection::Down
        };
        EpisodeGround {
            seed,
            kind,
            scale,
            direction,
        }
    }

    /// The terrain an evaluation meets: a mix (a training distribution) becomes the plane,
    /// any other kind is kept.
    pub fn for_evaluation(&self) -> Self {
        if self.kind == TerrainKind::Mix {
            Self::default()
        } else {
            self.clone()
        }
    }

    /// The height (m) of episode ground `g` at (s, t) from the spawn point.
    pub fn ground_height(&self, g: &EpisodeGround, s: f64, t: f64) -> f64 {
        let beyond = |u: f64| (u.abs() - self.flat_start).max(0.0);
        let seed = g.seed;
        match g.kind {
            TerrainKind::Plane | TerrainKind::Mix => 0.0,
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
                let amplitude = self.amplitude * g.scale;
                let node =
                    |di: i64, dj: i64| amplitude * (lattice_unit(seed, i + di, j + dj) - 0.5);
                let h = (1.0 - fu) * (1.0 - fv) * node(0, 0)
                    + fu * (1.0 - fv) * node(1, 0)
                    + (1.0 - fu) * fv * node(0, 1)
                    + fu * fv * node(1, 1);
                blend * h
            }
            TerrainKind::Slope => {
                let angle = self.angle_deg * g.scale;
                g.direction.sign() * angle.to_radians().tan() * beyond(s) * s.signum()
            }
            TerrainKind::Steps => {
                let n = (beyond(s) / self.step_run).ceil();
                g.direction.sign() * self.step_height * g.scale * n * s.signum()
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
    generate_ground(cfg, sim, &cfg.fixed_ground(seed), start_xy, yaw)
}

/// Like [`generate`] for a drawn episode ground `g` (a mix's kind, difficulty and direction).
pub fn generate_ground(
    cfg: &TerrainConfig,
    sim: &mut Go2Sim,
    g: &EpisodeGround,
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
                data[r * ncol + k] = ((cfg.ground_height(g, s, t) - lo) / scale) as f32;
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

/// The short spellings of a ground that `locoref eval --terrain` accepts.
pub const SPEC_FORMS: &str = "plane, rough:AMPLITUDE (m, peak to peak), slope:DEGREES \
     (negative: down), steps:HEIGHT (m, negative: down)";

/// The `--set terrain.*` overrides a short spelling of a ground stands for: `plane`,
/// `rough:A` (A m of relief), `slope:D` (D degrees, negative down), `steps:H` (H m risers,
/// negative down, on the [`STEPS_RESOLUTION`] grid). The error names the spec and the forms.
pub fn spec_overrides(spec: &str) -> Result<Vec<String>, String> {
    let bad = |why: &str| format!("terrain `{spec}`: {why}; accepted: {SPEC_FORMS}");
    let s = spec.trim();
    if s == "plane" {
        return Ok(vec!["terrain.kind=plane".into()]);
    }
    let (kind, value) = s
        .split_once(':')
        .ok_or_else(|| bad("expected KIND:VALUE or plane"))?;
    let v: f64 = value
        .trim()
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite())
        .ok_or_else(|| bad(&format!("`{value}` is not a number")))?;
    let direction = if v < 0.0 { "down" } else { "up" };
    let sets = match kind.trim() {
        "rough" if v >= 0.0 => vec![
            "terrain.kind=rough".into(),
            format!("terrain.amplitude={v:?}"),
        ],
        "rough" => return Err(bad("the amplitude must be >= 0 m")),
        "slope" if v != 0.0 && v.abs() <= 45.0 => vec![
            "terrain.kind=slope".into(),
            format!("terrain.angle_deg={:?}", v.abs()),
            format!("terrain.direction={direction}"),
        ],
        "slope" => return Err(bad("the angle must be non-zero and at most 45 degrees")),
        "steps" if v != 0.0 => vec![
            "terrain.kind=steps".into(),
            format!("terrain.step_height={:?}", v.abs()),
            format!("terrain.direction={direction}"),
            format!("terrain.resolution={STEPS_RESOLUTION:?}"),
            format!("terrain.length={STEPS_LENGTH:?}"),
            format!("terrain.width={STEPS_WIDTH:?}"),
        ],
        "steps" => return Err(bad("the step height must be non-zero")),
        other => return Err(bad(&format!("unknown kind `{other}`"))),
    };
    Ok(sets)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_spellings_expand_to_the_documented_overrides() {
        assert_eq!(spec_overrides("plane").unwrap(), ["terrain.kind=plane"]);
        assert_eq!(
            spec_overrides("rough:0.02").unwrap(),
            ["terrain.kind=rough", "terrain.amplitude=0.02"]
        );
        assert_eq!(
            spec_overrides("slope:-10").unwrap(),
            [
                "terrain.kind=slope",
                "terrain.angle_deg=10.0",
                "terrain.direction=down"
            ]
        );
        let steps = spec_overrides("steps:0.05").unwrap();
        assert!(steps.contains(&"terrain.resolution=0.02".to_string()));
        assert!(steps.contains(&"terrain.direction=up".to_string()));
        for bad in [
            "",
            "hill:3",
            "rough",
            "rough:-0.01",
            "slope:0",
            "slope:60",
            "steps:x",
        ] {
            let e = spec_overrides(bad).unwrap_err();
            assert!(
                e.contains(&format!("`{bad}`")) && e.contains("slope:DEGREES"),
                "{e}"
            );
        }
    }

    fn mixed() -> TerrainConfig {
        TerrainConfig {
            kind: TerrainKind::Mix,
            mix: TerrainMix {
                weights: [1.0, 2.0, 3.0, 4.0],
                levels: vec![0.0, 0.5, 1.0],
                switch_transitions: vec![100, 200],
            },
            ..TerrainConfig::default()
        }
    }

    #[test]
    fn a_mix_draws_kinds_in_proportion_and_its_difficulty_follows_the_level() {
        let cfg = mixed();
        cfg.validate().unwrap();
        assert_eq!(
            (cfg.mix.level(0), cfg.mix.level(150), cfg.mix.level(10_000)),
            (0.0, 0.5, 1.0)
        );
        let mut rng = terrain_rng(7);
        let n = 20_000;
        let (mut count, mut up) = ([0usize; 4], 0usize);
        let mut max_scale: f64 = 0.0;
        for _ in 0..n {
            let g = cfg.draw_episode(&mut rng, 150);
            let k = MIX_KINDS.iter().position(|k| *k == g.kind).unwrap();
            count[k] += 1;
            up += (g.direction == SlopeDirection::Up) as usize;
            assert!((0.0..=0.5).contains(&g.scale), "{g:?}");
            max_scale = max_scale.max(g.scale);
        }
        assert!(max_scale > 0.49, "{max_scale}");
        for (k, c) in count.iter().enumerate() {
            let p = *c as f64 / n as f64;
            let want = (k + 1) as f64 / 10.0;
            assert!((p - want).abs() < 0.015, "kind {k}: {p} vs {want}");
        }
        assert!((up as f64 / n as f64 - 0.5).abs() < 0.015);
        // level 0: every kind is flat everywhere
        let mut rng = terrain_rng(7);
        for _ in 0..200 {
            let g = cfg.draw_episode(&mut rng, 0);
            assert_eq!(g.scale, 0.0);
            for (s, t) in [(3.0, 0.4), (-2.0, 1.1), (8.0, -2.0)] {
                assert_eq!(cfg.ground_height(&g, s, t), 0.0, "{g:?}");
            }
        }
    }

    #[test]
    fn a_mix_is_deterministic_covers_its_hardest_kind_and_evaluates_on_the_plane() {
        let cfg = mixed();
        let draw = |seed| {
            let mut rng = terrain_rng(seed);
            (0..50)
                .map(|_| cfg.draw_episode(&mut rng, 1_000))
                .collect::<Vec<_>>()
        };
        assert_eq!(draw(3), draw(3));
        assert_ne!(draw(3), draw(4));
        // the compiled elevation range covers the hardest kind at full difficulty
        let steep = TerrainConfig {
            kind: TerrainKind::Slope,
            ..cfg.clone()
        };
        assert_eq!(cfg.height_bounds(), steep.height_bounds());
        // a full-difficulty slope draw is the fixed slope
        let g = EpisodeGround {
            seed: 1,
            kind: TerrainKind::Slope,
            scale: 1.0,
            direction: SlopeDirection::Up,
        };
        assert_eq!(cfg.ground_height(&g, 3.0, 0.0), steep.height(1, 3.0, 0.0));
        assert!(cfg.for_evaluation().is_plane());
        assert_eq!(steep.for_evaluation(), steep);
        // a fixed kind draws only the seed: its stream is that of before mixes existed
        let mut a = terrain_rng(9);
        let mut b = terrain_rng(9);
        assert_eq!(steep.draw_episode(&mut a, 0).seed, draw_seed(&mut b));
        assert_eq!(draw_seed(&mut a), draw_seed(&mut b));
        let mut bad = cfg.clone();
        bad.mix.levels = vec![0.5];
        assert!(bad.validate().unwrap_err().contains("switch_transitions"));
        bad.mix.weights = [0.0; 4];
        assert!(bad.validate().unwrap_err().contains("weights"));
    }
}
