//! The per-cell cache and the shards' per-cell share files: formats, paths, loading (with
//! every check), storing and merging complete shares into the cell cache.

use super::{CellResult, EpisodeRecord, Shard};
use crate::grid::{episode_seed, CellSpec, Direction, GridSpec};
use crate::io::{atomic_write, create_dir_all, read_to_string};
use crate::EvalError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Format tag written into every cache file.
pub const CACHE_FORMAT: &str = "locoref-eval-cell-v1";

/// Format tag of a shard's share of one cell (`<cache>/shards/…__shard-K-of-N.json`).
pub const SHARD_FORMAT: &str = "locoref-eval-shard-v1";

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

/// The instance as it appears in cache file names (`[A-Za-z0-9._-]`).
fn sanitize(instance: &str) -> String {
    locoref_io::sanitize_name(instance, &['.', '-', '_'])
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

/// One instance's run over a cache folder: what its cache and shard files must match.
pub(super) struct Ctx<'a> {
    pub(super) grid: &'a GridSpec,
    pub(super) instance: &'a str,
    pub(super) base_seed: u64,
    pub(super) cache_dir: &'a Path,
    pub(super) shard: Option<Shard>,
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

    pub(super) fn load_cached(&self, cell: &CellSpec) -> Result<Option<CellResult>, EvalError> {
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

    pub(super) fn store(&self, result: &CellResult) -> Result<(), EvalError> {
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
    pub(super) fn load_shard(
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
    pub(super) fn store_shard(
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
    pub(super) fn merge_shards(&self, cell: &CellSpec) -> Result<Option<CellResult>, EvalError> {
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
