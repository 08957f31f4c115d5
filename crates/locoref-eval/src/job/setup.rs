//! What an eval folder records about its instances: the cell cache's controller
//! fingerprints and `eval-setup.json`.

use super::*;

/// File name of an instance's fingerprint in the cell cache: `<instance>.controller.txt`
/// (instance sanitised to `[A-Za-z0-9_-]`).
pub fn fingerprint_path(cache: &Path, instance: &str) -> PathBuf {
    let safe = locoref_io::sanitize_name(instance, &['-', '_']);
    cache.join(format!("{safe}.controller.txt"))
}

/// Refuses a cell cache written for another controller or configuration; records this one.
pub(super) fn check_fingerprint(
    cache: &Path,
    instance: &str,
    fingerprint: &str,
) -> Result<(), EvalError> {
    io::create_dir_all(cache)?;
    let path = fingerprint_path(cache, instance);
    match io::read_text(&path, "fingerprint file", locoref_io::MAX_TEXT_FILE_BYTES) {
        Ok(old) if old.trim() != fingerprint => Err(EvalError::from(format!(
            "{} holds cells of another controller or configuration ({}; now {fingerprint}): \
             choose another --out or delete that cache",
            cache.display(),
            old.trim()
        ))),
        Ok(_) => Ok(()),
        Err(_) => io::atomic_write(&path, format!("{fingerprint}\n").as_bytes()),
    }
}

/// File of a results folder that records how each instance was run (controller and the full
/// configuration), so `locoref replay --from-eval` can rerun any of its episodes.
pub const SETUP_FILE: &str = "eval-setup.json";

/// How one instance of a result set was run.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct InstanceSetup {
    /// Instance name.
    pub instance: String,
    /// The controller: backbone, mpc or policy:PATH (absolute where it could be resolved).
    pub controller: String,
    /// The cache fingerprint of controller and configuration.
    pub fingerprint: String,
    /// The configuration the runner was built with (before its evaluation variant).
    pub config: LocorefConfig,
}

/// The contents of [`SETUP_FILE`].
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct EvalSetup {
    /// Format tag, "locoref-eval-setup-v1".
    pub format: String,
    /// One entry per instance.
    pub instances: Vec<InstanceSetup>,
}

/// Reads `dir`'s [`SETUP_FILE`]; `None` when the folder has none (results of an older locoref).
pub fn read_setup(dir: &Path) -> Result<Option<EvalSetup>, EvalError> {
    let path = dir.join(SETUP_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let text = io::read_text(&path, "eval setup", locoref_io::MAX_JSON_FILE_BYTES)?;
    serde_json::from_str(&text).map(Some).map_err(|e| {
        EvalError::from(format!(
            "{} is not a locoref eval setup: {e}",
            path.display()
        ))
    })
}
