//! Running the grid: the episode-runner trait, parallel execution, per-cell cache, c50 extension.

use crate::grid::{episode_seed, CellSpec, Direction, GridSpec};
use crate::io::{atomic_write, create_dir_all, read_to_string};
use crate::EvalError;
use serde::{Deserialize, Serialize};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Survival threshold (%) used by the extension rule and by c50.
pub const SURVIVAL_THRESHOLD_PCT: f64 = 50.0;

/// Format tag written into every cache file.
pub const CACHE_FORMAT: &str = "locoref-eval-cell-v1";

/// Format tag of a shard's share of one cell (`<cache>/shards/…__shard-K-of-N.json`).
pub const SHARD_FORMAT: &str = "locoref-eval-shard-v1";

/// One share of a grid for running it on several processes or machines: shard `index` of
/// `count` runs, in every cell it needs, the episodes whose index ≡ `index` (mod `count`), so
/// each shard simulates the pre-disturbance prefix of its episode seeds once for all cells.
/// Shares are stored per cell and merged into the ordinary cell cache once all `count` exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Shard {
    /// This shard, 0-based (K of "K/N").
    pub index: u32,
    /// Number of shards (N of "K/N").
    pub count: u32,
}

impl Shard {
    /// Shard `index` of `count`; refuses `count = 0` and `index ≥ count`.
    pub fn new(index: u32, count: u32) -> Result<Self, EvalError> {
        if count == 0 {
            return Err(EvalError::InvalidArgument {
                name: "shard",
                reason: "the shard count N of K/N must be at least 1".into(),
            });
        }
        if index >= count {
            return Err(EvalError::InvalidArgument {
                name: "shard",
                reason: format!(
                    "shard index {index} is not below the count {count} (K/N takes K = 0 … N−1)"
                ),
            });
        }
        Ok(Shard { index, count })
    }

    /// Whether episode `episode` of every cell belongs to this shard.
    pub fn owns(&self, episode: u32) -> bool {
        episode % self.count == self.index
    }

    /// Number of this shard's episodes in a cell of `episodes`.
    pub fn share(&self, episodes: u32) -> u32 {
        (0..episodes).filter(|&e| self.owns(e)).count() as u32
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = EvalError;
    /// Parses "K/N" (e.g. "0/4").
    fn from_str(s: &str) -> Result<Self, EvalError> {
        let bad = || EvalError::InvalidArgument {
            name: "shard",
            reason: format!("expected K/N with 0 ≤ K < N (e.g. 0/4), got '{s}'"),
        };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: u32 = k.trim().parse().map_err(|_| bad())?;
        let n: u32 = n.trim().parse().map_err(|_| bad())?;
        Shard::new(k, n)
    }
}

/// What one simulated episode produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeOutcome {
    /// Whether the episode completed the post-disturbance window without a fall.
    pub survived: bool,
    /// Why it failed (e.g. "roll", "base_contact"), if it did.
    pub fall_reason: Option<String>,
    /// Time of the fall (s after episode start), if it fell.
    pub fall_time: Option<f64>,
}

/// The simulation side: runs one episode of a cell from a seed. Must be deterministic in the seed.
pub trait EpisodeRunner: Sync {
    /// Simulates one episode of `cell` seeded with `episode_seed`.
    fn run(&self, cell: &CellSpec, episode_seed: u64) -> EpisodeOutcome;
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
    /// Every episode, in index order.
    pub outcomes: Vec<EpisodeRecord>,
}

