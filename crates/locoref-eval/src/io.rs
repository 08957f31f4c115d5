//! File access that names the file on failure: atomic writes (`locoref_io::atomic_write`),
//! reads and folder creation as [`EvalError`]s.

use crate::EvalError;
use std::path::Path;

/// Writes `bytes` to `path` atomically: readers see the old file or the complete new one, never a part.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    locoref_io::atomic_write(path, bytes).map_err(|e| EvalError::io(e.path, e.action, e.source))
}

/// Reads a whole file to a string, naming the file on failure.
pub fn read_to_string(path: &Path) -> Result<String, EvalError> {
    std::fs::read_to_string(path).map_err(|e| EvalError::io(path, "read", e))
}

/// Creates a folder and its parents, naming the folder on failure.
pub fn create_dir_all(path: &Path) -> Result<(), EvalError> {
    std::fs::create_dir_all(path).map_err(|e| EvalError::io(path, "create folder", e))
}
