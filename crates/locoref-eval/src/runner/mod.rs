//! Running the grid: the episode-runner trait, parallel execution, per-cell cache, c50 extension.
//!
//! * `results`: what episodes, cells and instances produced ([`EpisodeOutcome`],
//!   [`EpisodeRecord`], [`CellResult`], [`InstanceResults`]).
//! * `shard`: [`Shard`], one share of a grid's episodes.
//! * `cache`: the per-cell cache and shard files (formats, paths, loading, checking, merging).
//! * `executor`: [`run_grid`], [`run_grid_shard`] and the mean-curve extension
//!   ([`extend_for_mean_curve`], [`extend_for_mean_curve_shard`]).

mod cache;
mod executor;
mod results;
mod shard;

use crate::grid::CellSpec;

pub use cache::{cache_path, shard_path, CACHE_FORMAT, SHARDS_DIR, SHARD_FORMAT};
pub use executor::{extend_for_mean_curve, extend_for_mean_curve_shard, run_grid, run_grid_shard};
pub use results::{CellResult, EpisodeOutcome, EpisodeRecord, InstanceResults};
pub use shard::Shard;

/// Survival threshold (%) used by the extension rule and by c50.
pub const SURVIVAL_THRESHOLD_PCT: f64 = 50.0;

/// The simulation side: runs one episode of a cell from a seed. Must be deterministic in the seed.
pub trait EpisodeRunner: Sync {
    /// Simulates one episode of `cell` seeded with `episode_seed`.
    fn run(&self, cell: &CellSpec, episode_seed: u64) -> EpisodeOutcome;
}
