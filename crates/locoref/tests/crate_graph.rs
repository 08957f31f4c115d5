//! The workspace's crate graph follows the paper's data flow with no upward imports, and the
//! Python extension links neither clap nor indicatif (the command line stays in the binary).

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
