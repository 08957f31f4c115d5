mod common;

use common::{small_grid, LogisticRunner, PanicAfter, MIDPOINTS};
use locoref_eval::runner::cache_path;
use locoref_eval::{
    episode_seed, grid_score, run_grid, CellSpec, Direction, EvalError, GridSpec, InstanceResults,
};
use locoref_test_support::scratch;
use std::sync::atomic::AtomicUsize;
use std::sync::Mutex;

fn run(
    runner: &LogisticRunner,
    grid: &GridSpec,
    dir: &std::path::Path,
    threads: usize,
) -> InstanceResults {
    run_grid(runner, grid, "seed0", 11, dir, threads, |_, _| {}).unwrap()
}

fn cache_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    v.sort();
    v
}

#[test]
fn runs_every_cell_and_records_seeds() {
    let grid = small_grid();
    let dir = scratch!("runs_every_cell");
    let runner = LogisticRunner::new(MIDPOINTS);
    let progress = Mutex::new(Vec::new());
    let res = run_grid(&runner, &grid, "seed0", 11, &dir, 2, |d, t| {
        progress.lock().unwrap().push((d, t))
    })
    .unwrap();
    assert_eq!(res.cells.len(), 30);
    for (c, spec) in res.cells.iter().zip(grid.grid_cells()) {
        assert!(c.cell().same_cell(&spec));
        assert_eq!(c.episodes, 8);
        for o in &c.outcomes {
            assert_eq!(o.seed, episode_seed(11, "seed0", o.index));
            assert_eq!(o.survived, o.fall_reason.is_none());
        }
    }
    let u = res.undisturbed.as_ref().unwrap();
    assert_eq!(u.survived, 8);
    // Only backward (midpoint 5.6) is ≥ 50 % at 5.0; it extends from 5.5 until the first drop.
    assert!(res
        .extension
        .iter()
        .all(|c| c.direction == Some(Direction::Backward)));
    assert!(!res.extension.is_empty());
    let ext_runs = res.extension.len();
    let calls = 31 * 8 + ext_runs * 8;
    assert_eq!(runner.calls(), calls);
    assert_eq!(cache_files(&dir).len(), 31 + ext_runs);
    let p = progress.into_inner().unwrap();
    assert_eq!(p.len(), 31 + ext_runs);
    assert_eq!(*p.last().unwrap(), (31 + ext_runs, 31 + ext_runs));
    assert!(p.windows(2).all(|w| w[1].0 == w[0].0 + 1));
}

#[test]
fn extension_runs_until_first_crossing_and_is_not_scored() {
    let grid = small_grid();
    let dir = scratch!("extension_crossing");
    let runner = LogisticRunner::new(MIDPOINTS);
    let res = run(&runner, &grid, &dir, 2);
    let ext = res.extension_curve(Direction::Backward);
    // All but the last extension point are ≥ 50 %; the last is < 50 % or at the extension max.
    let (last, rest) = ext.split_last().unwrap();
    assert!(rest.iter().all(|p| p.1 >= 50.0), "{ext:?}");
    assert!(last.1 < 50.0 || (last.0 - 7.0).abs() < 1e-9, "{ext:?}");
    assert!((ext[0].0 - 5.5).abs() < 1e-9);
    let manual = res.cells.iter().map(|c| c.survival_pct).sum::<f64>() / 30.0;
    assert!((grid_score(&res) - manual).abs() < 1e-12);
}

#[test]
fn extension_stops_at_its_maximum_when_survival_stays_high() {
    let grid = small_grid();
    let dir = scratch!("extension_max");
    // Everything survives: every direction extends 5.5, 6.0, 6.5, 7.0 and stops at max.
    let runner = LogisticRunner::new([100.0; 6]);
    let res = run(&runner, &grid, &dir, 2);
    assert_eq!(res.extension.len(), 6 * 4);
    for d in Direction::ALL {
        let mags: Vec<f64> = res.extension_curve(d).iter().map(|p| p.0).collect();
        assert_eq!(mags, vec![5.5, 6.0, 6.5, 7.0]);
    }
    // Without an extension spec nothing beyond the grid runs.
    let grid = GridSpec {
        extension: None,
        ..small_grid()
    };
    let res = run(&runner, &grid, &scratch!("extension_none"), 2);
    assert!(res.extension.is_empty());
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let grid = small_grid();
    let runner = LogisticRunner::new(MIDPOINTS);
    let one = run(&runner, &grid, &scratch!("threads_1"), 1);
    let two = run(&runner, &grid, &scratch!("threads_2"), 2);
    let five = run(&runner, &grid, &scratch!("threads_5"), 5);
    common::assert_same(&one, &two);
    common::assert_same(&one, &five);
}

