//! File access that names the file on failure: atomic writes (`locoref_io::atomic_write`),
//! reads and folder creation as [`EvalError`]s.

use crate::EvalError;
use std::path::Path;

/// Writes `bytes` to `path` atomically: readers see the old file or the complete new one, never a part.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    // the file being written is named (not its temporary file)
    locoref_io::atomic_write(path, bytes).map_err(|e| EvalError::io(e.target, e.action, e.source))
}

/// Reads a whole UTF-8 file of at most [`locoref_io::MAX_JSON_FILE_BYTES`] (refused before
/// reading) to a string, naming the file on failure.
pub fn read_to_string(path: &Path) -> Result<String, EvalError> {
    locoref_io::read_text_limited(
        path,
        "results or cache file",
        locoref_io::MAX_JSON_FILE_BYTES,
    )
    .map_err(|e| EvalError::io(path, "read", e.into_io_reason()))
}

/// A bounded UTF-8 read of `what` (the kind of file, for the refusal) at most `limit` bytes.
pub fn read_text(path: &Path, what: &'static str, limit: u64) -> Result<String, EvalError> {
    locoref_io::read_text_limited(path, what, limit).map_err(|e| EvalError::Other(e.to_string()))
}

/// Creates a folder and its parents, naming the folder on failure.
pub fn create_dir_all(path: &Path) -> Result<(), EvalError> {
    std::fs::create_dir_all(path).map_err(|e| EvalError::io(path, "create folder", e))
}
