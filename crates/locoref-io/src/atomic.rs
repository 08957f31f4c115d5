//! Atomic file writes: the bytes go to a temporary file in the target's folder
//! (`.<name>.<pid>.<n>.tmp`, unique within and across processes), are synced, and the file is
//! renamed into place, so readers see the old file or the complete new one, never a part.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A failed atomic write: which step failed on which file (the temporary one, or the target
/// for the rename).
#[derive(Debug)]
pub struct AtomicWriteError {
    /// The file the step worked on.
    pub path: PathBuf,
    /// The file being written (`path` is its temporary file for the steps before the rename).
    pub target: PathBuf,
    /// The step: `create`, `write`, `sync` or `rename into place`.
    pub action: &'static str,
    /// The operating system's error.
    pub source: std::io::Error,
}

impl std::fmt::Display for AtomicWriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot {} {}", self.action, self.path.display())?;
        if self.path != self.target {
            write!(f, ", the temporary file of {}", self.target.display())?;
        }
        write!(f, ": {}", self.source)
    }
}

impl std::error::Error for AtomicWriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// Writes `bytes` to `path` atomically (temporary file alongside, fsync, rename); on failure
/// the temporary file is removed.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), AtomicWriteError> {
    let tmp = temp_path(path);
    let target = path;
    let fail = |path: &Path, action, source| AtomicWriteError {
        path: path.to_path_buf(),
        target: target.to_path_buf(),
        action,
        source: disk_full_named(source),
    };
    let result = (|| {
        let mut file = std::fs::File::create(&tmp).map_err(|e| fail(&tmp, "create", e))?;
        file.write_all(bytes).map_err(|e| fail(&tmp, "write", e))?;
        file.sync_all().map_err(|e| fail(&tmp, "sync", e))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| fail(path, "rename into place", e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// ENOSPC of Linux (and most Unixes): no space left on the device.
const ENOSPC: i32 = 28;
/// EDQUOT of Linux: the user's disk quota is exhausted.
const EDQUOT: i32 = 122;

/// Whether `e` says the disk (or the user's quota on it) is full.
pub fn is_disk_full(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::StorageFull || matches!(e.raw_os_error(), Some(ENOSPC | EDQUOT))
}

/// `e` with "the disk is full" in its message where it says so (its kind kept), so every
/// message built from it tells the user what to do; other errors pass through unchanged.
pub fn disk_full_named(e: std::io::Error) -> std::io::Error {
    if is_disk_full(&e) {
        std::io::Error::new(
            std::io::ErrorKind::StorageFull,
            format!("the disk is full ({e}); free some space and run again"),
        )
    } else {
        e
    }
}

/// The temporary file an atomic write of `path` goes through.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_string());
    let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(stem: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("locoref-io-{stem}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_write_replaces_the_file_and_leaves_no_temporary() {
        let d = scratch("replace");
        let p = d.join("a.json");
        atomic_write(&p, b"old").unwrap();
        atomic_write(&p, b"new contents").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new contents");
        let names: Vec<String> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["a.json"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_full_disk_is_named_in_the_message_and_keeps_its_kind() {
        let e = disk_full_named(std::io::Error::from_raw_os_error(ENOSPC));
        assert_eq!(e.kind(), std::io::ErrorKind::StorageFull);
        assert!(e.to_string().starts_with("the disk is full ("), "{e}");
        assert!(is_disk_full(&e));
        let other = disk_full_named(std::io::Error::from_raw_os_error(2));
        assert_eq!(other.kind(), std::io::ErrorKind::NotFound);
        assert!(!other.to_string().contains("disk is full"), "{other}");
    }

    #[test]
    fn temporaries_are_hidden_unique_and_beside_the_target() {
        let p = Path::new("/some/dir/final.safetensors");
        let (a, b) = (temp_path(p), temp_path(p));
        assert_ne!(a, b);
        assert_eq!(a.parent(), p.parent());
        let name = a.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with(".final.safetensors.") && name.ends_with(".tmp"),
            "{name}"
        );
    }

    #[test]
    fn a_failed_write_names_the_step_and_file_and_removes_its_temporary() {
        let d = scratch("fail");
        // the target is a non-empty folder: the rename into place fails
        let target = d.join("taken");
        std::fs::create_dir_all(target.join("inside")).unwrap();
        let e = atomic_write(&target, b"x").unwrap_err();
        assert_eq!(e.action, "rename into place");
        assert_eq!(e.path, target);
        assert!(
            e.to_string().starts_with("cannot rename into place "),
            "{e}"
        );
        let left: Vec<_> = std::fs::read_dir(&d).unwrap().collect();
        assert_eq!(left.len(), 1, "only the folder remains");
        // a missing folder: creating the temporary fails and names it
        let e = atomic_write(&d.join("missing/x.json"), b"x").unwrap_err();
        assert_eq!(e.action, "create");
        assert_eq!(e.target, d.join("missing/x.json"));
        assert!(e.to_string().contains(", the temporary file of "), "{e}");
        assert!(e.path.starts_with(d.join("missing")));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
