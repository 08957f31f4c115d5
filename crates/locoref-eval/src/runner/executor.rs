//! The executor: runs (or loads) batches of cells on scoped threads, the grid with its c50
//! extension, and the mean-curve extension across instances.

use super::cache::Ctx;
use super::SURVIVAL_THRESHOLD_PCT;
use super::{CellResult, EpisodeRecord, EpisodeRunner, InstanceResults, Shard};
use crate::grid::{episode_seed, CellSpec, Direction, GridSpec};
use crate::io::create_dir_all;
use crate::EvalError;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Serialises progress reports so `done` never goes backwards.
struct Progress<'a, P: Fn(usize, usize) + Sync> {
    callback: &'a P,
    state: Mutex<(usize, usize)>,
}

impl<P: Fn(usize, usize) + Sync> Progress<'_, P> {
    fn add_total(&self, n: usize) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.1 += n;
    }
    fn tick(&self) {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.0 += 1;
        (self.callback)(s.0, s.1);
    }
}

struct Slot {
    records: Vec<Option<EpisodeRecord>>,
    remaining: usize,
    result: Option<CellResult>,
}

/// One episode to run: (index of its cell's slot, episode index).
type WorkItem = (usize, u32);

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-string panic payload".to_string()
    }
}

/// Runs (or loads from cache) a batch of cells in parallel; results in `cells` order.
///
/// With a shard in `ctx`, only the shard's episodes of the uncached cells run; each cell's
/// share is stored, cells whose shares are all present are merged, and when some cells still
/// wait for other shards the batch ends with [`EvalError::ShardPending`].
fn run_cells<R, P>(
    runner: &R,
    ctx: &Ctx<'_>,
    cells: &[CellSpec],
    threads: usize,
    progress: &Progress<'_, P>,
) -> Result<Vec<CellResult>, EvalError>
where
    R: EpisodeRunner + ?Sized,
    P: Fn(usize, usize) + Sync,
{
    progress.add_total(cells.len());
    let (slots, items) = slots_and_items(ctx, cells, progress)?;
    if !items.is_empty() {
        run_items(runner, ctx, cells, &slots, &items, threads, progress)?;
    }
    collect_results(ctx, cells, slots)
}

/// One slot per cell (a cached cell's result, or room for its episodes' records) and the
/// (slot, episode) work items still to run; cached cells count as done in `progress`.
fn slots_and_items<P: Fn(usize, usize) + Sync>(
    ctx: &Ctx<'_>,
    cells: &[CellSpec],
    progress: &Progress<'_, P>,
) -> Result<(Vec<Mutex<Slot>>, Vec<WorkItem>), EvalError> {
    let episodes = ctx.grid.episodes_per_cell;
    let mut slots = Vec::with_capacity(cells.len());
    let mut items: Vec<WorkItem> = Vec::new();
    for (i, cell) in cells.iter().enumerate() {
        if let Some(done) = ctx.load_cached(cell)? {
            slots.push(Mutex::new(Slot {
                records: Vec::new(),
                remaining: 0,
                result: Some(done),
            }));
            progress.tick();
            continue;
        }
        let mine: Vec<u32> = match ctx.shard {
            None => (0..episodes).collect(),
            Some(sh) => {
                if ctx.load_shard(cell, sh)?.is_some() {
                    Vec::new() // this shard's share is stored already
                } else {
                    let mine: Vec<u32> = (0..episodes).filter(|&e| sh.owns(e)).collect();
                    if mine.is_empty() {
                        // fewer episodes than shards: an empty share still counts as done
                        ctx.store_shard(cell, sh, Vec::new())?;
                    }
                    mine
                }
            }
        };
        items.extend(mine.iter().map(|&e| (i, e)));
        slots.push(Mutex::new(Slot {
            records: vec![None; episodes as usize],
            remaining: mine.len(),
            result: None,
        }));
    }
    Ok((slots, items))
}

