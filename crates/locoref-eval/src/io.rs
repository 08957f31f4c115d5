//! Atomic file writes (temporary file in the same folder, then rename).

use crate::EvalError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `path` atomically: readers see the old file or the complete new one, never a part.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), EvalError> {
    let tmp = temp_path(path);
    let result = (|| {
        let mut file = std::fs::File::create(&tmp).map_err(|e| EvalError::io(&tmp, "create", e))?;
        file.write_all(bytes)
            .map_err(|e| EvalError::io(&tmp, "write", e))?;
        file.sync_all()
            .map_err(|e| EvalError::io(&tmp, "sync", e))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| EvalError::io(path, "rename into place", e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_string());
    let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()))
}

/// Reads a whole file to a string, naming the file on failure.
pub fn read_to_string(path: &Path) -> Result<String, EvalError> {
    std::fs::read_to_string(path).map_err(|e| EvalError::io(path, "read", e))
}

/// Creates a folder and its parents, naming the folder on failure.
pub fn create_dir_all(path: &Path) -> Result<(), EvalError> {
    std::fs::create_dir_all(path).map_err(|e| EvalError::io(path, "create folder", e))
}
