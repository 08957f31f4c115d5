//! A full disk while a training checkpoint, a cell cache and a plan record are written: on a
//! small tmpfs that the test mounts (as root with mount permission; otherwise each test says
//! it is SKIPPED, or fails under `LOCOREF_REQUIRE_FULL_DISK=1`), the disk is filled at the
//! moment of the write. The previous checkpoint / cells / record stay intact and loadable, the
//! error names the file and says the disk is full, and once space is freed a resume ends with
//! exactly the results of an undisturbed run. Every mount is unmounted when its test ends.

use locoref_eval::grid::{CellSpec, Direction, GridSpec};
use locoref_eval::runner::{run_grid, EpisodeOutcome, EpisodeRunner};
use locoref_rl::run::{latest_checkpoint, train_run, TrainObserver, TrainRun, TrainStart};
use locoref_rl::{Checkpoint, LocorefConfig};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A tmpfs of `bytes` mounted for one test, unmounted (and its folder removed) on drop.
struct SmallDisk {
    dir: PathBuf,
}

impl SmallDisk {
    /// Mounts it, or says why the test is skipped (`None`).
    fn mount(name: &str, bytes: u64) -> Option<Self> {
        let skip = |why: String| {
            assert!(
                std::env::var("LOCOREF_REQUIRE_FULL_DISK").as_deref() != Ok("1"),
                "full-disk test {name}: {why} (LOCOREF_REQUIRE_FULL_DISK=1)"
            );
            eprintln!("full-disk test {name} SKIPPED: {why}");
            None
        };
        // SAFETY: geteuid has no preconditions and cannot fail.
        if unsafe { libc::geteuid() } != 0 {
            return skip("it mounts a small tmpfs, which needs root".into());
        }
        let dir =
            std::env::temp_dir().join(format!("locoref-full-disk-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a mount point");
        let size = format!("size={bytes}");
        match Command::new("mount")
            .args(["-t", "tmpfs", "-o", &size, "tmpfs"])
            .arg(&dir)
            .output()
        {
            Ok(o) if o.status.success() => Some(SmallDisk { dir }),
            Ok(o) => {
                let _ = std::fs::remove_dir(&dir);
                skip(format!(
                    "mount -t tmpfs failed: {}",
                    String::from_utf8_lossy(&o.stderr).trim()
                ))
            }
            Err(e) => {
                let _ = std::fs::remove_dir(&dir);
                skip(format!("cannot run mount: {e}"))
            }
        }
    }

    fn ballast(&self) -> PathBuf {
        self.dir.join("ballast")
    }

    /// Fills the disk, then frees `leave` bytes of it again.
    fn fill(&self, leave: u64) {
        let mut f = std::fs::File::create(self.ballast()).expect("ballast");
        let chunk = vec![0xa5u8; 4096];
        let mut written = 0u64;
        // bounded: the mount is a few MiB
        for _ in 0..(1 << 16) {
            match f.write(&chunk) {
                Ok(0) => break,
                Ok(n) => written += n as u64,
                Err(e) => {
                    assert!(locoref_io::is_disk_full(&e), "filling the disk: {e}");
                    break;
                }
            }
        }
        f.set_len(written.saturating_sub(leave))
            .expect("free some space");
        f.sync_all().expect("sync");
    }

    /// Frees the space the ballast took.
    fn free(&self) {
        std::fs::remove_file(self.ballast()).expect("remove the ballast");
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let ok = Command::new("umount")
            .arg(&self.dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            let _ = Command::new("umount").arg("-l").arg(&self.dir).status();
        }
        let _ = std::fs::remove_dir(&self.dir);
    }
}

/// Files in `dir` whose names end in `.tmp` (leftover temporaries).
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.ends_with(".tmp"))
                .collect()
        })
        .unwrap_or_default()
}

fn tiny_training() -> LocorefConfig {
    LocorefConfig::default()
        .with_overrides(&[
            "train.envs=4".into(),
            "train.rollout_steps=16".into(),
            "train.minibatch=32".into(),
            "train.epochs=1".into(),
            "train.total_transitions=192".into(),
            "train.actor_hidden=[32, 16]".into(),
            "train.critic_hidden=[32, 16]".into(),
            "train.checkpoint_every=1".into(),
            "train.threads=1".into(),
        ])
        .unwrap()
}

