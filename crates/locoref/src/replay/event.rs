//! What a replay reports while it works; a front end decides how to show it (the CLI prints
//! it, see `cli::print::print_replay_event`).

use super::record::Recording;
use crate::episode::EpisodeOptions;
use locoref_env::episode::EpisodeResult;
use locoref_eval::runner::{EpisodeOutcome, EpisodeRecord};
use std::path::Path;

/// One step of a replay, in the order it happens.
pub enum ReplayEvent<'a> {
    /// A `run`-style episode was recorded.
    Run {
        /// The controller's name.
        controller: &'a str,
        /// The episode's options (command, seed).
        options: &'a EpisodeOptions,
        /// Its figures.
        result: &'a EpisodeResult,
        /// The recording (its push and fall).
        recording: &'a Recording,
    },
    /// An evaluation folder has no setup file: the backbone with the default configuration
    /// is assumed.
    SetupMissing {
        /// The results folder.
        dir: &'a Path,
    },
    /// An evaluation episode was rerun.
    EvalEpisode {
        /// The results folder.
        dir: &'a Path,
        /// The instance.
        instance: &'a str,
        /// The cell's label.
        cell: &'a str,
        /// The cached record.
        cached: &'a EpisodeRecord,
        /// The rerun's outcome.
        replayed: &'a EpisodeOutcome,
        /// Whether they agree.
        matches: bool,
    },
    /// One failed episode of `--failures` was rerun and written.
    Failure {
        /// The cell's label.
        cell: &'a str,
        /// The episode's index in its cell.
        episode: u32,
        /// The rerun's outcome.
        replayed: &'a EpisodeOutcome,
        /// Whether it agrees with the cache.
        matches: bool,
        /// The replay page.
        file: &'a Path,
        /// Its size (bytes).
        bytes: usize,
    },
    /// `--failures` wrote all its replays.
    FailuresDone {
        /// Replays written.
        written: usize,
        /// At most this many per cell.
        per_cell: u32,
        /// The folder.
        out: &'a Path,
    },
    /// A `locoref go2` tick log was turned into a recording.
    Go2Log {
        /// The log file.
        log: &'a Path,
        /// Its ticks.
        ticks: usize,
        /// The recording (frames, duration, the safety damping if any).
        recording: &'a Recording,
    },
    /// A replay page (and the trajectory file, if asked for) was written.
    Written {
        /// The page.
        page: &'a Path,
        /// Its size (bytes).
        bytes: usize,
        /// The recording (frames, rate, duration).
        recording: &'a Recording,
        /// The trajectory file.
        trajectory: Option<&'a Path>,
    },
}

/// Where a replay sends its [`ReplayEvent`]s.
pub type ReplayObserver<'o> = &'o mut dyn FnMut(&ReplayEvent<'_>);