impl CellResult {
    /// Builds a cell result from its episode records (in index order).
    pub fn from_records(cell: &CellSpec, outcomes: Vec<EpisodeRecord>) -> Self {
        let episodes = outcomes.len() as u32;
        let survived = outcomes.iter().filter(|o| o.survived).count() as u32;
        CellResult {
            direction: cell.direction,
            magnitude: cell.magnitude,
            episodes,
            survived,
            survival_pct: pct(survived, episodes),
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

/// On-disk form of one cached cell.
#[derive(Debug, Serialize, Deserialize)]
struct CacheFile {
    format: String,
    instance: String,
    base_seed: u64,
    episodes_per_cell: u32,
    cell: CellResult,
}

/// Cache file path of one cell: `<cache_dir>/<instance>__<cell>.json` (instance sanitised to `[A-Za-z0-9._-]`).
pub fn cache_path(cache_dir: &Path, instance: &str, cell: &CellSpec) -> PathBuf {
    cache_dir.join(format!("{}__{}.json", sanitize(instance), cell.file_stem()))
}

fn sanitize(instance: &str) -> String {
    instance
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Folder of the shards' per-cell shares inside a cache folder.
pub const SHARDS_DIR: &str = "shards";

fn shard_prefix(instance: &str, cell: &CellSpec) -> String {
    format!("{}__{}__shard-", sanitize(instance), cell.file_stem())
}

/// File of one shard's share of a cell: `<cache_dir>/shards/<instance>__<cell>__shard-K-of-N.json`.
pub fn shard_path(cache_dir: &Path, instance: &str, cell: &CellSpec, shard: Shard) -> PathBuf {
    cache_dir.join(SHARDS_DIR).join(format!(
        "{}{}-of-{}.json",
        shard_prefix(instance, cell),
        shard.index,
        shard.count
    ))
}

/// On-disk form of one shard's share of a cell.
#[derive(Debug, Serialize, Deserialize)]
struct ShardFile {
    format: String,
    instance: String,
    base_seed: u64,
    episodes_per_cell: u32,
    shard_index: u32,
    shard_count: u32,
    direction: Option<Direction>,
    magnitude: f64,
    outcomes: Vec<EpisodeRecord>,
}

struct Ctx<'a> {
    grid: &'a GridSpec,
    instance: &'a str,
    base_seed: u64,
    cache_dir: &'a Path,
    shard: Option<Shard>,
}

impl Ctx<'_> {
    /// Checks the fields every cache and share file starts with against this run:
    /// `(format, instance, base_seed)` and `episodes_per_cell`.
    fn check_header(
        &self,
        path: &Path,
        format: &str,
        (found_format, instance, base_seed): (&str, &str, u64),
        episodes_per_cell: u32,
    ) -> Result<(), EvalError> {
        let checks = [
            ("format", format.to_string(), found_format.to_string()),
            ("instance", self.instance.to_string(), instance.to_string()),
            (
                "base_seed",
                self.base_seed.to_string(),
                base_seed.to_string(),
            ),
            (
                "episodes_per_cell",
                self.grid.episodes_per_cell.to_string(),
                episodes_per_cell.to_string(),
            ),
        ];
        match checks.into_iter().find(|(_, want, got)| want != got) {
            Some((field, expected, found)) => Err(EvalError::CacheMismatch {
                path: path.to_path_buf(),
                field: field.to_string(),
                expected,
                found,
            }),
            None => Ok(()),
        }
    }

    fn load_cached(&self, cell: &CellSpec) -> Result<Option<CellResult>, EvalError> {
        let path = cache_path(self.cache_dir, self.instance, cell);
        if !path.exists() {
            return self.merge_shards(cell);
        }
        let text = read_to_string(&path)?;
        let file: CacheFile = serde_json::from_str(&text).map_err(|e| EvalError::CorruptCache {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let mismatch = |field: &str, expected: String, found: String| EvalError::CacheMismatch {
            path: path.clone(),
            field: field.to_string(),
            expected,
            found,
        };
        self.check_header(
            &path,
            CACHE_FORMAT,
            (&file.format, &file.instance, file.base_seed),
            file.episodes_per_cell,
        )?;
        if !file.cell.cell().same_cell(cell) {
            return Err(mismatch("cell", cell.label(), file.cell.cell().label()));
        }
        file.cell
            .check_consistent("cell")
            .map_err(|e| EvalError::CorruptCache {
                path: path.clone(),
                reason: match e {
                    EvalError::InvalidResults { field, reason, .. } => {
                        format!("`{field}` {reason}")
                    }
                    other => other.to_string(),
                },
            })?;
        if file.cell.episodes != self.grid.episodes_per_cell {
            return Err(EvalError::CorruptCache {
                path: path.clone(),
                reason: format!(
                    "cell.episodes is {} but episodes_per_cell is {}",
                    file.cell.episodes, self.grid.episodes_per_cell
                ),
            });
        }
        for o in &file.cell.outcomes {
            let seed = episode_seed(self.base_seed, self.instance, o.index);
            if o.seed != seed {
                return Err(mismatch(
                    &format!("cell.outcomes[{}].seed", o.index),
                    seed.to_string(),
                    o.seed.to_string(),
                ));
            }
        }
        let mut result = file.cell;
        // Keep the caller's exact magnitude value (the file may carry a rounded one).
        result.magnitude = cell.magnitude;
        Ok(Some(result))
    }

    fn store(&self, result: &CellResult) -> Result<(), EvalError> {
        let cell = result.cell();
        let path = cache_path(self.cache_dir, self.instance, &cell);
        let file = CacheFile {
            format: CACHE_FORMAT.to_string(),
            instance: self.instance.to_string(),
            base_seed: self.base_seed,
            episodes_per_cell: self.grid.episodes_per_cell,
            cell: result.clone(),
        };
        let text = serde_json::to_string_pretty(&file).map_err(|e| EvalError::Io {
            path: path.clone(),
            op: "serialise",
            source: std::io::Error::other(e),
        })?;
        atomic_write(&path, text.as_bytes())
    }

    /// Loads and checks one shard's share of `cell`; `None` when that file does not exist.
    fn load_shard(
        &self,
        cell: &CellSpec,
        shard: Shard,
    ) -> Result<Option<Vec<EpisodeRecord>>, EvalError> {
        let path = shard_path(self.cache_dir, self.instance, cell, shard);
        if !path.exists() {
            return Ok(None);
        }
        let text = read_to_string(&path)?;
        let file: ShardFile = serde_json::from_str(&text).map_err(|e| EvalError::CorruptCache {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let mismatch = |field: &str, expected: String, found: String| EvalError::CacheMismatch {
            path: path.clone(),
            field: field.to_string(),
            expected,
            found,
        };
        self.check_header(
            &path,
            SHARD_FORMAT,
            (&file.format, &file.instance, file.base_seed),
            file.episodes_per_cell,
        )?;
        if (file.shard_index, file.shard_count) != (shard.index, shard.count) {
            return Err(mismatch(
                "shard",
                shard.to_string(),
                format!("{}/{}", file.shard_index, file.shard_count),
            ));
        }
        let found = CellSpec {
            direction: file.direction,
            magnitude: file.magnitude,
        };
        if !found.same_cell(cell) {
            return Err(mismatch("cell", cell.label(), found.label()));
        }
        let owned: Vec<u32> = (0..self.grid.episodes_per_cell)
            .filter(|&e| shard.owns(e))
            .collect();
        let listed: Vec<u32> = file.outcomes.iter().map(|o| o.index).collect();
        if listed != owned {
            return Err(EvalError::CorruptCache {
                path: path.clone(),
                reason: format!(
                    "lists episodes {listed:?}, shard {shard} of {} episodes owns {owned:?}",
                    self.grid.episodes_per_cell
                ),
            });
        }
        for o in &file.outcomes {
            let seed = episode_seed(self.base_seed, self.instance, o.index);
            if o.seed != seed {
                return Err(mismatch(
                    &format!("outcomes[{}].seed", o.index),
                    seed.to_string(),
                    o.seed.to_string(),
                ));
            }
        }
        Ok(Some(file.outcomes))
    }

    /// Writes this shard's share of `cell` (its episodes in index order).
    fn store_shard(
        &self,
        cell: &CellSpec,
        shard: Shard,
        outcomes: Vec<EpisodeRecord>,
    ) -> Result<(), EvalError> {
        let path = shard_path(self.cache_dir, self.instance, cell, shard);
        create_dir_all(&self.cache_dir.join(SHARDS_DIR))?;
        let file = ShardFile {
            format: SHARD_FORMAT.to_string(),
            instance: self.instance.to_string(),
            base_seed: self.base_seed,
            episodes_per_cell: self.grid.episodes_per_cell,
            shard_index: shard.index,
            shard_count: shard.count,
            direction: cell.direction,
            magnitude: cell.magnitude,
            outcomes,
        };
        let text = serde_json::to_string_pretty(&file).map_err(|e| EvalError::Io {
            path: path.clone(),
            op: "serialise",
            source: std::io::Error::other(e),
        })?;
        atomic_write(&path, text.as_bytes())
    }

    /// When every share of `cell` for some shard count N is present, merges them into the
    /// ordinary cell cache (written atomically) and returns the cell; otherwise `None`.
    fn merge_shards(&self, cell: &CellSpec) -> Result<Option<CellResult>, EvalError> {
        let dir = self.cache_dir.join(SHARDS_DIR);
        let Ok(rd) = std::fs::read_dir(&dir) else {
            return Ok(None);
        };
        let prefix = shard_prefix(self.instance, cell);
        let mut by_count: std::collections::BTreeMap<u32, std::collections::BTreeSet<u32>> =
            Default::default();
        for entry in rd.filter_map(|e| e.ok()) {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(rest) = name
                .strip_prefix(&prefix)
                .and_then(|r| r.strip_suffix(".json"))
            else {
                continue;
            };
            let Some((k, n)) = rest.split_once("-of-") else {
                continue;
            };
            if let (Ok(k), Ok(n)) = (k.parse::<u32>(), n.parse::<u32>()) {
                if k < n {
                    by_count.entry(n).or_default().insert(k);
                }
            }
        }
        let Some((&count, _)) = by_count.iter().find(|(&n, ks)| ks.len() == n as usize) else {
            return Ok(None);
        };
        let episodes = self.grid.episodes_per_cell as usize;
        let mut records: Vec<Option<EpisodeRecord>> = vec![None; episodes];
        for k in 0..count {
            let shard = Shard::new(k, count)?;
            let share = self.load_shard(cell, shard)?.ok_or_else(|| EvalError::Io {
                path: shard_path(self.cache_dir, self.instance, cell, shard),
                op: "read",
                source: std::io::Error::from(std::io::ErrorKind::NotFound),
            })?;
            for o in share {
                let i = o.index as usize;
                records[i] = Some(o);
            }
        }
        let records: Vec<EpisodeRecord> = records
            .into_iter()
            .map(|r| r.expect("the shards of a count own every episode"))
            .collect();
        let result = CellResult::from_records(cell, records);
        self.store(&result)?;
        Ok(Some(result))
    }
}

/// Serialises progress reports so `done` never goes backwards.
struct Progress<'a, P: Fn(usize, usize) + Sync> {
    callback: &'a P,
    state: Mutex<(usize, usize)>,
}

impl<P: Fn(usize, usize) + Sync> Progress<'_, P> {
    fn add_total(&self, n: usize) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.1 += n;
    }
    fn tick(&self) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.0 += 1;
        (self.callback)(s.0, s.1);
    }
}

struct Slot {
    records: Vec<Option<EpisodeRecord>>,
    remaining: usize,
    result: Option<CellResult>,
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-string panic payload".to_string()
    }
}

/// Runs (or loads from cache) a batch of cells in parallel; results in `cells` order.
///
/// With a shard in `ctx`, only the shard's episodes of the uncached cells run; each cell's
/// share is stored, cells whose shares are all present are merged, and when some cells still
/// wait for other shards the batch ends with [`EvalError::ShardPending`].
fn run_cells<R, P>(
    runner: &R,
    ctx: &Ctx<'_>,
    cells: &[CellSpec],
    threads: usize,
    progress: &Progress<'_, P>,
) -> Result<Vec<CellResult>, EvalError>
where
    R: EpisodeRunner + ?Sized,
    P: Fn(usize, usize) + Sync,
{
    progress.add_total(cells.len());
    let episodes = ctx.grid.episodes_per_cell;
    let mut slots = Vec::with_capacity(cells.len());
    // (slot, episode) work items
    let mut items: Vec<(usize, u32)> = Vec::new();
    for (i, cell) in cells.iter().enumerate() {
        if let Some(done) = ctx.load_cached(cell)? {
            slots.push(Mutex::new(Slot {
                records: Vec::new(),
                remaining: 0,
                result: Some(done),
            }));
            progress.tick();
            continue;
        }
        let mine: Vec<u32> = match ctx.shard {
            None => (0..episodes).collect(),
            Some(sh) => {
                if ctx.load_shard(cell, sh)?.is_some() {
                    Vec::new() // this shard's share is stored already
                } else {
                    let mine: Vec<u32> = (0..episodes).filter(|&e| sh.owns(e)).collect();
                    if mine.is_empty() {
                        // fewer episodes than shards: an empty share still counts as done
                        ctx.store_shard(cell, sh, Vec::new())?;
                    }
                    mine
                }
            }
        };
        items.extend(mine.iter().map(|&e| (i, e)));
        slots.push(Mutex::new(Slot {
            records: vec![None; episodes as usize],
            remaining: mine.len(),
            result: None,
        }));
    }

    let total_items = items.len();
    if total_items > 0 {
        let next = AtomicUsize::new(0);
        let abort = AtomicBool::new(false);
        // (work-item index, error): the lowest-index error wins so failures report deterministically.
        let failure: Mutex<Option<(usize, EvalError)>> = Mutex::new(None);
        let fail = |item: usize, err: EvalError| {
            abort.store(true, Ordering::SeqCst);
            let mut f = failure.lock().unwrap_or_else(|e| e.into_inner());
            if f.as_ref().is_none_or(|(i, _)| item < *i) {
                *f = Some((item, err));
            }
        };
        let worker = || loop {
            if abort.load(Ordering::SeqCst) {
                break;
            }
            let item = next.fetch_add(1, Ordering::SeqCst);
            if item >= total_items {
                break;
            }
            let (slot_index, episode) = items[item];
            let cell = &cells[slot_index];
            let seed = episode_seed(ctx.base_seed, ctx.instance, episode);
            let outcome = match catch_unwind(AssertUnwindSafe(|| runner.run(cell, seed))) {
                Ok(o) => o,
                Err(payload) => {
                    fail(
                        item,
                        EvalError::RunnerPanicked {
                            instance: ctx.instance.to_string(),
                            cell: cell.label(),
                            episode,
                            message: panic_message(payload.as_ref()),
                        },
                    );
                    break;
                }
            };
            let mut slot = slots[slot_index].lock().unwrap_or_else(|e| e.into_inner());
            slot.records[episode as usize] = Some(EpisodeRecord {
                index: episode,
                seed,
                survived: outcome.survived,
                fall_reason: outcome.fall_reason,
                fall_time: outcome.fall_time,
            });
            slot.remaining -= 1;
            if slot.remaining == 0 {
                let records: Vec<EpisodeRecord> = slot.records.drain(..).flatten().collect();
                let stored = match ctx.shard {
                    None => {
                        let result = CellResult::from_records(cell, records);
                        let r = ctx.store(&result);
                        slot.result = Some(result);
                        r
                    }
                    Some(sh) => ctx.store_shard(cell, sh, records),
                };
                if let Err(e) = stored {
                    fail(item, e);
                    break;
                }
                drop(slot);
                progress.tick();
            }
        };
        std::thread::scope(|s| {
            for _ in 0..threads.min(total_items) {
                s.spawn(worker);
            }
        });
        if let Some((_, err)) = failure.into_inner().unwrap_or_else(|e| e.into_inner()) {
            return Err(err);
        }
    }

    let mut results = Vec::with_capacity(cells.len());
    let mut waiting = Vec::new();
    for (slot, cell) in slots.into_iter().zip(cells) {
        let slot = slot.into_inner().unwrap_or_else(|e| e.into_inner());
        match slot.result {
            Some(r) => results.push(r),
            // a shard's share is stored: merge if the other shards' shares are there too
            None => match ctx.merge_shards(cell)? {
                Some(r) => results.push(r),
                None => waiting.push(cell.label()),
            },
        }
    }
    if let (Some(sh), false) = (ctx.shard, waiting.is_empty()) {
        return Err(EvalError::ShardPending {
            instance: ctx.instance.to_string(),
            shard: sh.to_string(),
            cells: waiting,
        });
    }
    debug_assert!(waiting.is_empty(), "an unsharded run finishes every cell");
    Ok(results)
}

/// Runs every cell of `grid` for one instance, resuming from and writing to a per-cell cache.
///
/// * Episodes run on `threads` scoped std threads; each episode's seed comes from
///   [`episode_seed`]`(base_seed, instance, index)` (the same for every cell), so results do not depend on `threads`,
///   scheduling, or on how often the run was interrupted and resumed.
/// * Each finished cell is written atomically to [`cache_path`]; cells already cached are loaded
///   (and checked: a corrupt or foreign cache file is an error naming it, never a silent re-run).
/// * After the grid, for each direction whose survival at the largest magnitude is still ≥ 50 %,
///   extension cells at `max + step, max + 2·step, …` run until survival first drops below 50 %
///   or `extension.max` is reached. They are stored in [`InstanceResults::extension`] and are not scored.
/// * `progress(done, total)` is called after each finished (or loaded) cell; `total` counts the
///   grid cells plus the extension cells scheduled so far, so it may grow during the extension.
/// * A panicking runner stops the run with [`EvalError::RunnerPanicked`]; finished cells stay cached.
pub fn run_grid<R, P>(
    runner: &R,
    grid: &GridSpec,
    instance: &str,
    base_seed: u64,
    cache_dir: &Path,
    threads: usize,
    progress: P,
) -> Result<InstanceResults, EvalError>
where
    R: EpisodeRunner + ?Sized,
    P: Fn(usize, usize) + Sync,
{
    run_grid_shard(
        runner, grid, instance, base_seed, cache_dir, threads, None, progress,
    )
}

/// [`run_grid`] for one [`Shard`] of the episodes (`None`: all of them).
///
/// A shard runs its share of the cells the grid needs next (the grid cells, then each c50
/// extension step, which depends on the merged cells before it), stores the shares, merges
/// every cell whose shares are complete and goes on while the merged cells allow; when cells
/// wait for other shards it returns [`EvalError::ShardPending`] with their labels. Rerunning
/// the shards (or running unsharded) over the same cache finishes the grid; merged cells are
/// byte-identical to the cells of an unsharded run, because each episode depends only on its
/// cell and seed.
#[allow(clippy::too_many_arguments)]
pub fn run_grid_shard<R, P>(
    runner: &R,
    grid: &GridSpec,
    instance: &str,
    base_seed: u64,
    cache_dir: &Path,
    threads: usize,
    shard: Option<Shard>,
    progress: P,
) -> Result<InstanceResults, EvalError>
where
    R: EpisodeRunner + ?Sized,
    P: Fn(usize, usize) + Sync,
{
    grid.validate()?;
    if threads == 0 {
        return Err(EvalError::InvalidArgument {
            name: "threads",
            reason: "must be at least 1".into(),
        });
    }
    if instance.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "instance",
            reason: "must not be empty".into(),
        });
    }
    create_dir_all(cache_dir)?;
    let ctx = Ctx {
        grid,
        instance,
        base_seed,
        cache_dir,
        shard,
    };
    let progress = Progress {
        callback: &progress,
        state: Mutex::new((0, 0)),
    };

    let mut cells = grid.grid_cells();
    let undisturbed = grid.undisturbed_cell();
    cells.extend(undisturbed);
    let mut results = run_cells(runner, &ctx, &cells, threads, &progress)?;
    let undisturbed = if undisturbed.is_some() {
        results.pop()
    } else {
        None
    };

    // c50 extension: directions still at or above 50 % at the largest magnitude.
    let ext_mags = grid.extension_magnitudes();
    let max_key = crate::grid::magnitude_key(grid.max_magnitude());
    let mut active: Vec<Direction> = grid
        .directions
        .iter()
        .copied()
        .filter(|d| {
            results.iter().any(|c| {
                c.direction == Some(*d)
                    && crate::grid::magnitude_key(c.magnitude) == max_key
                    && c.survival_pct >= SURVIVAL_THRESHOLD_PCT
            })
        })
        .collect();
    let mut ext_by_dir: Vec<Vec<CellResult>> = vec![Vec::new(); grid.directions.len()];
    for &m in &ext_mags {
        if active.is_empty() {
            break;
        }
        let batch: Vec<CellSpec> = active.iter().map(|&d| CellSpec::new(d, m)).collect();
        let done = run_cells(runner, &ctx, &batch, threads, &progress)?;
        let mut still = Vec::new();
        for (d, r) in active.iter().zip(done) {
            let keep = r.survival_pct >= SURVIVAL_THRESHOLD_PCT;
            let di = grid
                .directions
                .iter()
                .position(|x| x == d)
                .expect("grid dir");
            ext_by_dir[di].push(r);
            if keep {
                still.push(*d);
            }
        }
        active = still;
    }

    Ok(InstanceResults {
        instance: instance.to_string(),
        base_seed,
        grid: grid.clone(),
        undisturbed,
        cells: results,
        extension: ext_by_dir.into_iter().flatten().collect(),
    })
}