#[test]
fn resume_after_runner_panic_gives_identical_results() {
    let grid = small_grid();
    let runner = LogisticRunner::new(MIDPOINTS);
    let reference = run(&runner, &grid, &scratch!("panic_reference"), 2);

    let dir = scratch!("panic_resume");
    let inner = LogisticRunner::new(MIDPOINTS);
    let panicking = PanicAfter {
        inner: &inner,
        limit: 100,
        count: AtomicUsize::new(0),
    };
    let err = run_grid(&panicking, &grid, "seed0", 11, &dir, 2, |_, _| {}).unwrap_err();
    match &err {
        EvalError::RunnerPanicked {
            instance, message, ..
        } => {
            assert_eq!(instance, "seed0");
            assert_eq!(message, "simulated interruption");
        }
        other => panic!("expected RunnerPanicked, got {other:?}"),
    }
    let cached = cache_files(&dir).len();
    assert!((1..=100 / 8).contains(&cached), "cached {cached}");
    // No temporary files are left behind as results.
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .ends_with(".tmp")));

    let resumed_runner = LogisticRunner::new(MIDPOINTS);
    let resumed = run(&resumed_runner, &grid, &dir, 2);
    common::assert_same(&resumed, &reference);
    // Cached cells were loaded, not re-run.
    assert_eq!(resumed_runner.calls(), runner.calls() - cached * 8);
}

#[test]
fn resume_after_deleting_cache_files_reruns_only_those_cells() {
    let grid = small_grid();
    let dir = scratch!("delete_resume");
    let runner = LogisticRunner::new(MIDPOINTS);
    let full = run(&runner, &grid, &dir, 2);
    let files = cache_files(&dir);
    for c in [
        CellSpec::new(Direction::Left, 3.0),
        CellSpec::new(Direction::Down, 1.0),
        CellSpec::undisturbed(),
    ] {
        let p = cache_path(&dir, "seed0", &c);
        assert!(files.contains(&p), "{}", p.display());
        std::fs::remove_file(p).unwrap();
    }
    let again = LogisticRunner::new(MIDPOINTS);
    common::assert_same(&run(&again, &grid, &dir, 1), &full);
    assert_eq!(again.calls(), 3 * 8);
    // A fully cached run simulates nothing.
    let idle = LogisticRunner::new(MIDPOINTS);
    common::assert_same(&run(&idle, &grid, &dir, 2), &full);
    assert_eq!(idle.calls(), 0);
}

