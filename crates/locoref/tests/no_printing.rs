//! The libraries report through return values and events (`EvalEvent`, `PlanEvent`,
//! `ReplayEvent`, `TrainObserver`); only the front ends print. This test reads every library
//! source file of the workspace (each crate's `src/` and the Python extension's, test modules
//! excepted) and fails on a `print!`/`println!`/`eprint!`/`eprintln!` outside the `locoref`
//! crate's `cli/` module.

use std::path::{Path, PathBuf};

/// Files allowed to print, with the reason and how many print macros they hold.
const ALLOWED: &[(&str, usize, &str)] = &[
    (
        "crates/locoref-model/src/lib.rs",
        3,
        "MuJoCo's log callback: a warning has no caller to return to, and after a fatal error \
     MuJoCo ends the process right away, so stderr is the only place the message can go",
    ),
    (
        "crates/locoref-go2/src/run.rs",
        1,
        "the desk test's key reader: a thread of its own blocked on stdin answers a line it \
         cannot parse on stderr, where the person typed it; the 500 Hz loop never waits for it",
    ),
    (
        "crates/locoref-test-support/src/dds.rs",
        1,
        "test support, not a library: a DDS test that skips says so (SKIPPED ...) on stderr, \
         as the suite's other skipping tests do",
    ),
];

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The library source files: each crate's `src/` and `python/src/`, without the `locoref`
/// crate's `cli/`, binaries (`main.rs`, `bin/`) and test-only files (`tests.rs`).
fn library_sources(root: &Path) -> Vec<(String, PathBuf)> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(root.join("crates"))
        .expect("crates/")
        .filter_map(|e| e.ok())
        .map(|e| e.path().join("src"))
        .filter(|p| p.is_dir())
        .collect();
    dirs.push(root.join("python/src"));
    let mut files = Vec::new();
    for d in &dirs {
        rust_files(d, &mut files);
    }
    files
        .into_iter()
        .map(|p| {
            let rel = p
                .strip_prefix(root)
                .unwrap_or(&p)
                .to_string_lossy()
                .replace('\\', "/");
            (rel, p)
        })
        .filter(|(rel, _)| {
            !rel.starts_with("crates/locoref/src/cli/")
                && !rel.ends_with("/main.rs")
                && !rel.contains("/src/bin/")
                && !rel.ends_with("/tests.rs")
        })
        .collect()
}

/// The source with `#[cfg(test)]` items removed (brace-matched, braces in string and char
/// literals and comments ignored).
fn without_test_items(src: &str) -> String {
    let mut out = String::with_capacity(src.len());
    let mut rest = src;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let item = &rest[at..];
        rest = match item_end(item) {
            Some(end) => &item[end..],
            None => "",
        };
    }
    out.push_str(rest);
    out
}

/// The byte offset just past the item that starts at `s` (its closing brace or semicolon).
fn item_end(s: &str) -> Option<usize> {
    let b = s.as_bytes();
    let (mut i, mut depth) = ("#[cfg(test)]".len(), 0usize);
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'"' => {
                i += 1;
                while i < b.len() && b[i] != b'"' {
                    i += if b[i] == b'\\' { 2 } else { 1 };
                }
            }
            b'\'' if b.get(i + 2) == Some(&b'\'') => i += 2,
            b'\'' if b.get(i + 1) == Some(&b'\\') => {
                // the quote, the backslash and the escaped character, then up to the close
                i += 3;
                while i < b.len() && b[i] != b'\'' {
                    i += 1;
                }
            }
            b'{' => depth += 1,
            b'}' => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(i + 1);
                }
            }
            b';' if depth == 0 => return Some(i + 1),
            _ => {}
        }
        i += 1;
    }
    None
}

/// Lines (1-based) of `src` that call a print macro, comments skipped.
fn print_calls(src: &str) -> Vec<(usize, String)> {
    src.lines()
        .enumerate()
        .filter(|(_, l)| {
            let code = l.split("//").next().unwrap_or("");
            ["print!(", "println!("].iter().any(|m| {
                code.match_indices(m).any(|(at, _)| {
                    // `print!`, `println!`, `eprint!`, `eprintln!`, `std::println!`, not
                    // `sprint!` or a longer name
                    let before = code[..at].chars().next_back();
                    before.is_none_or(|c| !(c.is_alphanumeric() || c == '_') || c == 'e')
                })
            })
        })
        .map(|(i, l)| (i + 1, l.trim().to_string()))
        .collect()
}

#[test]
fn libraries_do_not_print_outside_the_cli_module() {
    let root = workspace_root();
    let sources = library_sources(&root);
    assert!(
        sources
            .iter()
            .any(|(r, _)| r == "crates/locoref-env/src/env/mod.rs")
            && sources
                .iter()
                .any(|(r, _)| r == "crates/locoref/src/plan/exec.rs"),
        "the library sources were not found under {}",
        root.display()
    );
    let mut found = Vec::new();
    for (rel, path) in &sources {
        let src = std::fs::read_to_string(path).unwrap();
        let calls = print_calls(&without_test_items(&src));
        match ALLOWED.iter().find(|(f, _, _)| f == rel) {
            Some((_, n, why)) => assert_eq!(
                calls.len(),
                *n,
                "{rel} may print only where it does today ({n} calls: {why}); found {calls:?}"
            ),
            None => found.extend(calls.into_iter().map(|(l, c)| format!("{rel}:{l}: {c}"))),
        }
    }
    assert!(
        found.is_empty(),
        "library code prints (report through a return value or an event instead; the CLI's \
         printing lives in crates/locoref/src/cli/):\n{}",
        found.join("\n")
    );
}

#[test]
fn the_print_scan_sees_print_calls_and_skips_test_items() {
    let src = "fn a() { eprintln!(\"x {}\", 1); }\n// println!(\"doc\")\nfn b() { let s = format!(\"{{\"); print!(\"{s}\"); }\n#[cfg(test)]\nmod tests {\n    fn c() { let _ = '{'; let _ = '\\u{7b}'; let _ = '\\''; println!(\"in a test\"); }\n}\nfn d() { std::println!(); }\n#[cfg(test)]\nuse std::io;\nfn e() { sprint!(); }\n";
    let calls: Vec<usize> = print_calls(&without_test_items(src))
        .into_iter()
        .map(|(l, _)| l)
        .collect();
    // lines of the stripped text: a, b, d (the test module and the test import are gone)
    assert_eq!(calls.len(), 3, "{calls:?}");
    let stripped = without_test_items(src);
    assert!(!stripped.contains("in a test") && stripped.contains("fn d()"));
    assert!(!stripped.contains("use std::io") && stripped.contains("fn e()"));
}
