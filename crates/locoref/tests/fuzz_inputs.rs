//! Bounded fuzzing in the test suite: a deterministic stream of mutated inputs (bit flips,
//! interesting bytes, truncations, insertions, length-field and number edits, deep nesting,
//! splices of the seed corpus) through every reader of outside data (`locoref::fuzz`). An
//! input that panics, allocates more than [`ALLOC_LIMIT`] at once or takes longer than
//! [`HANG_LIMIT`] fails the test, and is written to `target/fuzz-failures/` to reproduce.
//!
//! `LOCOREF_FUZZ_ITERS` sets the inputs per target (default [`DEFAULT_ITERS`]);
//! `LOCOREF_FUZZ_SECS` runs each target for that long instead (the long campaigns of
//! `scripts/fuzz.sh` on a stable toolchain), `LOCOREF_FUZZ_SEED` changes the stream and
//! `LOCOREF_FUZZ_TARGETS` (comma-separated) picks targets.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The largest single allocation a reader may make for one of these inputs (each under a few
/// MiB): 256 MiB. A larger request means a length taken from the input was trusted.
const ALLOC_LIMIT: usize = 256 << 20;
/// The longest one input may take before it counts as a hang.
const HANG_LIMIT: Duration = Duration::from_secs(20);
/// Inputs per target in the normal test suite (the whole file stays under a minute).
const DEFAULT_ITERS: u64 = 400;

/// The system allocator, recording the largest request of each thread; requests over 4 GiB
/// are refused (the process aborts) instead of being attempted.
struct Watching;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) -> bool {
    let _ = LARGEST.try_with(|c| c.set(c.get().max(size)));
    size <= 4 << 30
}

