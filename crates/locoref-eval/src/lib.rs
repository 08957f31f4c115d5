#![warn(missing_docs)]
//! Evaluation protocol of locoref, independent of how episodes are simulated.
//!
//! * [`grid`]: directions, the disturbance grid, cells and deterministic per-episode seeds.
//! * [`runner`]: the [`EpisodeRunner`] trait and [`run_grid`] (parallel, cached, resumable, c50 extension).
//! * [`stats`]: survival per cell, grid score (eq. 11), mean ± SD across instances, c50, nominal means.
//! * [`report`]: results JSON/CSV and Markdown reports, including side-by-side comparison.
//! * [`recovery`]: return to the commanded motion after a disturbance (recovery time, lateral displacement, heading).
//! * [`plots`]: PNG/SVG figures (survival curves, c50-delta heatmap, nominal metrics, the
//!   ablation study), one colour per controller kind ([`plots::palette`]).
//! * [`controller`]: the one controller reference (backbone | mpc | proposed | policy:PATH | train:JOB).
//! * [`training`]: training curves, robustness curve and run comparison of run folders.
//! * [`job`]: an evaluation job end to end (instances, cache fingerprints, shards, merge, outputs).
//! * [`ablation`]: the channel-ablation study against the paper (Fig. 5, Fig. 6, the arm table).

pub mod ablation;
pub mod controller;
pub mod env_runner;
pub mod error;
pub mod estimation;
pub mod grid;
pub mod io;
pub mod job;
pub mod plots;
pub mod recovery;
pub mod report;
pub mod runner;
pub mod stats;
pub mod training;

pub use controller::{ControllerRef, RefForm};
pub use error::EvalError;
pub use grid::{episode_seed, CellSpec, Direction, ExtensionSpec, GridSpec};
pub use report::{compare, load_result_set, markdown_report, save_result_set};
pub use runner::{
    run_grid, run_grid_shard, CellResult, EpisodeOutcome, EpisodeRecord, EpisodeRunner,
    InstanceResults, Shard,
};
pub use stats::{c50_deltas, c50_from_curve, grid_score, MeanSd, NominalRecord, ResultSet, C50};
