//! Error type of the evaluation crate.

use std::fmt;
use std::path::PathBuf;

/// Everything that can go wrong while running, loading, reporting or plotting an evaluation.
#[derive(Debug)]
pub enum EvalError {
    /// A filesystem operation failed on `path`.
    Io {
        /// File or folder the operation was applied to.
        path: PathBuf,
        /// What was being done ("read", "write", "create folder", ...).
        op: &'static str,
        /// Underlying error.
        source: std::io::Error,
    },
    /// A cache file exists but cannot be parsed or is internally inconsistent.
    CorruptCache {
        /// The offending cache file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A cache file is valid but belongs to a different run (instance, seed, grid, cell).
    CacheMismatch {
        /// The offending cache file.
        path: PathBuf,
        /// The field that differs.
        field: String,
        /// Value this run expects.
        expected: String,
        /// Value found in the file.
        found: String,
    },
    /// A results file (or in-memory result set) is malformed.
    InvalidResults {
        /// File the results came from, when known.
        path: Option<PathBuf>,
        /// JSON-style path of the bad field, e.g. `instances[1].cells[3].survived`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A grid specification is unusable.
    InvalidGrid {
        /// The offending field of `GridSpec`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A job setting is out of range or does not fit the others. The setting is named as the
    /// library knows it (`threads`, `durations`); each front end spells it its own way (the
    /// CLI's `--threads`, Python's `threads=`): `locoref::cli` maps the name to its flag.
    InvalidArgument {
        /// The setting's name (a field of `EvalJob` or of a function's arguments).
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The episode runner panicked; cells finished before the panic stay cached.
    RunnerPanicked {
        /// Instance being evaluated.
        instance: String,
        /// Cell label, e.g. `left 4.0 m/s`.
        cell: String,
        /// Episode index inside the cell.
        episode: u32,
        /// Panic payload, when it was a string.
        message: String,
    },
    /// A sharded run did its share of the cells it needs next; other shards' shares are missing.
    ShardPending {
        /// Instance whose cells wait for other shards.
        instance: String,
        /// The shard, "K/N".
        shard: String,
        /// Labels of the cells that wait.
        cells: Vec<String>,
    },
    /// Result sets or instances that must share a grid do not.
    Inconsistent {
        /// What was being combined.
        what: String,
        /// How they differ.
        reason: String,
    },
    /// No TrueType font was found for plot text.
    FontMissing {
        /// Every path that was tried.
        searched: Vec<PathBuf>,
    },
    /// A font file exists but could not be used.
    BadFont {
        /// The font file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// Rendering a figure failed.
    Plot {
        /// Output file.
        path: PathBuf,
        /// Backend error text.
        reason: String,
    },
    /// A failure that a layer below reports in words (a configuration, a controller's
    /// policy, the model), passed on as it was worded.
    Other(String),
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EvalError::Io { path, op, source } => {
                write!(f, "cannot {op} {}: {source}", path.display())
            }
            EvalError::CorruptCache { path, reason } => write!(
                f,
                "corrupt cache file {}: {reason} (delete it to re-run that cell)",
                path.display()
            ),
            EvalError::CacheMismatch {
                path,
                field,
                expected,
                found,
            } => write!(
                f,
                "cache file {} belongs to another run: field `{field}` is {found}, this run expects {expected} (use another cache folder or delete the file)",
                path.display()
            ),
            EvalError::InvalidResults {
                path: Some(path),
                field,
                reason,
            } => write!(f, "invalid results file {}: `{field}`: {reason}", path.display()),
            EvalError::InvalidResults {
                path: None,
                field,
                reason,
            } => write!(f, "invalid results: `{field}`: {reason}"),
            EvalError::InvalidGrid { field, reason } => {
                write!(f, "invalid grid: `{field}`: {reason}")
            }
            EvalError::InvalidArgument { name, reason } => write!(f, "`{name}`: {reason}"),
            EvalError::RunnerPanicked {
                instance,
                cell,
                episode,
                message,
            } => write!(
                f,
                "episode runner panicked in instance `{instance}`, cell {cell}, episode {episode}: {message} (finished cells are cached; re-run to resume)"
            ),
            EvalError::ShardPending {
                instance,
                shard,
                cells,
            } => write!(
                f,
                "shard {shard} of instance `{instance}` has done its share; {} cell(s) wait for the other shards ({}{})",
                cells.len(),
                cells.iter().take(4).cloned().collect::<Vec<_>>().join(", "),
                if cells.len() > 4 { ", …" } else { "" }
            ),
            EvalError::Inconsistent { what, reason } => write!(f, "{what}: {reason}"),
            EvalError::FontMissing { searched } => {
                write!(f, "no TrueType font for plot text; tried ")?;
                for (i, p) in searched.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{}", p.display())?;
                }
                write!(
                    f,
                    ". Install Debian's fonts-dejavu-core (apt-get install -y fonts-dejavu-core, which provides {}) or set {}=/path/to/font.ttf",
                    crate::plots::DEFAULT_FONT,
                    crate::plots::FONT_ENV
                )
            }
            EvalError::BadFont { path, reason } => {
                write!(f, "cannot use font {}: {reason}", path.display())
            }
            EvalError::Plot { path, reason } => {
                write!(f, "cannot render figure {}: {reason}", path.display())
            }
            EvalError::Other(reason) => f.write_str(reason),
        }
    }
}

impl std::error::Error for EvalError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            EvalError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl EvalError {
    /// Attaches a file path to an [`EvalError::InvalidResults`] that has none; other errors pass through.
    pub fn with_path(self, file: Option<&std::path::Path>) -> Self {
        match self {
            EvalError::InvalidResults {
                path: None,
                field,
                reason,
            } => EvalError::InvalidResults {
                path: file.map(std::path::Path::to_path_buf),
                field,
                reason,
            },
            other => other,
        }
    }

    /// Builds an [`EvalError::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, op: &'static str, source: std::io::Error) -> Self {
        EvalError::Io {
            path: path.into(),
            op,
            source,
        }
    }
}

impl From<String> for EvalError {
    fn from(reason: String) -> Self {
        EvalError::Other(reason)
    }
}

impl From<&str> for EvalError {
    fn from(reason: &str) -> Self {
        EvalError::Other(reason.to_string())
    }
}

/// Front ends that report errors as text (the plan, the replay, Python) take the message.
impl From<EvalError> for String {
    fn from(e: EvalError) -> Self {
        e.to_string()
    }
}

impl EvalError {
    /// A setting out of range: `name` as the library knows it, `reason` what was expected.
    pub fn setting(name: &'static str, reason: impl Into<String>) -> Self {
        EvalError::InvalidArgument {
            name,
            reason: reason.into(),
        }
    }
}
