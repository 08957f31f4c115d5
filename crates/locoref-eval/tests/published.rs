//! The published headline against the committed results: the README's Table IV row for the
//! proposed controller and its results page state what the plan's three-seed grid
//! (`reproduction/proposed-grid`) gives, so a re-evaluation that changes it cannot leave the
//! front door stale.

use locoref_eval::stats::full_survival_through;
use locoref_eval::{load_result_set, Direction};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

#[test]
fn the_readme_states_the_three_seed_grid_as_committed() {
    let set = load_result_set(&root().join("reproduction/proposed-grid")).unwrap();
    assert_eq!(set.instances.len(), 3, "three training seeds");
    let score = set.grid_score().unwrap();
    let mean_sd = score.format(2);
    let seeds: Vec<String> = set
        .grid_scores()
        .iter()
        .map(|g| format!("{g:.2}"))
        .collect();
    let c50 = |d| {
        set.c50(d)
            .unwrap()
            .expect("a c50 in every lateral direction")
    };
    let (left, right) = (c50(Direction::Left), c50(Direction::Right));
    assert!(!left.censored && !right.censored);
    let lateral = format!("{:.2} / {:.2}", left.value, right.value);

    let readme = read("README.md");
    let row = readme
        .lines()
        .find(|l| l.starts_with("| Proposed"))
        .expect("the README's proposed row");
    for needle in [
        format!("| {mean_sd} ({}) |", seeds.join(", ")),
        format!("| {lateral} |"),
        "| 77.29 ± 1.15 |".to_string(),
    ] {
        assert!(row.contains(&needle), "README row lacks '{needle}': {row}");
    }
    let page = read("docs/results/proposed/README.md");
    assert!(
        page.contains(&format!("**{mean_sd}**")),
        "docs/results/proposed lacks {mean_sd}"
    );
    for (inst, g) in set.instances.iter().zip(&seeds) {
        assert!(
            page.contains(&format!("| {g} |")),
            "{}: {g} not in its page",
            inst.instance
        );
    }

    // the goals, as the pages claim them: mean ≥ 80 %, SD ≤ 1.5 points, every seed
    // 100 % through 2.0 m/s, undisturbed 100 %
    assert!(score.mean >= 80.0 && score.sd.unwrap() <= 1.5, "{mean_sd}");
    for inst in &set.instances {
        let through = full_survival_through(inst).unwrap_or(0.0);
        assert!(
            through >= 2.0,
            "{} 100 % only through {through}",
            inst.instance
        );
    }
    assert_eq!(set.undisturbed_survival().unwrap().mean, 100.0);
}
