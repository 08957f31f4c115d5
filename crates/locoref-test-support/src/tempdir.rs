//! Folders for tests that write files.
//!
//! Names carry the process id (and, for [`unique_dir`], the time) so concurrent test binaries
//! do not share a folder.

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// `{system temp dir}/{stem}-{pid}`, created if missing; what is already there is kept.
pub fn pid_dir(stem: &str) -> PathBuf {
    created(&std::env::temp_dir().join(format!("{stem}-{}", std::process::id())))
}

/// `{system temp dir}/{stem}-{pid}`, emptied (removed and created again).
pub fn fresh_pid_dir(stem: &str) -> PathBuf {
    emptied(&std::env::temp_dir().join(format!("{stem}-{}", std::process::id())))
}

/// `{system temp dir}/{stem}-{pid}-{nanoseconds since the epoch}`, created: a new folder
/// per call.
pub fn unique_dir(stem: &str) -> PathBuf {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos();
    created(&std::env::temp_dir().join(format!("{stem}-{}-{nanos}", std::process::id())))
}

/// `dir`, removed if it exists and created again, empty.
pub fn emptied(dir: &Path) -> PathBuf {
    let _ = std::fs::remove_dir_all(dir);
    created(dir)
}

fn created(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    dir.to_path_buf()
}

/// A fresh, empty folder `{CARGO_TARGET_TMPDIR}/{package}-tests/{name}` (cargo's per-target
/// temp dir, set for integration tests and benches only), e.g. `scratch!("resume")`.
#[macro_export]
macro_rules! scratch {
    ($name:expr) => {
        $crate::tempdir::emptied(
            &::std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
                .join(concat!(env!("CARGO_PKG_NAME"), "-tests"))
                .join($name),
        )
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pid_dirs_keep_or_empty_their_contents_and_unique_dirs_differ() {
        let kept = pid_dir("locoref-test-support-kept");
        std::fs::write(kept.join("f"), "x").unwrap();
        assert!(pid_dir("locoref-test-support-kept").join("f").exists());
        let fresh = fresh_pid_dir("locoref-test-support-kept");
        assert_eq!(fresh, kept);
        assert_eq!(std::fs::read_dir(&fresh).unwrap().count(), 0);
        std::fs::remove_dir_all(&fresh).unwrap();

        let a = unique_dir("locoref-test-support-unique");
        let b = unique_dir("locoref-test-support-unique");
        assert_ne!(a, b);
        assert!(a.is_dir() && b.is_dir());
        std::fs::remove_dir_all(&a).unwrap();
        std::fs::remove_dir_all(&b).unwrap();
    }
}
