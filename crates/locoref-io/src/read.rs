//! Bounded reads of outside files: a file's size is checked against a stated limit before
//! anything is allocated (and the read stops one byte past the limit, for files that grow or
//! report no size), and text must be UTF-8; every refusal names the file, the byte count or
//! range, and what was expected.

use std::io::Read;
use std::path::{Path, PathBuf};

/// Largest configuration or plan file read (TOML): 16 MiB.
pub const MAX_TEXT_FILE_BYTES: u64 = 16 << 20;
/// Largest results, cell-cache, shard or setup file read (JSON): 256 MiB.
pub const MAX_JSON_FILE_BYTES: u64 = 256 << 20;
/// Largest policy checkpoint read (safetensors): 1 GiB.
pub const MAX_CHECKPOINT_BYTES: u64 = 1 << 30;

/// Why a bounded read failed.
#[derive(Debug)]
pub enum ReadError {
    /// The operating system refused (missing file, permissions, a folder, ...).
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is larger than the limit for its kind; nothing was allocated for it.
    TooLarge {
        /// The file.
        path: PathBuf,
        /// What the file was read as ("plan", "policy checkpoint", ...).
        what: &'static str,
        /// Its size in bytes (at least `limit + 1` where the size was found by reading).
        size: u64,
        /// The limit in bytes.
        limit: u64,
    },
    /// A text file holds bytes that are not UTF-8.
    NotUtf8 {
        /// The file.
        path: PathBuf,
        /// What the file was read as.
        what: &'static str,
        /// Offset of the first byte that is not valid UTF-8.
        offset: usize,
    },
}

impl ReadError {
    /// The file the read failed on.
    pub fn path(&self) -> &Path {
        match self {
            ReadError::Io { path, .. }
            | ReadError::TooLarge { path, .. }
            | ReadError::NotUtf8 { path, .. } => path,
        }
    }

    /// The error as an [`std::io::Error`] of the matching kind, its message naming the file.
    pub fn into_io(self) -> std::io::Error {
        std::io::Error::new(self.kind(), self.to_string())
    }

    /// The error as an [`std::io::Error`] of the matching kind whose message is
    /// [`ReadError::reason`], for callers that name the file themselves.
    pub fn into_io_reason(self) -> std::io::Error {
        match self {
            ReadError::Io { source, .. } => source,
            other => std::io::Error::new(other.kind(), other.reason()),
        }
    }

    /// The [`std::io::ErrorKind`] that fits.
    pub fn kind(&self) -> std::io::ErrorKind {
        match self {
            ReadError::Io { source, .. } => source.kind(),
            ReadError::TooLarge { .. } => std::io::ErrorKind::FileTooLarge,
            ReadError::NotUtf8 { .. } => std::io::ErrorKind::InvalidData,
        }
    }

    /// What is wrong, without the file's name.
    pub fn reason(&self) -> String {
        match self {
            ReadError::Io { source, .. } => source.to_string(),
            ReadError::TooLarge {
                what, size, limit, ..
            } => format!(
                "{size} bytes, more than the {limit} bytes a {what} may have (refused before \
                 reading it)"
            ),
            ReadError::NotUtf8 { what, offset, .. } => {
                format!("byte {offset} is not UTF-8 (expected a {what} as UTF-8 text)")
            }
        }
    }
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadError::Io { path, source } => {
                write!(f, "cannot read {}: {}", path.display(), source)
            }
            other => write!(f, "{}: {}", other.path().display(), other.reason()),
        }
    }
}

impl std::error::Error for ReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ReadError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Reads the whole of `path` (a `what`, e.g. "policy checkpoint"), refusing a file of more
/// than `limit` bytes before allocating for it.
pub fn read_limited(path: &Path, what: &'static str, limit: u64) -> Result<Vec<u8>, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let too_large = |size| ReadError::TooLarge {
        path: path.to_path_buf(),
        what,
        size,
        limit,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if meta.is_dir() {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "is a folder, expected a file",
        )));
    }
    if meta.len() > limit {
        return Err(too_large(meta.len()));
    }
    // the reported size only sizes the buffer; the read itself stops past the limit
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// [`read_limited`] for a UTF-8 text file; bytes that are not UTF-8 are refused with their
/// offset.
pub fn read_text_limited(path: &Path, what: &'static str, limit: u64) -> Result<String, ReadError> {
    let bytes = read_limited(path, what, limit)?;
    String::from_utf8(bytes).map_err(|e| ReadError::NotUtf8 {
        path: path.to_path_buf(),
        what,
        offset: e.utf8_error().valid_up_to(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(stem: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("locoref-io-read-{stem}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_file_over_the_limit_is_refused_with_its_size_and_the_limit() {
        let d = scratch("limit");
        let p = d.join("big.toml");
        std::fs::write(&p, vec![b'a'; 101]).unwrap();
        assert_eq!(read_limited(&p, "plan", 101).unwrap().len(), 101);
        let e = read_limited(&p, "plan", 100).unwrap_err();
        assert!(
            matches!(
                e,
                ReadError::TooLarge {
                    size: 101,
                    limit: 100,
                    ..
                }
            ),
            "{e}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains(&p.display().to_string()) && msg.contains("101 bytes"),
            "{msg}"
        );
        assert!(msg.contains("100 bytes a plan may have"), "{msg}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_file_that_reports_no_size_is_cut_at_the_limit() {
        // /dev/zero reports size 0 and never ends: the read must stop past the limit
        let e = read_limited(Path::new("/dev/zero"), "plan", 1000).unwrap_err();
        assert!(matches!(e, ReadError::TooLarge { size: 1001, .. }), "{e}");
    }

    #[test]
    fn text_that_is_not_utf8_is_refused_at_its_offset_and_folders_and_missing_files_named() {
        let d = scratch("utf8");
        let p = d.join("c.toml");
        std::fs::write(&p, b"ab\xffcd").unwrap();
        let e = read_text_limited(&p, "configuration", 100).unwrap_err();
        assert!(matches!(e, ReadError::NotUtf8 { offset: 2, .. }), "{e}");
        assert!(e.to_string().contains("byte 2"), "{e}");
        let e = read_limited(&d, "plan", 100).unwrap_err();
        assert!(e.to_string().contains("folder"), "{e}");
        let e = read_limited(&d.join("missing"), "plan", 100).unwrap_err();
        assert_eq!(e.into_io().kind(), std::io::ErrorKind::NotFound);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