/// Runs the work items on `threads` scoped threads; a cell whose last episode finishes is
/// stored (or its shard's share is). The lowest-index failure is the one reported.
fn run_items<R, P>(
    runner: &R,
    ctx: &Ctx<'_>,
    cells: &[CellSpec],
    slots: &[Mutex<Slot>],
    items: &[WorkItem],
    threads: usize,
    progress: &Progress<'_, P>,
) -> Result<(), EvalError>
where
    R: EpisodeRunner + ?Sized,
    P: Fn(usize, usize) + Sync,
{
    let next = AtomicUsize::new(0);
    let abort = AtomicBool::new(false);
    // (work-item index, error): the lowest-index error wins so failures report deterministically.
    let failure: Mutex<Option<(usize, EvalError)>> = Mutex::new(None);
    let fail = |item: usize, err: EvalError| {
        abort.store(true, Ordering::SeqCst);
        let mut f = failure.lock().unwrap_or_else(|e| e.into_inner());
        if f.as_ref().is_none_or(|(i, _)| item < *i) {
            *f = Some((item, err));
        }
    };
    let worker = || loop {
        if abort.load(Ordering::SeqCst) {
            break;
        }
        let item = next.fetch_add(1, Ordering::SeqCst);
        if item >= items.len() {
            break;
        }
        let (slot_index, episode) = items[item];
        let cell = &cells[slot_index];
        let seed = episode_seed(ctx.base_seed, ctx.instance, episode);
        let outcome = match catch_unwind(AssertUnwindSafe(|| runner.run(cell, seed))) {
            Ok(o) => o,
            Err(payload) => {
                fail(
                    item,
                    EvalError::RunnerPanicked {
                        instance: ctx.instance.to_string(),
                        cell: cell.label(),
                        episode,
                        message: panic_message(payload.as_ref()),
                    },
                );
                break;
            }
        };
        let mut slot = slots[slot_index].lock().unwrap_or_else(|e| e.into_inner());
        slot.records[episode as usize] = Some(EpisodeRecord {
            index: episode,
            seed,
            survived: outcome.survived,
            fall_reason: outcome.fall_reason,
            fall_time: outcome.fall_time,
            recovery: outcome.recovery,
        });
        slot.remaining -= 1;
        if slot.remaining == 0 {
            let records: Vec<EpisodeRecord> = slot.records.drain(..).flatten().collect();
            let stored = match ctx.shard {
                None => {
                    let result = CellResult::from_records(cell, records);
                    let r = ctx.store(&result);
                    slot.result = Some(result);
                    r
                }
                Some(sh) => ctx.store_shard(cell, sh, records),
            };
            if let Err(e) = stored {
                fail(item, e);
                break;
            }
            drop(slot);
            progress.tick();
        }
    };
    std::thread::scope(|s| {
        for _ in 0..threads.min(items.len()) {
            s.spawn(worker);
        }
    });
    match failure.into_inner().unwrap_or_else(|e| e.into_inner()) {
        Some((_, err)) => Err(err),
        None => Ok(()),
    }
}

/// The cells' results in `cells` order: run or cached ones, and a shard's cells merged where
/// every shard's share is stored; [`EvalError::ShardPending`] names those still waiting.
fn collect_results(
    ctx: &Ctx<'_>,
    cells: &[CellSpec],
    slots: Vec<Mutex<Slot>>,
) -> Result<Vec<CellResult>, EvalError> {
    let mut results = Vec::with_capacity(cells.len());
    let mut waiting = Vec::new();
    for (slot, cell) in slots.into_iter().zip(cells) {
        let slot = slot.into_inner().unwrap_or_else(|e| e.into_inner());
        match slot.result {
            Some(r) => results.push(r),
            // a shard's share is stored: merge if the other shards' shares are there too
            None => match ctx.merge_shards(cell)? {
                Some(r) => results.push(r),
                None => waiting.push(cell.label()),
            },
        }
    }
    if let (Some(sh), false) = (ctx.shard, waiting.is_empty()) {
        return Err(EvalError::ShardPending {
            instance: ctx.instance.to_string(),
            shard: sh.to_string(),
            cells: waiting,
        });
    }
    debug_assert!(waiting.is_empty(), "an unsharded run finishes every cell");
    Ok(results)
}

