//! The workspace's crate graph follows the paper's data flow with no upward imports, and the
//! Python extension links neither clap nor indicatif (the command line stays in the binary);
//! inside each crate no two files import each other, directly or around a loop.

use std::process::Command;

/// Workspace crates, lowest layer first.
const LAYERS: [&str; 11] = [
    "locoref-io",
    "locoref-qp",
    "locoref-control",
    "locoref-model",
    "locoref-env",
    "locoref-rl",
    "locoref-deploy",
    "locoref-go2",
    "locoref-eval",
    "locoref",
    "locoref-py",
];

/// `cargo tree -p PKG -e normal` lines (package names only), at `depth` (None: all).
fn tree(pkg: &str, depth: Option<u32>) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .args([
            "tree", "--locked", "-p", pkg, "-e", "normal", "--prefix", "none",
        ]);
    if let Some(d) = depth {
        cmd.args(["--depth", &d.to_string()]);
    }
    let out = cmd.output().expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {pkg}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn no_crate_imports_one_above_it_and_python_links_no_cli_crates() {
    for (rank, pkg) in LAYERS.iter().enumerate() {
        let direct = tree(pkg, Some(1));
        for dep in direct.iter().skip(1) {
            if let Some(r) = LAYERS.iter().position(|l| l == dep) {
                assert!(
                    r < rank,
                    "{pkg} depends on {dep}, a crate at or above its layer"
                );
            }
        }
    }
    let py = tree("locoref-py", None);
    assert!(
        py.iter().any(|p| p == "locoref"),
        "locoref-py uses the locoref library"
    );
    for cli in ["clap", "indicatif"] {
        assert!(
            !py.iter().any(|p| p == cli),
            "the Python extension links {cli}"
        );
    }
    let bin = tree("locoref", None);
    assert!(
        bin.iter().any(|p| p == "clap"),
        "the binary's crate has clap"
    );
}

/// A crate's source files by module path (`lib.rs` is `[]`, `a.rs` and `a/mod.rs` are `[a]`).
fn modules(src: &std::path::Path) -> Vec<(Vec<String>, String)> {
    let mut out = Vec::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            if p.extension().is_none_or(|x| x != "rs") {
                continue;
            }
            let rel = p.strip_prefix(src).unwrap();
            let mut path: Vec<String> = rel
                .with_extension("")
                .iter()
                .map(|c| c.to_string_lossy().to_string())
                .collect();
            if matches!(
                path.last().map(String::as_str),
                Some("mod" | "lib" | "main")
            ) {
                path.pop();
            }
            if rel == std::path::Path::new("main.rs") {
                continue; // the binary is its own crate
            }
            out.push((path, std::fs::read_to_string(&p).unwrap()));
        }
    }
    out
}

/// The modules a file's code names (`crate::a::b`, `super::c`, `self::d`), resolved to the
/// longest known module path; comments (doc links) and test modules are left out.
fn references(me: &[String], text: &str, known: &[Vec<String>]) -> Vec<Vec<String>> {
    let code: String = text
        .split("#[cfg(test)]")
        .next()
        .unwrap_or("")
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let code = code.as_str();
    let mut out = Vec::new();
    let bytes = code.as_bytes();
    for (start, kw) in [("crate::", 0usize), ("super::", 1), ("self::", 2)]
        .iter()
        .flat_map(|(k, t)| code.match_indices(k).map(move |(i, _)| (i, (*k, *t))))
        .map(|(i, (k, t))| (i + k.len(), t))
    {
        // skip `$crate::`, `locoref_x::crate` and paths inside longer identifiers
        let before = code[..start].trim_end_matches(kw_text(kw));
        if before
            .chars()
            .last()
            .is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$')
        {
            continue;
        }
        let mut base: Vec<String> = match kw {
            0 => Vec::new(),
            1 => me[..me.len().saturating_sub(1)].to_vec(),
            _ => me.to_vec(),
        };
        let mut i = start;
        loop {
            let j = i + bytes[i..]
                .iter()
                .take_while(|b| b.is_ascii_alphanumeric() || **b == b'_')
                .count();
            if j == i {
                break;
            }
            base.push(code[i..j].to_string());
            if !code[j..].starts_with("::") {
                break;
            }
            i = j + 2;
        }
        while !base.is_empty() && !known.contains(&base) {
            base.pop();
        }
        out.push(base);
    }
    out
}

fn kw_text(kw: usize) -> &'static str {
    ["crate::", "super::", "self::"][kw]
}

/// No two files of a crate import each other, directly or around a loop (a module's use of
/// its own ancestors — `super::*` in a child, `crate::Item` re-exported at the root — is how
/// Rust nests modules and is not counted).
#[test]
fn no_import_circle_between_the_files_of_a_crate() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let mut crates: Vec<std::path::PathBuf> = std::fs::read_dir(root.join("crates"))
        .unwrap()
        .map(|e| e.unwrap().path().join("src"))
        .filter(|p| p.is_dir())
        .collect();
    crates.push(root.join("python/src"));
    let mut circles = Vec::new();
    for src in crates {
        let mods = modules(&src);
        let known: Vec<Vec<String>> = mods.iter().map(|(p, _)| p.clone()).collect();
        let n = known.len();
        let mut edges = vec![Vec::new(); n];
        for (a, (me, text)) in mods.iter().enumerate() {
            for target in references(me, text, &known) {
                let is_ancestor = me.starts_with(&target);
                if let Some(b) = known.iter().position(|k| *k == target) {
                    if b != a && !is_ancestor && !edges[a].contains(&b) {
                        edges[a].push(b);
                    }
                }
            }
        }
        // a circle: a path from b back to a for some edge a → b
        for a in 0..n {
            for &b in &edges[a] {
                let mut seen = vec![false; n];
                let mut stack = vec![(b, vec![a, b])];
                while let Some((v, path)) = stack.pop() {
                    if v == a {
                        let names: Vec<String> =
                            path.iter().map(|&k| mods[k].0.join("::")).collect();
                        circles.push(format!("{}: {}", src.display(), names.join(" → ")));
                        break;
                    }
                    if std::mem::replace(&mut seen[v], true) {
                        continue;
                    }
                    for &w in &edges[v] {
                        let mut p = path.clone();
                        if w != a {
                            p.push(w);
                        } else {
                            p.push(a);
                        }
                        stack.push((w, p));
                    }
                }
            }
        }
    }
    assert!(
        circles.is_empty(),
        "import circles between files:\n{}",
        circles.join("\n")
    );
}
