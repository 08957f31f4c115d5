//! The committed reproduction's finished and partial jobs stay valid under this build: the
//! fingerprint of every `reproduction/<job>/job.json` equals the one this build computes from
//! configs/reproduce-paper.toml, so the plan continues them instead of refusing them (or
//! silently redoing them).

use std::path::Path;

#[test]
fn every_recorded_job_of_the_reproduction_keeps_its_fingerprint() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    // plan paths (configs/...) are relative to the repository root, as `locoref reproduce` runs
    std::env::set_current_dir(&root).unwrap();
    let rows = locoref::plan::recorded_fingerprints(
        Path::new("configs/reproduce-paper.toml"),
        Path::new("reproduction"),
    )
    .unwrap();
    assert!(
        rows.iter().any(|(name, _, _)| name == "proposed-s0"),
        "no recorded job found: {rows:?}"
    );
    for (name, recorded, now) in &rows {
        let now = now
            .as_deref()
            .unwrap_or_else(|| panic!("job `{name}` has a job.json but its inputs are missing"));
        assert_eq!(recorded, now, "job `{name}`: fingerprint changed");
    }
}