/// Runs every cell of `grid` for one instance, resuming from and writing to a per-cell cache.
///
/// * Episodes run on `threads` scoped std threads; each episode's seed comes from
///   [`episode_seed`]`(base_seed, instance, index)` (the same for every cell), so results do not depend on `threads`,
///   scheduling, or on how often the run was interrupted and resumed.
/// * Each finished cell is written atomically to [`cache_path`](super::cache_path); cells already cached are loaded
///   (and checked: a corrupt or foreign cache file is an error naming it, never a silent re-run).
/// * After the grid, for each direction whose survival at the largest magnitude is still ≥ 50 %,
///   extension cells at `max + step, max + 2·step, …` run until survival first drops below 50 %
///   or `extension.max` is reached. They are stored in [`InstanceResults::extension`] and are not scored.
/// * `progress(done, total)` is called after each finished (or loaded) cell; `total` counts the
///   grid cells plus the extension cells scheduled so far, so it may grow during the extension.
/// * A panicking runner stops the run with [`EvalError::RunnerPanicked`]; finished cells stay cached.
pub fn run_grid<R, P>(
    runner: &R,
    grid: &GridSpec,
    instance: &str,
    base_seed: u64,
    cache_dir: &Path,
    threads: usize,
    progress: P,
) -> Result<InstanceResults, EvalError>
where
    R: EpisodeRunner + ?Sized,
    P: Fn(usize, usize) + Sync,
{
    run_grid_shard(
        runner, grid, instance, base_seed, cache_dir, threads, None, progress,
    )
}

/// [`run_grid`] for one [`Shard`] of the episodes (`None`: all of them).
///
/// A shard runs its share of the cells the grid needs next (the grid cells, then each c50
/// extension step, which depends on the merged cells before it), stores the shares, merges
/// every cell whose shares are complete and goes on while the merged cells allow; when cells
/// wait for other shards it returns [`EvalError::ShardPending`] with their labels. Rerunning
/// the shards (or running unsharded) over the same cache finishes the grid; merged cells are
/// byte-identical to the cells of an unsharded run, because each episode depends only on its
/// cell and seed.
#[allow(clippy::too_many_arguments)]
pub fn run_grid_shard<R, P>(
    runner: &R,
    grid: &GridSpec,
    instance: &str,
    base_seed: u64,
    cache_dir: &Path,
    threads: usize,
    shard: Option<Shard>,
    progress: P,
) -> Result<InstanceResults, EvalError>
where
    R: EpisodeRunner + ?Sized,
    P: Fn(usize, usize) + Sync,
{
    grid.validate()?;
    if threads == 0 {
        return Err(EvalError::InvalidArgument {
            name: "threads",
            reason: "must be at least 1".into(),
        });
    }
    if instance.is_empty() {
        return Err(EvalError::InvalidArgument {
            name: "instance",
            reason: "must not be empty".into(),
        });
    }
    create_dir_all(cache_dir)?;
    let ctx = Ctx {
        grid,
        instance,
        base_seed,
        cache_dir,
        shard,
    };
    let progress = Progress {
        callback: &progress,
        state: Mutex::new((0, 0)),
    };

    let mut cells = grid.grid_cells();
    let undisturbed = grid.undisturbed_cell();
    cells.extend(undisturbed);
    let mut results = run_cells(runner, &ctx, &cells, threads, &progress)?;
    let undisturbed = if undisturbed.is_some() {
        results.pop()
    } else {
        None
    };

    // c50 extension: directions still at or above 50 % at the largest magnitude.
    let ext_mags = grid.extension_magnitudes();
    let max_key = crate::grid::magnitude_key(grid.max_magnitude());
    let mut active: Vec<Direction> = grid
        .directions
        .iter()
        .copied()
        .filter(|d| {
            results.iter().any(|c| {
                c.direction == Some(*d)
                    && crate::grid::magnitude_key(c.magnitude) == max_key
                    && c.survival_pct >= SURVIVAL_THRESHOLD_PCT
            })
        })
        .collect();
    let mut ext_by_dir: Vec<Vec<CellResult>> = vec![Vec::new(); grid.directions.len()];
    for &m in &ext_mags {
        if active.is_empty() {
            break;
        }
        let batch: Vec<CellSpec> = active.iter().map(|&d| CellSpec::new(d, m)).collect();
        let done = run_cells(runner, &ctx, &batch, threads, &progress)?;
        let mut still = Vec::new();
        for (d, r) in active.iter().zip(done) {
            let keep = r.survival_pct >= SURVIVAL_THRESHOLD_PCT;
            let di = grid
                .directions
                .iter()
                .position(|x| x == d)
                .expect("grid dir");
            ext_by_dir[di].push(r);
            if keep {
                still.push(*d);
            }
        }
        active = still;
    }

    Ok(InstanceResults {
        instance: instance.to_string(),
        base_seed,
        grid: grid.clone(),
        undisturbed,
        cells: results,
        extension: ext_by_dir.into_iter().flatten().collect(),
    })
}