/// Continues the c50 extension of several instances (e.g. three training seeds) so that the
/// mean survival curve across them extends past the largest grid magnitude until the mean
/// itself drops below 50 % (or the extension maximum is reached): each instance's own rule
/// stops at its own crossing, after which the mean curve would have ended where the first
/// instance stopped. The extra cells go through the same cache; like all extension cells they
/// are not scored. `runners[k]` runs `instances[k]`. Returns the number of cells added.
pub fn extend_for_mean_curve<R>(
    runners: &[&R],
    instances: &mut [InstanceResults],
    grid: &GridSpec,
    cache_dir: &Path,
    threads: usize,
) -> Result<usize, EvalError>
where
    R: EpisodeRunner + ?Sized,
{
    extend_for_mean_curve_shard(runners, instances, grid, cache_dir, threads, None)
}

/// [`extend_for_mean_curve`] for one [`Shard`] (see [`run_grid_shard`]): returns
/// [`EvalError::ShardPending`] when the next cells wait for other shards' shares.
pub fn extend_for_mean_curve_shard<R>(
    runners: &[&R],
    instances: &mut [InstanceResults],
    grid: &GridSpec,
    cache_dir: &Path,
    threads: usize,
    shard: Option<Shard>,
) -> Result<usize, EvalError>
where
    R: EpisodeRunner + ?Sized,
{
    if runners.len() != instances.len() {
        return Err(EvalError::InvalidArgument {
            name: "runners",
            reason: format!(
                "{} runners for {} instances",
                runners.len(),
                instances.len()
            ),
        });
    }
    if instances.len() < 2 {
        return Ok(0);
    }
    let ext_mags = grid.extension_magnitudes();
    let max_key = crate::grid::magnitude_key(grid.max_magnitude());
    let noop = |_: usize, _: usize| {};
    let progress = Progress {
        callback: &noop,
        state: Mutex::new((0, 0)),
    };
    let value = |inst: &InstanceResults, d: Direction, key: u64| -> Option<f64> {
        if key == max_key {
            inst.cells
                .iter()
                .find(|c| c.direction == Some(d) && crate::grid::magnitude_key(c.magnitude) == key)
                .map(|c| c.survival_pct)
        } else {
            inst.extension
                .iter()
                .find(|c| c.direction == Some(d) && crate::grid::magnitude_key(c.magnitude) == key)
                .map(|c| c.survival_pct)
        }
    };
    let mut added = 0;
    let mut waiting: Vec<(String, String, Vec<String>)> = Vec::new();
    for &d in &grid.directions {
        // the mean curve's last point: the largest grid magnitude, then every extension
        // magnitude all instances have
        let mut last = max_key;
        for &m in &ext_mags {
            let k = crate::grid::magnitude_key(m);
            if instances.iter().all(|i| value(i, d, k).is_some()) {
                last = k;
            } else {
                break;
            }
        }
        loop {
            let vals: Option<Vec<f64>> = instances.iter().map(|i| value(i, d, last)).collect();
            let Some(vals) = vals else { break };
            let mean = vals.iter().sum::<f64>() / vals.len() as f64;
            if mean < SURVIVAL_THRESHOLD_PCT {
                break;
            }
            let Some(&next) = ext_mags
                .iter()
                .find(|&&m| crate::grid::magnitude_key(m) > last)
            else {
                break;
            };
            let nk = crate::grid::magnitude_key(next);
            let waiting_before = waiting.len();
            for (runner, inst) in runners.iter().zip(instances.iter_mut()) {
                if value(inst, d, nk).is_some() {
                    continue;
                }
                let name = inst.instance.clone();
                let ctx = Ctx {
                    grid,
                    instance: &name,
                    base_seed: inst.base_seed,
                    cache_dir,
                    shard,
                };
                match run_cells(*runner, &ctx, &[CellSpec::new(d, next)], threads, &progress) {
                    Ok(done) => {
                        inst.extension.extend(done);
                        added += 1;
                    }
                    // a shard goes on with the other instances and directions
                    Err(EvalError::ShardPending {
                        instance,
                        shard,
                        cells,
                    }) => waiting.push((instance, shard, cells)),
                    Err(e) => return Err(e),
                }
            }
            if waiting.len() > waiting_before {
                break; // this direction's mean needs the other shards' shares first
            }
            last = nk;
        }
    }
    if !waiting.is_empty() {
        let shard = waiting[0].1.clone();
        let instance = waiting
            .iter()
            .map(|w| w.0.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        return Err(EvalError::ShardPending {
            instance,
            shard,
            cells: waiting.into_iter().flat_map(|w| w.2).collect(),
        });
    }
    for inst in instances.iter_mut() {
        let order = |c: &CellResult| {
            (
                c.direction
                    .and_then(|d| grid.directions.iter().position(|x| *x == d))
                    .unwrap_or(usize::MAX),
                crate::grid::magnitude_key(c.magnitude),
            )
        };
        inst.extension.sort_by_key(order);
    }
    Ok(added)
}
