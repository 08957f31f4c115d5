#![warn(missing_docs)]
//! Helpers shared by locoref's tests; a `[dev-dependencies]` entry only, never published.
//!
//! * [`alloc`]: a counting global allocator for the allocation-free hot-path tests. The
//!   `#[global_allocator]` must be declared in the test binary itself:
//!   `locoref_test_support::counting_allocator!();` at the top level of the test file.
//! * [`tempdir`]: per-process and per-call folders under the system temp dir, and
//!   [`scratch!`] for a folder under cargo's per-target temp dir.
//! * `model()` (feature `mujoco`): the default Go2 model. [`dds`]: the Go2 DDS tests' Python
//!   (skip, or fail under `LOCOREF_REQUIRE_DDS=1`, without it).
//! * `csc` (feature `clarabel`): a dense row-major matrix as clarabel's CSC matrix.
//!
//! The crate depends on nothing of locoref's but (optionally) `locoref-model`, so the crates
//! below it (`locoref-qp`, `locoref-control`) can use the dependency-free parts without
//! building MuJoCo.

pub mod alloc;
#[cfg(feature = "clarabel")]
pub mod csc;
pub mod dds;
pub mod tempdir;

/// The default Go2 model (`Go2Model::load_default`), panicking when it does not load.
#[cfg(feature = "mujoco")]
pub fn model() -> locoref_model::Go2Model {
    locoref_model::Go2Model::load_default().expect("model loads")
}