/// Continues the c50 extension of several instances (e.g. three training seeds) so that the
/// mean survival curve across them extends past the largest grid magnitude until the mean
/// itself drops below 50 % (or the extension maximum is reached): each instance's own rule
/// stops at its own crossing, after which the mean curve would have ended where the first
/// instance stopped. The extra cells go through the same cache; like all extension cells they
/// are not scored. `runners[k]` runs `instances[k]`. Returns the number of cells added.
pub fn extend_for_mean_curve<R>(
    runners: &[&R],
    instances: &mut [InstanceResults],
    grid: &GridSpec,
    cache_dir: &Path,
    threads: usize,
) -> Result<usize, EvalError>
where
    R: EpisodeRunner + ?Sized,
{
    extend_for_mean_curve_shard(runners, instances, grid, cache_dir, threads, None)
}

/// [`extend_for_mean_curve`] for one [`Shard`] (see [`run_grid_shard`]): returns
/// [`EvalError::ShardPending`] when the next cells wait for other shards' shares.
pub fn extend_for_mean_curve_shard<R>(
    runners: &[&R],
    instances: &mut [InstanceResults],
    grid: &GridSpec,
    cache_dir: &Path,
    threads: usize,
    shard: Option<Shard>,
) -> Result<usize, EvalError>
where
    R: EpisodeRunner + ?Sized,
{
    if runners.len() != instances.len() {
        return Err(EvalError::InvalidArgument {
            name: "runners",
            reason: format!(
                "{} runners for {} instances",
                runners.len(),
                instances.len()
            ),
        });
    }
    if instances.len() < 2 {
        return Ok(0);
    }
    let ext_mags = grid.extension_magnitudes();
    let max_key = crate::grid::magnitude_key(grid.max_magnitude());
    let noop = |_: usize, _: usize| {};
    let progress = Progress {
        callback: &noop,
        state: Mutex::new((0, 0)),
    };
    let mut added = 0;
    let mut waiting: Vec<PendingShare> = Vec::new();
    for &d in &grid.directions {
        let curve = MeanCurve {
            direction: d,
            ext_mags: &ext_mags,
            max_key,
            grid,
            cache_dir,
            threads,
            shard,
        };
        added += curve.extend(runners, instances, &progress, &mut waiting)?;
    }
    if !waiting.is_empty() {
        return Err(pending_shares(waiting));
    }
    for inst in instances.iter_mut() {
        let order = |c: &CellResult| {
            (
                c.direction
                    .and_then(|d| grid.directions.iter().position(|x| *x == d))
                    .unwrap_or(usize::MAX),
                crate::grid::magnitude_key(c.magnitude),
            )
        };
        inst.extension.sort_by_key(order);
    }
    Ok(added)
}

/// One instance's cells a shard waits for: (instance, shard, cells), as in
/// [`EvalError::ShardPending`].
type PendingShare = (String, String, Vec<String>);

