//! `--merge`: importing the cells and shard shares of other eval folders into this cache.

use super::*;

/// Copies the cell caches and shard shares of `instances` from another eval folder (or cache
/// folder) `from` into `cache`, refusing a folder made by another controller or configuration
/// and a cell that differs from the one already here. Returns the number of files copied.
pub(super) fn import_cache(
    from: &Path,
    cache: &Path,
    instances: &[BuiltRunner],
) -> Result<usize, EvalError> {
    let src = if from.join("cache").is_dir() {
        from.join("cache")
    } else {
        from.to_path_buf()
    };
    if !src.is_dir() {
        return Err(EvalError::setting(
            "merge",
            format!("{}: not an eval folder or cache folder", from.display()),
        ));
    }
    if std::fs::canonicalize(&src).ok() == std::fs::canonicalize(cache).ok() {
        return Ok(0);
    }
    let mut copied = 0;
    let mut matched = false;
    for b in instances {
        let fp = fingerprint_path(&src, &b.instance);
        match std::fs::read_to_string(&fp) {
            Ok(old) if old.trim() != b.fingerprint => {
                return Err(EvalError::setting(
                "merge",
                format!(
                    "{}: instance `{}` was run with another controller or configuration ({}; here {})",
                    from.display(),
                    b.instance,
                    old.trim(),
                    b.fingerprint
                )))
            }
            Ok(_) => matched = true,
            Err(_) => continue,
        }
        let cell_prefix = crate::runner::cache_path(
            Path::new(""),
            &b.instance,
            &crate::CellSpec {
                direction: None,
                magnitude: 0.0,
            },
        )
        .to_string_lossy()
        .trim_end_matches("undisturbed.json")
        .to_string();
        for sub in [None, Some(crate::runner::SHARDS_DIR)] {
            let (sdir, ddir) = match sub {
                None => (src.clone(), cache.to_path_buf()),
                Some(d) => (src.join(d), cache.join(d)),
            };
            copied += import_files(from, &sdir, &ddir, &cell_prefix)?;
        }
    }
    if !matched {
        return Err(EvalError::setting(
            "merge",
            format!(
                "{}: holds no cells of instance(s) {}",
                from.display(),
                instances
                    .iter()
                    .map(|b| format!("`{}`", b.instance))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    Ok(copied)
}

/// Copies the `prefix*.json` files of `sdir` that `ddir` lacks; a file present in both must
/// be identical. Returns the number copied.
pub(super) fn import_files(
    from: &Path,
    sdir: &Path,
    ddir: &Path,
    prefix: &str,
) -> Result<usize, EvalError> {
    let Ok(rd) = std::fs::read_dir(sdir) else {
        return Ok(0);
    };
    let mut names: Vec<String> = rd
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(prefix) && n.ends_with(".json"))
        .collect();
    names.sort();
    io::create_dir_all(ddir)?;
    let mut copied = 0;
    for n in names {
        let bytes = std::fs::read(sdir.join(&n))
            .map_err(|e| format!("cannot read {}: {e}", sdir.join(&n).display()))?;
        let dst = ddir.join(&n);
        match std::fs::read(&dst) {
            Ok(here) if here == bytes => {}
            Ok(_) => {
                return Err(EvalError::setting(
                    "merge",
                    format!(
                        "{}: {} differs from {} (the same cell and seeds gave different episodes: \
                     were they run with different locoref builds?)",
                        from.display(),
                        sdir.join(&n).display(),
                        dst.display()
                    ),
                ))
            }
            Err(_) => {
                io::atomic_write(&dst, &bytes)?;
                copied += 1;
            }
        }
    }
    Ok(copied)
}
