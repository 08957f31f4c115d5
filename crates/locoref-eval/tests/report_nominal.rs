//! `locoref report` puts the result sets' undisturbed trials (nominal.json) beside their
//! survival: the speed each controller tracks, from the committed estimated-state grids.

use std::path::Path;

#[test]
fn the_report_lists_each_sets_nominal_trials() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../reproduction");
    let paths = [
        root.join("proposed-s0-estimated-grid"),
        root.join("proposed-s0-estimated-ft-grid"),
    ];
    let (md, json) = locoref_eval::job::compare_results(&paths, None).unwrap();
    let section = md
        .split("## Undisturbed trials (nominal.json)")
        .nth(1)
        .expect("a nominal section");
    for name in ["proposed-s0-estimated ", "proposed-s0-estimated-ft "] {
        assert!(
            section.contains(&format!("| {name}|")),
            "{name} in {section}"
        );
    }
    let means = json["nominal"]
        .as_array()
        .expect("nominal means in the JSON");
    assert_eq!(means.len(), 2);
    for m in means {
        let v = m["forward_speed"].as_f64().unwrap();
        assert!((0.7..0.9).contains(&v), "{m}");
        assert_eq!(m["episodes"], 5);
    }
}