/// The shares every shard still waits for, as one [`EvalError::ShardPending`].
fn pending_shares(waiting: Vec<PendingShare>) -> EvalError {
    let shard = waiting[0].1.clone();
    let instance = waiting
        .iter()
        .map(|w| w.0.as_str())
        .collect::<Vec<_>>()
        .join(", ");
    EvalError::ShardPending {
        instance,
        shard,
        cells: waiting.into_iter().flat_map(|w| w.2).collect(),
    }
}

/// The mean survival curve of several instances in one direction, past the grid's largest
/// magnitude (the c50 extension, [`extend_for_mean_curve`]).
struct MeanCurve<'a> {
    direction: Direction,
    ext_mags: &'a [f64],
    /// [`crate::grid::magnitude_key`] of the grid's largest magnitude.
    max_key: u64,
    grid: &'a GridSpec,
    cache_dir: &'a Path,
    threads: usize,
    shard: Option<Shard>,
}

impl MeanCurve<'_> {
    /// An instance's survival (%) at the magnitude `key`: a grid cell at the largest grid
    /// magnitude, an extension cell beyond it; `None` when not run yet.
    fn value(&self, inst: &InstanceResults, key: u64) -> Option<f64> {
        let cells = if key == self.max_key {
            &inst.cells
        } else {
            &inst.extension
        };
        cells
            .iter()
            .find(|c| {
                c.direction == Some(self.direction)
                    && crate::grid::magnitude_key(c.magnitude) == key
            })
            .map(|c| c.survival_pct)
    }

    /// The curve's last point: the largest grid magnitude, then every extension magnitude all
    /// instances have.
    fn last_common(&self, instances: &[InstanceResults]) -> u64 {
        let mut last = self.max_key;
        for &m in self.ext_mags {
            let k = crate::grid::magnitude_key(m);
            if instances.iter().all(|i| self.value(i, k).is_some()) {
                last = k;
            } else {
                break;
            }
        }
        last
    }

    /// Runs the next extension magnitude for every instance that lacks it while the mean at
    /// the last point is at or above 50 %; a shard's missing shares go to `waiting` and end
    /// the direction. Returns the number of cells added.
    fn extend<R, P>(
        &self,
        runners: &[&R],
        instances: &mut [InstanceResults],
        progress: &Progress<'_, P>,
        waiting: &mut Vec<PendingShare>,
    ) -> Result<usize, EvalError>
    where
        R: EpisodeRunner + ?Sized,
        P: Fn(usize, usize) + Sync,
    {
        let mut added = 0;
        let mut last = self.last_common(instances);
        loop {
            let vals: Option<Vec<f64>> = instances.iter().map(|i| self.value(i, last)).collect();
            let Some(vals) = vals else { break };
            let mean = vals.iter().sum::<f64>() / vals.len() as f64;
            if mean < SURVIVAL_THRESHOLD_PCT {
                break;
            }
            let Some(&next) = self
                .ext_mags
                .iter()
                .find(|&&m| crate::grid::magnitude_key(m) > last)
            else {
                break;
            };
            let nk = crate::grid::magnitude_key(next);
            let waiting_before = waiting.len();
            for (runner, inst) in runners.iter().zip(instances.iter_mut()) {
                if self.value(inst, nk).is_some() {
                    continue;
                }
                let name = inst.instance.clone();
                let ctx = Ctx {
                    grid: self.grid,
                    instance: &name,
                    base_seed: inst.base_seed,
                    cache_dir: self.cache_dir,
                    shard: self.shard,
                };
                let cell = [CellSpec::new(self.direction, next)];
                match run_cells(*runner, &ctx, &cell, self.threads, progress) {
                    Ok(done) => {
                        inst.extension.extend(done);
                        added += 1;
                    }
                    // a shard goes on with the other instances and directions
                    Err(EvalError::ShardPending {
                        instance,
                        shard,
                        cells,
                    }) => waiting.push((instance, shard, cells)),
                    Err(e) => return Err(e),
                }
            }
            if waiting.len() > waiting_before {
                break; // this direction's mean needs the other shards' shares first
            }
            last = nk;
        }
        Ok(added)
    }
}