// SAFETY: every method forwards unchanged to `System` (or returns null, which `GlobalAlloc`
// allows for a failed allocation); the bookkeeping neither allocates nor touches the memory.
unsafe impl GlobalAlloc for Watching {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !note(layout.size()) {
            return std::ptr::null_mut();
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if !note(layout.size()) {
            return std::ptr::null_mut();
        }
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if !note(new_size) {
            return std::ptr::null_mut();
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Watching = Watching;

/// splitmix64: the deterministic stream of choices.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

/// Byte values that break parsers more often than others.
const BYTES: [u8; 12] = [
    0, 1, 0x7f, 0x80, 0xff, b'"', b'[', b'{', b'\\', b'\n', b'=', b'.',
];
/// Numbers written over numbers in text inputs.
const NUMBERS: [&str; 14] = [
    "0",
    "-1",
    "1e308",
    "-1e308",
    "1e-320",
    "nan",
    "inf",
    "18446744073709551615",
    "18446744073709551616",
    "4294967296",
    "9223372036854775807",
    "-9223372036854775808",
    "0.5",
    "1e999",
];
/// u64 values written over 8-byte fields (a safetensors header length, a float).
const WORDS: [u64; 8] = [
    0,
    1,
    7,
    u64::MAX,
    1 << 40,
    (1 << 24) + 1,
    (1 << 32) - 1,
    0x7ff8_0000_0000_0000,
];

/// One mutation of `input`, with `other` (another seed) for splices.
fn mutate(rng: &mut Rng, input: &mut Vec<u8>, other: &[u8]) {
    let len = input.len();
    match rng.below(12) {
        // flip a bit
        0 if len > 0 => {
            let k = rng.below(len);
            input[k] ^= 1 << rng.below(8);
        }
        // an interesting byte
        1 if len > 0 => {
            let k = rng.below(len);
            input[k] = BYTES[rng.below(BYTES.len())];
        }
        // truncate
        2 => input.truncate(rng.below(len + 1)),
        // insert random bytes
        3 => {
            let k = rng.below(len + 1);
            let n = 1 + rng.below(8);
            let bytes: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
            input.splice(k..k, bytes);
        }
        // delete a range
        4 if len > 0 => {
            let a = rng.below(len);
            let b = (a + 1 + rng.below(64)).min(len);
            input.drain(a..b);
        }
        // duplicate a range (repeated keys, tables, tensors)
        5 if len > 0 => {
            let a = rng.below(len);
            let b = (a + 1 + rng.below(256)).min(len);
            let piece = input[a..b].to_vec();
            let k = rng.below(len + 1);
            input.splice(k..k, piece);
        }
        // an 8-byte word: the safetensors header length at 0, or anywhere
        6 if len >= 8 => {
            let k = if rng.below(2) == 0 {
                0
            } else {
                rng.below(len - 7)
            };
            let w = WORDS[rng.below(WORDS.len())];
            let w = if rng.below(3) == 0 {
                (len as u64)
                    .wrapping_add(rng.below(17) as u64)
                    .wrapping_sub(8)
            } else {
                w
            };
            input[k..k + 8].copy_from_slice(&w.to_le_bytes());
        }
        // a number token replaced
        7 => {
            let starts: Vec<usize> = (0..len)
                .filter(|&i| {
                    input[i].is_ascii_digit() && (i == 0 || !input[i - 1].is_ascii_digit())
                })
                .collect();
            if let Some(&a) = starts.get(rng.below(starts.len())) {
                let mut b = a;
                while b < len && (input[b].is_ascii_digit() || b".eE-+".contains(&input[b])) {
                    b += 1;
                }
                let n = NUMBERS[rng.below(NUMBERS.len())];
                input.splice(a..b, n.bytes());
            }
        }
        // deep nesting
        8 => {
            let k = rng.below(len + 1);
            let open = [b'[', b'{'][rng.below(2)];
            let depth = [10, 100, 1000, 100_000][rng.below(4)];
            input.splice(k..k, std::iter::repeat_n(open, depth));
        }
        // splice with another seed
        9 if !other.is_empty() => {
            let a = rng.below(len + 1);
            let b = rng.below(other.len());
            let n = (1 + rng.below(512)).min(other.len() - b);
            input.truncate(a);
            input.extend_from_slice(&other[b..b + n]);
        }
        // a long run of one byte
        10 => {
            let k = rng.below(len + 1);
            let n = [100, 10_000, 1 << 20][rng.below(3)];
            input.splice(k..k, std::iter::repeat_n(BYTES[rng.below(BYTES.len())], n));
        }
        // copy a line over another (text: repeated or misplaced keys)
        _ => {
            let lines: Vec<usize> = (0..len).filter(|&i| input[i] == b'\n').collect();
            if lines.len() >= 2 {
                let a = lines[rng.below(lines.len())];
                let end = input[a + 1..]
                    .iter()
                    .position(|&c| c == b'\n')
                    .map_or(len, |p| a + 1 + p);
                let line = input[a..end].to_vec();
                let k = lines[rng.below(lines.len())];
                input.splice(k..k, line);
            }
        }
    }
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn env_u64(name: &str) -> Option<u64> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
}

/// Saves an input that failed and returns its path.
fn save_failure(target: &str, input: &[u8]) -> PathBuf {
    let dir = repo().join("target/fuzz-failures");
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("{target}-{:016x}", locoref_io::fnv1a64(input)));
    let _ = std::fs::write(&path, input);
    path
}

/// Runs target `name` over its seeds and their mutations; returns the inputs tried.
fn campaign(name: &str) -> u64 {
    let (_, target) = *locoref::fuzz::TARGETS
        .iter()
        .find(|(n, _)| *n == name)
        .expect("a known target");
    let seeds = locoref::fuzz::seeds(name, &repo());
    assert!(!seeds.is_empty(), "target {name} has seed inputs");
    let seed = env_u64("LOCOREF_FUZZ_SEED").unwrap_or(0);
    let mut rng = Rng(seed ^ locoref_io::fnv1a64(name.as_bytes()));
    let deadline = env_u64("LOCOREF_FUZZ_SECS").map(|s| Instant::now() + Duration::from_secs(s));
    let iters = env_u64("LOCOREF_FUZZ_ITERS").unwrap_or(DEFAULT_ITERS);
    // the watchdog: an input running past HANG_LIMIT is saved and the process stopped
    let current: Arc<Mutex<(Vec<u8>, Option<Instant>)>> = Arc::default();
    let done = Arc::new(AtomicU64::new(0));
    let watch = {
        let (current, done, name) = (current.clone(), done.clone(), name.to_string());
        std::thread::spawn(move || {
            while done.load(Ordering::Relaxed) == 0 {
                std::thread::sleep(Duration::from_millis(200));
                let c = current.lock().unwrap_or_else(|e| e.into_inner());
                if c.1.is_some_and(|t| t.elapsed() > HANG_LIMIT) {
                    let p = save_failure(&name, &c.0);
                    eprintln!(
                        "fuzz target {name}: an input ran past {HANG_LIMIT:?}: {}",
                        p.display()
                    );
                    std::process::abort();
                }
            }
        })
    };
    let mut tried = 0u64;
    let mut input = Vec::new();
    loop {
        match deadline {
            Some(d) if Instant::now() >= d => break,
            None if tried >= iters => break,
            _ => {}
        }
        // the seeds themselves first, then 1 to 8 mutations of a seed
        let k = tried as usize;
        input.clear();
        if k < seeds.len() {
            input.extend_from_slice(&seeds[k]);
        } else {
            input.extend_from_slice(&seeds[rng.below(seeds.len())]);
            let other = &seeds[rng.below(seeds.len())];
            for _ in 0..1 + rng.below(8) {
                mutate(&mut rng, &mut input, other);
            }
        }
        {
            let mut c = current.lock().unwrap_or_else(|e| e.into_inner());
            c.0.clear();
            c.0.extend_from_slice(&input);
            c.1 = Some(Instant::now());
        }
        LARGEST.with(|c| c.set(0));
        let outcome = std::panic::catch_unwind(|| target(&input));
        let largest = LARGEST.with(|c| c.get());
        current.lock().unwrap_or_else(|e| e.into_inner()).1 = None;
        if outcome.is_err() || largest > ALLOC_LIMIT {
            let p = save_failure(name, &input);
            done.store(1, Ordering::Relaxed);
            panic!(
                "fuzz target {name}: input {tried} {} (saved as {})",
                if outcome.is_err() {
                    "panicked".to_string()
                } else {
                    format!("allocated {largest} bytes at once, over {ALLOC_LIMIT}")
                },
                p.display()
            );
        }
        tried += 1;
    }
    done.store(1, Ordering::Relaxed);
    watch.join().expect("the watchdog ends");
    remove_scratch();
    eprintln!("fuzz target {name}: {tried} inputs, no failure");
    tried
}

/// Removes the scratch folders this thread's inputs were written to (`locoref::fuzz`).
fn remove_scratch() {
    let mine = format!(
        "locoref-fuzz-{}-{:?}-",
        std::process::id(),
        std::thread::current().id()
    );
    for e in std::fs::read_dir(std::env::temp_dir())
        .into_iter()
        .flatten()
        .flatten()
    {
        if e.file_name().to_string_lossy().starts_with(&mine) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

fn selected(name: &str) -> bool {
    std::env::var("LOCOREF_FUZZ_TARGETS")
        .map(|t| t.split(',').any(|x| x.trim() == name))
        .unwrap_or(true)
}

macro_rules! fuzz_test {
    ($($test:ident => $name:literal),* $(,)?) => {$(
        #[test]
        fn $test() {
            if selected($name) {
                assert!(campaign($name) > 0);
            }
        }
    )*};
}

fuzz_test! {
    checkpoint_bytes => "checkpoint",
    onnx_export_of_checkpoint_bytes => "onnx_export",
    config_toml => "config_toml",
    set_overrides => "set_overrides",
    plan_file => "plan_file",
    results_json => "results_json",
    cell_cache_file => "cell_cache",
    shard_files_and_merge => "shard_merge",
    replay_from_eval_folder => "replay_from_eval",
    deploy_readings => "deploy_readings",
}

#[test]
fn every_target_has_a_test_and_seeds() {
    let tested = [
        "checkpoint",
        "onnx_export",
        "config_toml",
        "set_overrides",
        "plan_file",
        "results_json",
        "cell_cache",
        "shard_merge",
        "replay_from_eval",
        "deploy_readings",
    ];
    let names: Vec<&str> = locoref::fuzz::TARGETS.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, tested);
}

/// Writes every target's seeds into `$LOCOREF_FUZZ_CORPUS/<target>/` (scripts/fuzz.sh seeds
/// the cargo-fuzz corpora with it).
#[test]
#[ignore = "writes seed corpora for scripts/fuzz.sh"]
fn write_seed_corpora() {
    let root = PathBuf::from(std::env::var("LOCOREF_FUZZ_CORPUS").expect("LOCOREF_FUZZ_CORPUS"));
    for (name, _) in locoref::fuzz::TARGETS {
        let dir = root.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        for (k, s) in locoref::fuzz::seeds(name, &repo()).iter().enumerate() {
            std::fs::write(dir.join(format!("seed-{k}")), s).unwrap();
        }
    }
}

/// Inputs found by fuzzing that once failed, kept as regression inputs (`fuzz/regressions/`,
/// named `<target>-<anything>`): each must now be refused or accepted without a failure.
#[test]
fn regression_inputs_pass() {
    let dir = repo().join("fuzz/regressions");
    let Ok(rd) = std::fs::read_dir(&dir) else {
        return;
    };
    let mut n = 0;
    for e in rd.filter_map(|e| e.ok()) {
        let file = e.file_name().to_string_lossy().into_owned();
        let Some((_, target)) = locoref::fuzz::TARGETS
            .iter()
            .find(|(t, _)| file.starts_with(&format!("{t}-")))
        else {
            continue;
        };
        let input = std::fs::read(e.path()).unwrap();
        LARGEST.with(|c| c.set(0));
        target(&input);
        assert!(LARGEST.with(|c| c.get()) <= ALLOC_LIMIT, "{file}");
        n += 1;
    }
    remove_scratch();
    eprintln!("{n} regression inputs pass");
}
