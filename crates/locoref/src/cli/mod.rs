//! The front ends' side of the `locoref` crate: the printing of the libraries' events
//! ([`print`], shared with the Python extension) and, with the `cli` feature, the `locoref`
//! binary — argument parsing ([`args`]), dispatch, progress bars. Every subcommand parses its
//! arguments, calls one library function and prints what it returns and reports.

pub mod print;

#[cfg(feature = "cli")]
mod app;
#[cfg(feature = "cli")]
pub mod args;
#[cfg(feature = "cli")]
pub mod bench;
#[cfg(feature = "cli")]
mod commands;

#[cfg(feature = "cli")]
pub use app::main;
