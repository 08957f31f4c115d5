//! `locoref`: the top of the stack as a library — single episodes ([`episode`]), browser
//! replays ([`replay`]) and the resumable experiment plan ([`plan`]) over the libraries below
//! (`locoref-env`, `locoref-rl`, `locoref-eval`), so that every front end (the CLI, the Python
//! package) runs the same code paths; they report through events and print nothing. [`cli`]
//! holds the printing of those events (the binary's and the Python extension's) and, with the
//! default `cli` feature, the `locoref` binary's argument parsing; the Python extension builds
//! without it (no clap, no indicatif).

pub mod cli;
pub mod episode;
pub mod eval;
pub mod fuzz;
#[cfg(feature = "go2")]
pub mod go2;
pub mod plan;
pub mod replay;

pub use episode::{
    act_json, drive, resolve, run_figures, run_json, Driven, EpisodeOptions, COMMAND_LIMITS,
};
pub use locoref_eval::controller::{shipped_policy, ControllerRef, RefForm, ShippedPolicy};
pub use locoref_eval::job::write_json_atomic;
