//! Helpers shared by the CLI's integration tests.
// each test file uses a part of them
#![allow(dead_code)]

use std::process::Output;

/// Asserts a `locoref` process succeeded (printing both streams otherwise) and returns its stdout.
pub fn ok(out: &Output) -> String {
    ok_as("locoref", out)
}

/// [`ok`] for the process `what` (named in the failure).
pub fn ok_as(what: &str, out: &Output) -> String {
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{what} failed:\n{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}
