//! Helpers shared by the CLI's integration tests.

use std::process::Output;

/// Asserts a `locoref` process succeeded (printing both streams otherwise) and returns its stdout.
pub fn ok(out: &Output) -> String {
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}