/// Fills `disk` (all but `leave` bytes) right after the checkpoint of iteration `at` was saved.
struct FillAfter<'a> {
    disk: &'a SmallDisk,
    at: u64,
    leave: u64,
}

impl TrainObserver for FillAfter<'_> {
    fn checkpoint(&mut self, iteration: u64, _path: &Path) -> Result<(), String> {
        if iteration == self.at {
            self.disk.fill(self.leave);
        }
        Ok(())
    }
}

struct Quiet;
impl TrainObserver for Quiet {}

/// Stops the run (an observer error) right after the checkpoint of iteration `at`.
struct StopAfter(u64);

impl TrainObserver for StopAfter {
    fn checkpoint(&mut self, iteration: u64, _path: &Path) -> Result<(), String> {
        if iteration == self.0 {
            return Err("stopped".into());
        }
        Ok(())
    }
}

/// Whether two checkpoints hold the same networks, noise, normalizer and optimizer state.
fn same_training_state(a: &Checkpoint, b: &Checkpoint) -> bool {
    a.actor_params == b.actor_params
        && a.critic_params == b.critic_params
        && a.log_std == b.log_std
        && a.normalizer == b.normalizer
        && a.extra == b.extra
}

#[test]
fn a_full_disk_during_a_checkpoint_write_keeps_the_last_one_and_the_resume_is_exact() {
    let Some(disk) = SmallDisk::mount("checkpoint", 4 << 20) else {
        return;
    };
    let cfg = tiny_training();
    let run = |out: &Path, start| TrainRun {
        out: out.to_path_buf(),
        seed: 5,
        start,
    };
    let resume = || TrainStart::Resume {
        sets: Vec::new(),
        threads: None,
        keep_checkpoints: None,
    };
    // the undisturbed run on the ordinary disk, stopped after checkpoint 1 and resumed (a
    // resume restarts the environments, so it is deterministic but not identical to a run
    // never stopped: docs/architecture.md)
    let plain =
        std::env::temp_dir().join(format!("locoref-full-disk-plain-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&plain);
    let e = train_run(
        &run(&plain, TrainStart::New(cfg.clone())),
        &mut StopAfter(1),
    );
    assert_eq!(e.err().as_deref(), Some("stopped"));
    train_run(&run(&plain, resume()), &mut Quiet).unwrap();
    let (last, want) = latest_checkpoint(&plain).expect("the undisturbed run's checkpoints");
    assert_eq!(last, 3, "192 transitions of 4 × 16");
    let want = Checkpoint::load(&want).unwrap();

    // the same run on the small disk, which fills right after checkpoint 1: completely (the
    // metrics line of iteration 2 cannot be written), then with 8 KiB left (it can, the
    // checkpoint of iteration 2 cannot)
    for (leave, failing) in [(0, "metrics.jsonl"), (8192, "iter_000002.safetensors")] {
        let out = disk.dir.join(format!("run-{leave}"));
        let e = train_run(
            &run(&out, TrainStart::New(cfg.clone())),
            &mut FillAfter {
                disk: &disk,
                at: 1,
                leave,
            },
        )
        .expect_err("the run stops when the disk is full");
        assert!(e.contains("the disk is full"), "{e}");
        let file = out.display().to_string();
        assert!(
            e.contains(&file) && e.contains(failing),
            "the message names the file: {e}"
        );
        // checkpoint 1 is intact and loads; nothing half-written is left
        let (it, p) = latest_checkpoint(&out).expect("checkpoint 1 is there");
        assert_eq!(it, 1, "{e}");
        let one = Checkpoint::load(&p).unwrap();
        let plain_one =
            Checkpoint::load(&plain.join("checkpoints/iter_000001.safetensors")).unwrap();
        assert!(
            same_training_state(&one, &plain_one),
            "checkpoint 1 is the undisturbed one"
        );
        assert!(temporaries(&out.join("checkpoints")).is_empty());
        assert!(temporaries(&out).is_empty());

        // space freed, the run resumes and ends where the undisturbed one did
        disk.free();
        train_run(&run(&out, resume()), &mut Quiet).unwrap();
        let (it, p) = latest_checkpoint(&out).unwrap();
        assert_eq!(it, last);
        let got = Checkpoint::load(&p).unwrap();
        assert!(
            same_training_state(&got, &want),
            "the resumed run's last checkpoint equals the undisturbed run's (leave {leave})"
        );
    }
    std::fs::remove_dir_all(&plain).unwrap();
}

/// An episode survives when its seed and the magnitude say so; counts its calls.
struct SeedRunner(AtomicUsize);

impl EpisodeRunner for SeedRunner {
    fn run(&self, cell: &CellSpec, seed: u64) -> EpisodeOutcome {
        self.0.fetch_add(1, Ordering::SeqCst);
        let survived = (seed % 11) as f64 > cell.magnitude;
        EpisodeOutcome {
            survived,
            fall_reason: (!survived).then(|| "roll".to_string()),
            fall_time: (!survived).then_some(1.5 + (seed % 100) as f64 / 100.0),
            recovery: None,
        }
    }
}

#[test]
fn a_full_disk_during_a_cell_cache_write_keeps_the_cached_cells_and_the_resume_is_exact() {
    let Some(disk) = SmallDisk::mount("cell-cache", 1 << 20) else {
        return;
    };
    let grid = GridSpec {
        directions: Direction::ALL.to_vec(),
        magnitudes: (1..=8).map(f64::from).collect(),
        episodes_per_cell: 12,
        include_undisturbed: true,
        extension: None,
    };
    let plain =
        std::env::temp_dir().join(format!("locoref-full-disk-cells-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&plain);
    let runner = SeedRunner(AtomicUsize::new(0));
    let want = run_grid(&runner, &grid, "seed0", 3, &plain, 1, |_, _| {}).unwrap();
    let all = runner.0.swap(0, Ordering::SeqCst);

    // about five cells' files fit (tmpfs takes whole 4 KiB pages per file)
    let cache = disk.dir.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    disk.fill(5 * 4096 + 2048);
    let e = run_grid(&runner, &grid, "seed0", 3, &cache, 1, |_, _| {})
        .expect_err("the grid stops when the disk is full")
        .to_string();
    assert!(e.contains("the disk is full"), "{e}");
    assert!(
        e.contains(&cache.display().to_string()) && e.contains(".json"),
        "{e}"
    );
    assert!(
        temporaries(&cache).is_empty(),
        "no half-written cache file is left"
    );
    let kept = std::fs::read_dir(&cache).unwrap().count();
    assert!(
        kept >= 1,
        "cells finished before the disk filled are cached"
    );

    disk.free();
    runner.0.store(0, Ordering::SeqCst);
    let got = run_grid(&runner, &grid, "seed0", 3, &cache, 1, |_, _| {}).unwrap();
    let rerun = runner.0.load(Ordering::SeqCst);
    assert_eq!(
        rerun,
        all - kept * grid.episodes_per_cell as usize,
        "the resume reruns exactly the cells that were not cached"
    );
    assert_eq!(
        serde_json::to_string(&got).unwrap(),
        serde_json::to_string(&want).unwrap(),
        "the resumed grid equals the undisturbed one"
    );
    std::fs::remove_dir_all(&plain).unwrap();
}

#[test]
fn a_full_disk_during_a_plan_record_write_keeps_the_previous_record() {
    let Some(disk) = SmallDisk::mount("plan-record", 1 << 20) else {
        return;
    };
    // job.json, progress.json and the plan lock are written with write_json_atomic
    let job = disk.dir.join("job.json");
    let old = serde_json::json!({"format": "locoref-job-v1", "state": "old"});
    locoref::write_json_atomic(&job, &old).unwrap();
    disk.fill(0);
    let new =
        serde_json::json!({"format": "locoref-job-v1", "state": "new", "pad": "x".repeat(8192)});
    let e = locoref::write_json_atomic(&job, &new)
        .unwrap_err()
        .to_string();
    assert!(e.contains("the disk is full"), "{e}");
    assert!(e.contains(&job.display().to_string()), "{e}");
    let back: serde_json::Value = serde_json::from_slice(&std::fs::read(&job).unwrap()).unwrap();
    assert_eq!(back, old, "the previous record is intact");
    assert!(temporaries(&disk.dir).is_empty());
    disk.free();
    locoref::write_json_atomic(&job, &new).unwrap();
    let back: serde_json::Value = serde_json::from_slice(&std::fs::read(&job).unwrap()).unwrap();
    assert_eq!(back, new);
}
