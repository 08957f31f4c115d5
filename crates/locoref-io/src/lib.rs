//! The workspace's leaf: the helpers every layer shares, with no project dependency (std
//! only) — atomic file writes ([`atomic`]), bounded reads of outside files ([`read`]), FNV-1a fingerprints ([`fnv`]) and file-safe names
//! ([`names`]). Each exists once; fingerprints and file names of finished work depend on
//! [`fnv1a64`] and [`sanitize_name`] staying exactly as they are.

pub mod atomic;
pub mod fnv;
pub mod names;
pub mod read;

pub use atomic::{atomic_write, disk_full_named, is_disk_full, AtomicWriteError};
pub use fnv::fnv1a64;
pub use names::sanitize_name;
pub use read::{
    read_limited, read_text_limited, ReadError, MAX_CHECKPOINT_BYTES, MAX_JSON_FILE_BYTES,
    MAX_TEXT_FILE_BYTES,
};
