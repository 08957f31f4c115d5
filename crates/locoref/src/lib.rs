//! `locoref`: the top of the stack as a library — single episodes ([`episode`]), browser
//! replays ([`replay`]) and the resumable experiment plan ([`plan`]) over the libraries below
//! (`locoref-env`, `locoref-rl`, `locoref-eval`), so that every front end (the CLI, the Python
//! package) runs the same code paths. With the default `cli` feature it also holds the
//! `locoref` binary's argument parsing and printing ([`cli`]); the Python extension builds
//! without it (no clap, no indicatif).

pub mod episode;
#[cfg(feature = "go2")]
pub mod go2;
pub mod log;
pub mod plan;
pub mod replay;

#[cfg(feature = "cli")]
pub mod cli;

pub use episode::{
    act_json, drive, resolve, run_figures, run_json, Driven, EpisodeOptions, COMMAND_LIMITS,
};
pub use locoref_eval::controller::{proposed_policy, ControllerRef, RefForm};
pub use locoref_eval::job::write_json_atomic;
