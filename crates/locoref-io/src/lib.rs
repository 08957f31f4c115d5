//! The workspace's leaf: the helpers every layer shares, with no project dependency (std
//! only) — atomic file writes ([`atomic`]), FNV-1a fingerprints ([`fnv`]) and file-safe names
//! ([`names`]). Each exists once; fingerprints and file names of finished work depend on
//! [`fnv1a64`] and [`sanitize_name`] staying exactly as they are.

pub mod atomic;
pub mod fnv;
pub mod names;

pub use atomic::{atomic_write, AtomicWriteError};
pub use fnv::fnv1a64;
pub use names::sanitize_name;
