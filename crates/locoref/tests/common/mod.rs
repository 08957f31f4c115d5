//! Helpers shared by the CLI's integration tests.
// each test file uses a part of them
#![allow(dead_code)]

use std::path::Path;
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

/// Asserts a `locoref eval` process succeeded and returns its stdout and stderr together.
pub fn ok_eval(o: Output) -> String {
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "locoref eval failed:\n{text}");
    text
}

/// A JSON file's value.
pub fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

/// The cell caches (`*.json`) of an eval cache folder, name → bytes, sorted by name.
pub fn cache_cells(cache: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(cache)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}
