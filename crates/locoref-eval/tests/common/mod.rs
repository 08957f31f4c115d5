//! Shared test helpers: fake episode runners, synthetic results (scratch folders:
//! `locoref_test_support::scratch!`).
#![allow(dead_code)]

use locoref_eval::grid::splitmix64;
use locoref_eval::{
    episode_seed, CellResult, CellSpec, Direction, EpisodeOutcome, EpisodeRecord, EpisodeRunner,
    GridSpec, InstanceResults,
};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Uniform [0, 1) from a seed.
pub fn unit(seed: u64) -> f64 {
    (splitmix64(seed) >> 11) as f64 / (1u64 << 53) as f64
}

/// Survival probability is logistic in magnitude: p = 1 / (1 + exp((m − c_d) / w)).
pub struct LogisticRunner {
    /// Per-direction midpoints c_d, indexed by `Direction::index`.
    pub midpoints: [f64; 6],
    /// Logistic width.
    pub width: f64,
    /// Counts calls.
    pub calls: AtomicUsize,
}

impl LogisticRunner {
    pub fn new(midpoints: [f64; 6]) -> Self {
        LogisticRunner {
            midpoints,
            width: 0.4,
            calls: AtomicUsize::new(0),
        }
    }

    pub fn calls(&self) -> usize {
        self.calls.load(Ordering::SeqCst)
    }
}

impl EpisodeRunner for LogisticRunner {
    fn run(&self, cell: &CellSpec, episode_seed: u64) -> EpisodeOutcome {
        self.calls.fetch_add(1, Ordering::SeqCst);
        let p = match cell.direction {
            None => 1.0,
            Some(d) => {
                1.0 / (1.0 + ((cell.magnitude - self.midpoints[d.index()]) / self.width).exp())
            }
        };
        let u = unit(episode_seed);
        if u < p {
            EpisodeOutcome {
                survived: true,
                fall_reason: None,
                fall_time: None,
                recovery: None,
            }
        } else {
            EpisodeOutcome {
                survived: false,
                fall_reason: Some(if u > 0.5 { "roll" } else { "base_contact" }.to_string()),
                fall_time: Some(3.0 + 2.0 * unit(episode_seed ^ 1)),
                recovery: None,
            }
        }
    }
}

/// Delegates to an inner runner, panicking once `limit` episodes have run.
pub struct PanicAfter<'a> {
    pub inner: &'a LogisticRunner,
    pub limit: usize,
    pub count: AtomicUsize,
}

impl EpisodeRunner for PanicAfter<'_> {
    fn run(&self, cell: &CellSpec, episode_seed: u64) -> EpisodeOutcome {
        if self.count.fetch_add(1, Ordering::SeqCst) >= self.limit {
            panic!("simulated interruption");
        }
        self.inner.run(cell, episode_seed)
    }
}

/// Midpoints used by most tests: backward survives past the grid, the others cross inside it.
pub const MIDPOINTS: [f64; 6] = [3.0, 5.6, 2.4, 2.2, 3.3, 1.6];

/// A cell whose first `survived` of `episodes` episodes survive.
pub fn synthetic_cell(instance: &str, cell: CellSpec, episodes: u32, survived: u32) -> CellResult {
    let records = (0..episodes)
        .map(|i| EpisodeRecord {
            index: i,
            seed: episode_seed(0, instance, i),
            survived: i < survived,
            fall_reason: (i >= survived).then(|| "roll".to_string()),
            fall_time: (i >= survived).then_some(2.5),
            recovery: None,
        })
        .collect();
    CellResult::from_records(&cell, records)
}

/// An instance on `grid` whose survival count per grid cell is `f(direction, magnitude index)`.
pub fn synthetic_instance(
    name: &str,
    grid: &GridSpec,
    f: impl Fn(Direction, usize) -> u32,
    undisturbed: u32,
    extension: &[(Direction, f64, u32)],
) -> InstanceResults {
    let n = grid.episodes_per_cell;
    let cells = grid
        .directions
        .iter()
        .flat_map(|&d| {
            grid.magnitudes
                .iter()
                .enumerate()
                .map(move |(j, &m)| (d, j, m))
        })
        .map(|(d, j, m)| synthetic_cell(name, CellSpec::new(d, m), n, f(d, j)))
        .collect();
    InstanceResults {
        instance: name.to_string(),
        base_seed: 0,
        grid: grid.clone(),
        undisturbed: grid
            .include_undisturbed
            .then(|| synthetic_cell(name, CellSpec::undisturbed(), n, undisturbed)),
        cells,
        extension: extension
            .iter()
            .map(|&(d, m, s)| synthetic_cell(name, CellSpec::new(d, m), n, s))
            .collect(),
    }
}

/// The paper grid with 10 episodes per cell (survival counts map to 10 % steps).
pub fn grid10() -> GridSpec {
    GridSpec {
        episodes_per_cell: 10,
        ..GridSpec::paper()
    }
}

/// Small grid for runner tests: 6 directions × {1, 2, 3, 4, 5} × 8 episodes, extension to 7 by 0.5.
pub fn small_grid() -> GridSpec {
    GridSpec {
        directions: Direction::ALL.to_vec(),
        magnitudes: vec![1.0, 2.0, 3.0, 4.0, 5.0],
        episodes_per_cell: 8,
        include_undisturbed: true,
        extension: Some(locoref_eval::ExtensionSpec {
            step: 0.5,
            max: 7.0,
        }),
    }
}

/// Asserts two instance results are identical, reporting the first differing cell compactly.
pub fn assert_same(a: &InstanceResults, b: &InstanceResults) {
    if a == b {
        return;
    }
    let all = |r: &InstanceResults| -> Vec<CellResult> {
        r.cells
            .iter()
            .chain(r.undisturbed.iter())
            .chain(r.extension.iter())
            .cloned()
            .collect()
    };
    let (ca, cb) = (all(a), all(b));
    for (x, y) in ca.iter().zip(&cb) {
        if x != y {
            for (ox, oy) in x.outcomes.iter().zip(&y.outcomes) {
                assert_eq!(ox, oy, "cell {} differs", x.cell().label());
            }
            panic!(
                "cell {} differs: {} vs {} survived",
                x.cell().label(),
                x.survived,
                y.survived
            );
        }
    }
    assert_eq!(ca.len(), cb.len(), "different cell counts");
    assert_eq!(a.instance, b.instance);
    assert_eq!(a.base_seed, b.base_seed);
    assert_eq!(a.grid, b.grid);
    panic!("instance results differ");
}
