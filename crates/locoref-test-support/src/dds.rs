//! The Go2 DDS tests' Python: an interpreter with `cyclonedds==0.10.2` (the robot's DDS
//! version, built against Debian's cyclonedds-dev), `mujoco` and `numpy`, which runs the
//! simulator stand-in `python/locoref/go2sim.py`. Without one the tests skip with a message
//! saying how to install it — unless `LOCOREF_REQUIRE_DDS=1` (CI), then they fail.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The stand-in's script.
pub fn go2sim_script() -> PathBuf {
    repo_root().join("python/locoref/go2sim.py")
}

fn usable(python: &Path) -> Result<(), String> {
    let out = Command::new(python)
        .args([
            "-c",
            "import importlib.metadata as m, sys\n\
             v = m.version('cyclonedds')\n\
             import cyclonedds.domain, mujoco, numpy\n\
             sys.exit(0 if v == '0.10.2' else 'cyclonedds is ' + v + ', not 0.10.2')",
        ])
        .output()
        .map_err(|e| format!("{}: {e}", python.display()))?;
    if out.status.success() {
        Ok(())
    } else {
        let err = String::from_utf8_lossy(&out.stderr);
        Err(format!(
            "{}: {}",
            python.display(),
            err.lines().last().unwrap_or("no usable cyclonedds")
        ))
    }
}

/// The interpreter to use: `$LOCOREF_DDS_PYTHON`, else `target/pyenv/bin/python`, else
/// `python3`. `None` means: skip `test` (a message is printed). Panics instead when
/// `LOCOREF_REQUIRE_DDS=1`.
pub fn dds_python(test: &str) -> Option<PathBuf> {
    let mut tried = Vec::new();
    let candidates: Vec<PathBuf> = match std::env::var_os("LOCOREF_DDS_PYTHON") {
        Some(p) => vec![PathBuf::from(p)],
        None => vec![
            repo_root().join("target/pyenv/bin/python"),
            PathBuf::from("python3"),
        ],
    };
    for p in candidates {
        match usable(&p) {
            Ok(()) => return Some(p),
            Err(e) => tried.push(e),
        }
    }
    let msg = format!(
        "{test}: no Python with cyclonedds 0.10.2, mujoco and numpy ({}); run \
         scripts/setup-dds.sh (as root: apt cyclonedds-dev, pip cyclonedds==0.10.2 into \
         target/pyenv) or set LOCOREF_DDS_PYTHON",
        tried.join("; ")
    );
    if std::env::var("LOCOREF_REQUIRE_DDS").as_deref() == Ok("1") {
        panic!("LOCOREF_REQUIRE_DDS=1 but {msg}");
    }
    eprintln!("SKIPPED {msg}");
    None
}
