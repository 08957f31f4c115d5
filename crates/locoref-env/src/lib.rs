//! The controller-in-the-loop environment (paper Sec. III-A): typed configuration, episode
//! initialization, the 500 Hz controller–simulator loop, disturbances and survival criteria.

// Per-leg and per-joint loops index several parallel arrays; ranges read best here.
#![allow(clippy::needless_range_loop)]

pub mod action;
pub mod config;
pub mod domain;
pub mod env;
pub mod episode;
pub mod estimation;
pub mod interface;
pub mod joint;
pub mod pool;
pub mod pushes;
pub mod reward;
pub mod terrain;
pub mod world;

pub use config::SimConfig;
pub use episode::{
    run_episode, run_episode_observed, Disturbance, EpisodeResult, EpisodeSpec, Plant,
};
