//! Sharded grids: shares per cell, merging, and bit-identity with the unsharded run.

mod common;

use common::{small_grid, LogisticRunner, MIDPOINTS};
use locoref_eval::runner::{
    cache_path, extend_for_mean_curve, extend_for_mean_curve_shard, shard_path, SHARDS_DIR,
};
use locoref_eval::{
    run_grid, run_grid_shard, CellSpec, Direction, EvalError, ExtensionSpec, GridSpec,
    InstanceResults, Shard,
};
use locoref_test_support::scratch;
use std::path::Path;

/// Every `*.json` directly in `dir` (the merged cell caches), name → bytes.
fn cells(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// Runs the `count` shards in rounds (each round every shard once, in `order`) until a round
/// in which every shard reports nothing pending; returns the number of rounds.
fn run_rounds(
    runner: &LogisticRunner,
    grid: &GridSpec,
    dir: &Path,
    count: u32,
    order: &[u32],
) -> usize {
    for round in 1..=50 {
        let mut all_done = true;
        for &k in order {
            let sh = Shard::new(k, count).unwrap();
            match run_grid_shard(runner, grid, "seed0", 11, dir, 1, Some(sh), |_, _| {}) {
                Ok(_) => {}
                Err(EvalError::ShardPending { shard, cells, .. }) => {
                    assert_eq!(shard, sh.to_string());
                    assert!(!cells.is_empty());
                    all_done = false;
                }
                Err(e) => panic!("shard {sh}: {e}"),
            }
        }
        if all_done {
            return round;
        }
    }
    panic!("the shards did not finish in 50 rounds");
}

#[test]
fn shard_parses_and_rejects_bad_values() {
    let s: Shard = "1/4".parse().unwrap();
    assert_eq!((s.index, s.count), (1, 4));
    assert_eq!(s.to_string(), "1/4");
    assert!(s.owns(5) && !s.owns(4));
    assert_eq!(s.share(10), 3); // 1, 5, 9
    for bad in ["4/4", "0/0", "1", "a/2", "1/b", "-1/2"] {
        let e = bad.parse::<Shard>().unwrap_err().to_string();
        assert!(e.contains("shard"), "{bad}: {e}");
    }
}

#[test]
fn sharded_and_merged_grid_is_byte_identical_to_the_unsharded_run() {
    let grid = small_grid();
    // directions whose survival at 5 m/s is still high run the c50 extension (several steps)
    let mut mids = MIDPOINTS;
    mids[0] = 6.2;
    mids[3] = 5.6;
    let runner = LogisticRunner::new(mids);
    let single_dir = scratch!("shard-single");
    let single = run_grid(&runner, &grid, "seed0", 11, &single_dir, 2, |_, _| {}).unwrap();
    assert!(
        single.extension.len() >= 3,
        "the test needs a multi-step extension: {:?}",
        single.extension.len()
    );

    for (count, order) in [
        (3u32, vec![2u32, 0, 1]),
        (2, vec![0, 1]),
        (5, vec![4, 3, 2, 1, 0]),
    ] {
        let dir = scratch!(&format!("shard-{count}"));
        let r = LogisticRunner::new(mids);
        let rounds = run_rounds(&r, &grid, &dir, count, &order);
        assert!(rounds >= 2, "the extension needs rounds after the grid");
        // every episode ran exactly once across the shards
        assert_eq!(r.calls(), runner.calls(), "{count} shards");
        let merged = run_grid(&r, &grid, "seed0", 11, &dir, 2, |_, _| {}).unwrap();
        assert_eq!(r.calls(), runner.calls(), "the final run only loads");
        assert_eq!(merged, single, "{count} shards");
        assert_eq!(
            cells(&dir),
            cells(&single_dir),
            "{count} shards: cache bytes"
        );
        // the shares are kept beside the cells
        let shares = std::fs::read_dir(dir.join(SHARDS_DIR)).unwrap().count();
        assert_eq!(
            shares,
            count as usize * cells(&dir).len(),
            "one share per cell and shard"
        );
    }
}

#[test]
fn a_shard_resumes_and_an_unsharded_run_finishes_a_partly_sharded_grid() {
    let grid = small_grid();
    let runner = LogisticRunner::new(MIDPOINTS);
    let single = run_grid(
        &runner,
        &grid,
        "seed0",
        11,
        &scratch!("shard-resume-single"),
        1,
        |_, _| {},
    )
    .unwrap();
    let dir = scratch!("shard-resume");
    let r = LogisticRunner::new(MIDPOINTS);
    let sh = Shard::new(0, 2).unwrap();
    let e = run_grid_shard(&r, &grid, "seed0", 11, &dir, 1, Some(sh), |_, _| {}).unwrap_err();
    let EvalError::ShardPending { cells, .. } = &e else {
        panic!("{e}")
    };
    assert_eq!(
        cells.len(),
        31,
        "every grid cell and the undisturbed cell wait"
    );
    let first = r.calls();
    assert_eq!(first, 31 * 4, "shard 0 of 2 runs 4 of 8 episodes per cell");
    // rerunning the same shard does nothing new
    let _ = run_grid_shard(&r, &grid, "seed0", 11, &dir, 1, Some(sh), |_, _| {}).unwrap_err();
    assert_eq!(r.calls(), first);
    // a plain run over the cache completes the grid (it reruns the unmerged cells in full)
    let done = run_grid(&r, &grid, "seed0", 11, &dir, 2, |_, _| {}).unwrap();
    assert_eq!(done, single);
}

#[test]
fn fewer_episodes_than_shards_leaves_empty_shares_that_still_merge() {
    let grid = GridSpec {
        episodes_per_cell: 2,
        extension: None,
        ..small_grid()
    };
    let runner = LogisticRunner::new(MIDPOINTS);
    let single = run_grid(
        &runner,
        &grid,
        "seed0",
        11,
        &scratch!("shard-few-single"),
        1,
        |_, _| {},
    )
    .unwrap();
    let dir = scratch!("shard-few");
    let r = LogisticRunner::new(MIDPOINTS);
    assert_eq!(run_rounds(&r, &grid, &dir, 4, &[0, 1, 2, 3]), 2);
    assert_eq!(
        run_grid(&r, &grid, "seed0", 11, &dir, 1, |_, _| {}).unwrap(),
        single
    );
}

#[test]
fn a_bad_share_is_an_error_naming_its_file() {
    let grid = GridSpec {
        extension: None,
        ..small_grid()
    };
    let runner = LogisticRunner::new(MIDPOINTS);
    let dir = scratch!("shard-corrupt");
    let s0 = Shard::new(0, 2).unwrap();
    let _ = run_grid_shard(&runner, &grid, "seed0", 11, &dir, 1, Some(s0), |_, _| {}).unwrap_err();
    let cell = CellSpec::new(Direction::Left, 3.0);
    let p = shard_path(&dir, "seed0", &cell, s0);
    assert!(p.exists(), "{}", p.display());
    // a share whose episode list is not the shard's
    let text = std::fs::read_to_string(&p).unwrap();
    let bad = text.replacen("\"index\": 0", "\"index\": 1", 1);
    assert_ne!(bad, text);
    std::fs::write(&p, bad).unwrap();
    let s1 = Shard::new(1, 2).unwrap();
    let e = run_grid_shard(&runner, &grid, "seed0", 11, &dir, 1, Some(s1), |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains(&p.display().to_string()), "{e}");
    assert!(e.contains("owns"), "{e}");
    // a share of another base seed
    std::fs::write(&p, text.replace("\"base_seed\": 11", "\"base_seed\": 12")).unwrap();
    let e = run_grid(&runner, &grid, "seed0", 11, &dir, 1, |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("base_seed") && e.contains(&p.display().to_string()),
        "{e}"
    );
    // nothing was merged from it
    assert!(!cache_path(&dir, "seed0", &cell).exists());
}

#[test]
fn the_mean_curve_extension_shards_like_the_grid() {
    let grid = GridSpec {
        directions: vec![Direction::Backward, Direction::Left],
        magnitudes: vec![4.0, 5.0],
        episodes_per_cell: 60,
        include_undisturbed: false,
        extension: Some(ExtensionSpec {
            step: 0.5,
            max: 9.0,
        }),
    };
    let (mut a_mid, mut b_mid) = (MIDPOINTS, MIDPOINTS);
    a_mid[1] = 5.3;
    b_mid[1] = 7.3;
    a_mid[2] = 5.6;
    b_mid[2] = 6.6;
    let single = {
        let dir = scratch!("shard-mean-single");
        let (ra, rb) = (LogisticRunner::new(a_mid), LogisticRunner::new(b_mid));
        let mut v = vec![
            run_grid(&ra, &grid, "seed0", 11, &dir, 1, |_, _| {}).unwrap(),
            run_grid(&rb, &grid, "seed1", 11, &dir, 1, |_, _| {}).unwrap(),
        ];
        assert!(extend_for_mean_curve(&[&ra, &rb], &mut v, &grid, &dir, 1).unwrap() >= 2);
        v
    };
    let dir = scratch!("shard-mean");
    let (ra, rb) = (LogisticRunner::new(a_mid), LogisticRunner::new(b_mid));
    let mut rounds = 0;
    let sharded: Vec<InstanceResults> = loop {
        rounds += 1;
        assert!(rounds < 40);
        let mut complete = true;
        let mut last = None;
        for k in 0..3 {
            let sh = Some(Shard::new(k, 3).unwrap());
            let a = run_grid_shard(&ra, &grid, "seed0", 11, &dir, 1, sh, |_, _| {});
            let b = run_grid_shard(&rb, &grid, "seed1", 11, &dir, 1, sh, |_, _| {});
            match (a, b) {
                (Ok(a), Ok(b)) => {
                    let mut v = vec![a, b];
                    match extend_for_mean_curve_shard(&[&ra, &rb], &mut v, &grid, &dir, 1, sh) {
                        Ok(_) => last = Some(v),
                        Err(EvalError::ShardPending { .. }) => complete = false,
                        Err(e) => panic!("{e}"),
                    }
                }
                _ => complete = false,
            }
        }
        if complete {
            break last.unwrap();
        }
    };
    assert_eq!(sharded, single);
}