#[test]
fn corrupt_cache_file_is_an_error_naming_it() {
    let grid = small_grid();
    let dir = scratch!("corrupt_cache");
    let runner = LogisticRunner::new(MIDPOINTS);
    run(&runner, &grid, &dir, 2);
    let p = cache_path(&dir, "seed0", &CellSpec::new(Direction::Up, 2.0));
    std::fs::write(&p, "{ \"format\": \"locoref-eval-cell-v1\", trunc").unwrap();
    let again = LogisticRunner::new(MIDPOINTS);
    let err = run_grid(&again, &grid, "seed0", 11, &dir, 2, |_, _| {}).unwrap_err();
    assert!(matches!(err, EvalError::CorruptCache { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains(&p.display().to_string()), "{msg}");
    // The file was not silently replaced.
    assert!(std::fs::read_to_string(&p).unwrap().ends_with("trunc"));

    // A cache whose survival count disagrees with its episodes is corrupt too.
    let dir2 = scratch!("corrupt_cache_2");
    run(&runner, &grid, &dir2, 2);
    let p2 = cache_path(&dir2, "seed0", &CellSpec::new(Direction::Left, 1.0));
    let text = std::fs::read_to_string(&p2).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let s = v["cell"]["survived"].as_u64().unwrap();
    v["cell"]["survived"] = serde_json::json!(s ^ 1);
    std::fs::write(&p2, serde_json::to_string(&v).unwrap()).unwrap();
    let err = run_grid(&again, &grid, "seed0", 11, &dir2, 2, |_, _| {}).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains(&p2.display().to_string()) && msg.contains("cell.survived"),
        "{msg}"
    );
}

#[test]
fn cache_from_another_run_is_rejected_naming_the_field() {
    let grid = small_grid();
    let dir = scratch!("foreign_cache");
    let runner = LogisticRunner::new(MIDPOINTS);
    run(&runner, &grid, &dir, 2);
    // Same instance id, different base seed.
    let err = run_grid(&runner, &grid, "seed0", 12, &dir, 2, |_, _| {}).unwrap_err();
    match &err {
        EvalError::CacheMismatch { field, .. } => assert_eq!(field, "base_seed"),
        other => panic!("expected CacheMismatch, got {other:?}"),
    }
    // Different episode count.
    let g2 = GridSpec {
        episodes_per_cell: 9,
        ..small_grid()
    };
    match run_grid(&runner, &g2, "seed0", 11, &dir, 2, |_, _| {}).unwrap_err() {
        EvalError::CacheMismatch { field, .. } => assert_eq!(field, "episodes_per_cell"),
        other => panic!("expected CacheMismatch, got {other:?}"),
    }
    // Another instance in the same folder has its own files and runs fine.
    let other = run_grid(&runner, &grid, "seed1", 11, &dir, 2, |_, _| {}).unwrap();
    assert_eq!(other.instance, "seed1");
}

#[test]
fn invalid_arguments_are_rejected() {
    let runner = LogisticRunner::new(MIDPOINTS);
    let dir = scratch!("invalid_args");
    let err = run_grid(&runner, &small_grid(), "seed0", 0, &dir, 0, |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("threads"), "{err}");
    let mut g = small_grid();
    g.magnitudes.clear();
    let err = run_grid(&runner, &g, "seed0", 0, &dir, 1, |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("magnitudes"), "{err}");
    assert_eq!(runner.calls(), 0);
}

#[test]
fn the_mean_curve_of_several_instances_extends_until_the_mean_crosses() {
    use locoref_eval::runner::extend_for_mean_curve;
    use locoref_eval::stats::ResultSet;
    use locoref_eval::ExtensionSpec;
    let grid = GridSpec {
        directions: vec![Direction::Backward],
        magnitudes: vec![4.0, 5.0],
        episodes_per_cell: 400,
        include_undisturbed: false,
        extension: Some(ExtensionSpec {
            step: 0.5,
            max: 9.0,
        }),
    };
    // seed A crosses 50 % near 5.3 m/s, seed B near 7.3: their mean crosses near 6.3
    let mut a_mid = MIDPOINTS;
    a_mid[1] = 5.3;
    let mut b_mid = MIDPOINTS;
    b_mid[1] = 7.3;
    let (ra, rb) = (LogisticRunner::new(a_mid), LogisticRunner::new(b_mid));
    let dir = scratch!("mean-curve-extension");
    let a = run_grid(&ra, &grid, "seed0", 11, &dir, 1, |_, _| {}).unwrap();
    let b = run_grid(&rb, &grid, "seed1", 11, &dir, 1, |_, _| {}).unwrap();
    // each instance's own rule stops at its own crossing: A at 5.5
    assert_eq!(a.extension.len(), 1, "{:?}", a.extension);
    let before = ResultSet::new("policy", vec![a.clone(), b.clone()]);
    let cut = before.mean_curve(Direction::Backward, true).unwrap();
    assert_eq!(
        cut.last().unwrap().magnitude,
        5.5,
        "the mean curve ended where A stopped"
    );
    assert!(cut.last().unwrap().survival.mean >= 50.0);
    let mut insts = vec![a, b];
    let added = extend_for_mean_curve(&[&ra, &rb], &mut insts, &grid, &dir, 1).unwrap();
    assert!(added >= 1, "A must be run past its own crossing");
    let set = ResultSet::new("policy", insts.clone());
    let curve = set.mean_curve(Direction::Backward, true).unwrap();
    let last = curve.last().unwrap();
    assert!(
        last.survival.mean < 50.0,
        "the curve reaches the mean's own crossing: {curve:?}"
    );
    let c50 = set.c50(Direction::Backward).unwrap().unwrap();
    assert!(!c50.censored, "{c50:?}");
    assert!((5.8..6.8).contains(&c50.value), "{c50:?}");
    // the extra cells are ordinary cached extension cells: rerunning adds nothing
    let again = extend_for_mean_curve(&[&ra, &rb], &mut insts, &grid, &dir, 1).unwrap();
    assert_eq!(again, 0);
    // a single instance is left to its own rule
    let mut one = vec![insts[0].clone()];
    assert_eq!(
        extend_for_mean_curve(&[&ra], &mut one, &grid, &dir, 1).unwrap(),
        0
    );
}
