//! Fuzz entry points: one function per reader of outside data, each taking arbitrary bytes
//! and running them through the library's own reader as a user's file or value would be.
//! A returned refusal is the expected outcome for malformed bytes; a panic, an abort, a hang
//! or an allocation beyond the reader's stated limit is a bug. Readers of files also check
//! that every refusal names the file. The coverage-guided targets in `fuzz/` (cargo-fuzz)
//! and the bounded mutation runs of the test suite (`tests/fuzz_inputs.rs`) call these same
//! functions; docs/reliability.md lists them with their bounds.

use locoref_control::{Command, SensorReadings};
use locoref_eval::grid::{CellSpec, Direction, GridSpec};
use locoref_eval::runner::{cache_path, shard_path};
use locoref_eval::runner::{run_grid, run_grid_shard, EpisodeOutcome, EpisodeRunner, Shard};
use locoref_model::Go2Model;
use locoref_rl::{Checkpoint, LocorefConfig, Policy};
use std::cell::RefCell;
use std::path::{Path, PathBuf};

/// A fuzz target: arbitrary bytes through one reader.
pub type Target = fn(&[u8]);

/// The fuzz targets by name, for harnesses that pick one from the command line.
pub const TARGETS: [(&str, Target); 10] = [
    ("checkpoint", checkpoint),
    ("onnx_export", onnx_export),
    ("config_toml", config_toml),
    ("set_overrides", set_overrides),
    ("plan_file", plan_file),
    ("results_json", results_json),
    ("cell_cache", cell_cache),
    ("shard_merge", shard_merge),
    ("replay_from_eval", replay_from_eval),
    ("deploy_readings", deploy_readings),
];

/// The bytes as text, or `None` (every text reader refuses non-UTF-8 bytes first, with their
/// offset: `locoref_io::read_text_limited`).
fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// A scratch folder of this thread (created once, reused by every input).
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "locoref-fuzz-{}-{:?}-{name}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&d).expect("a scratch folder for fuzzing");
    d
}

/// Panics unless a refusal of `path`'s contents names the file.
fn must_name(path: &Path, message: &str) {
    let shown = path.display().to_string();
    assert!(
        message.contains(&shown),
        "a refusal of {shown} does not name it: {message}"
    );
}

/// Policy checkpoint bytes (`policy:PATH`, `train.init_from`, `--resume`): the safetensors
/// header, tensors and `locoref` metadata, then the policy built from them evaluated once and
/// the training configuration stored in its metadata.
pub fn checkpoint(data: &[u8]) {
    let Ok(ck) = Checkpoint::from_bytes(data) else {
        return;
    };
    // a checkpoint that loads is consistent: building and running its policy must not panic
    let mut policy = Policy::from_checkpoint(&ck, 1).expect("a loaded checkpoint builds");
    let obs = vec![0.5f32; policy.obs_dim()];
    let mut act = vec![0.0f32; policy.act_dim()];
    policy.act_one(&obs, &mut act);
    let _ = ck.expect_dims(54, 25);
    if let Some(v) = ck.metadata.get("config") {
        let _ = serde_json::from_value::<LocorefConfig>(v.clone());
    }
    // what loads saves and loads back to the same checkpoint
    let again = Checkpoint::from_bytes(&ck.to_bytes().expect("a loaded checkpoint saves"))
        .expect("a saved checkpoint loads");
    assert_eq!(again.actor_sizes, ck.actor_sizes);
}

/// `locoref export-onnx` of checkpoint bytes.
pub fn onnx_export(data: &[u8]) {
    if let Ok(ck) = Checkpoint::from_bytes(data) {
        let _ = locoref_rl::onnx::policy_to_onnx(&ck, "fuzz.safetensors");
    }
}

/// A configuration file (`--config`, a plan job's `config`).
pub fn config_toml(data: &[u8]) {
    if let Some(t) = text(data) {
        if let Ok(cfg) = LocorefConfig::from_toml_str(t) {
            // a configuration that loads writes and reads back
            let again = toml::to_string(&cfg).expect("a loaded configuration serialises");
            LocorefConfig::from_toml_str(&again).expect("a written configuration loads");
        }
    }
}

/// `--set key.path=value` values, one per line, applied to the default configuration.
pub fn set_overrides(data: &[u8]) {
    if let Some(t) = text(data) {
        let sets: Vec<String> = t.lines().take(16).map(str::to_string).collect();
        let _ = LocorefConfig::default().with_overrides(&sets);
    }
}

/// A plan file (`locoref reproduce --plan`).
pub fn plan_file(data: &[u8]) {
    if let Some(t) = text(data) {
        let _ = crate::plan::schema::Plan::parse(t);
    }
}

/// A results file (`results.json` of an eval folder, `locoref report`, `--compare`), with the
/// summary, CSV and report computed from it when it loads.
pub fn results_json(data: &[u8]) {
    let Some(t) = text(data) else {
        return;
    };
    let path = Path::new("fuzz/results.json");
    match locoref_eval::report::parse_results_json(t, Some(path)) {
        Ok(set) => {
            let _ = locoref_eval::report::results_json(&set);
            let _ = locoref_eval::report::results_csv(&set);
        }
        Err(e) => must_name(path, &e.to_string()),
    }
}

/// A cheap runner: an episode survives when its seed and the magnitude say so.
struct SeedRunner;

impl EpisodeRunner for SeedRunner {
    fn run(&self, cell: &CellSpec, episode_seed: u64) -> EpisodeOutcome {
        let survived = (episode_seed % 7) as f64 > cell.magnitude;
        EpisodeOutcome {
            survived,
            fall_reason: (!survived).then(|| "roll".to_string()),
            fall_time: (!survived).then_some(2.0),
            recovery: None,
        }
    }
}

/// The tiny grid the cache targets run: 2 directions × 2 magnitudes × 4 episodes.
pub fn fuzz_grid() -> GridSpec {
    GridSpec {
        directions: vec![Direction::Forward, Direction::Left],
        magnitudes: vec![1.0, 2.0],
        episodes_per_cell: 4,
        include_undisturbed: false,
        extension: None,
    }
}

/// Instance name of the cache targets.
const INSTANCE: &str = "seed0";

/// A cell-cache file of an eval folder (`<out>/cache/<instance>__<cell>.json`, also what
/// `--merge` copies in): the bytes as the first cell's cache; the grid then resumes over it.
pub fn cell_cache(data: &[u8]) {
    let dir = scratch("cache");
    let grid = fuzz_grid();
    let cell = grid.grid_cells()[0];
    let path = cache_path(&dir, INSTANCE, &cell);
    std::fs::write(&path, data).expect("scratch write");
    if let Err(e) = run_grid(&SeedRunner, &grid, INSTANCE, 0, &dir, 1, |_, _| {}) {
        must_name(&path, &e.to_string());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A shard's share of a cell (`<out>/cache/shards/…__shard-K-of-N.json`, what Ray shards and
/// `--merge` bring): the bytes as shard 0 of 2 of the first cell, shard 1 a correct share, then
/// the merge.
pub fn shard_merge(data: &[u8]) {
    let dir = scratch("shards");
    let grid = fuzz_grid();
    let cell = grid.grid_cells()[0];
    let one = Shard::new(1, 2).expect("shard 1/2");
    // shard 1's shares of every cell, written by the library
    let _ = run_grid_shard(
        &SeedRunner,
        &grid,
        INSTANCE,
        0,
        &dir,
        1,
        Some(one),
        |_, _| {},
    );
    let path = shard_path(&dir, INSTANCE, &cell, Shard::new(0, 2).expect("shard 0/2"));
    std::fs::write(&path, data).expect("scratch write");
    let r = run_grid_shard(
        &SeedRunner,
        &grid,
        INSTANCE,
        0,
        &dir,
        1,
        Some(one),
        |_, _| {},
    );
    if let Err(e) = r {
        let msg = e.to_string();
        if !matches!(e, locoref_eval::EvalError::ShardPending { .. }) {
            must_name(&path, &msg);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The bytes split at the first `\n----\n` into two files' contents (the second empty when
/// there is no separator).
fn split2(data: &[u8]) -> (&[u8], &[u8]) {
    let sep = b"\n----\n";
    match data.windows(sep.len()).position(|w| w == sep) {
        Some(k) => (&data[..k], &data[k + sep.len()..]),
        None => (data, &[]),
    }
}

/// `locoref replay --from-eval DIR --cell … --episode …`: the bytes as the folder's
/// `results.json` and (after a `\n----\n` line) its `eval-setup.json`, resolved to the episode
/// and controller to replay (everything it reads before it simulates).
pub fn replay_from_eval(data: &[u8]) {
    let dir = scratch("eval");
    let (results, setup) = split2(data);
    let results_path = dir.join(locoref_eval::report::RESULTS_FILE);
    let setup_path = dir.join(locoref_eval::job::SETUP_FILE);
    std::fs::write(&results_path, results).expect("scratch write");
    if setup.is_empty() {
        let _ = std::fs::remove_file(&setup_path);
    } else {
        std::fs::write(&setup_path, setup).expect("scratch write");
    }
    // the cell and episode come from the bytes too, so that they can name one that exists
    let cell = ["left:1.0", "forward:2", "undisturbed", "backward:0.5"][data.len() % 4];
    let args = crate::replay::ReplayArgs {
        run: crate::EpisodeOptions::default(),
        from_eval: Some(dir.clone()),
        cell: Some(cell.to_string()),
        episode: Some((data.len() % 5) as u32),
        instance: None,
        failures: None,
        out: None,
        trajectory: None,
        json: None,
        go2_log: None,
    };
    if let Err(e) = crate::replay::resolve_from_eval(&args, &dir) {
        // the refusal names the folder (or a file inside it), or the argument it concerns
        let shown = dir.display().to_string();
        let names_setting = matches!(
            e,
            locoref_eval::EvalError::InvalidArgument {
                name: "cell" | "episode",
                ..
            }
        );
        assert!(
            names_setting || e.to_string().contains(&shown),
            "a refusal of {shown} names neither it nor the argument: {e}"
        );
    }
}

/// One DeployStack per thread (the shipped structured policy over the backbone).
struct DeployFixture {
    stack: locoref_deploy::DeployStack,
}

thread_local! {
    static DEPLOY: RefCell<Option<DeployFixture>> = const { RefCell::new(None) };
}

/// Values per step: quaternion 4, gyro 3, accelerometer 3, q 12, qd 12, command 3, feet 4.
const VALUES_PER_STEP: usize = 41;

/// The readings a stack standing still would get, in step order (see [`VALUES_PER_STEP`]).
fn standing_values() -> [f64; VALUES_PER_STEP] {
    let mut v = [0.0; VALUES_PER_STEP];
    v[0] = 1.0; // quaternion w
    v[9] = locoref_control::types::GRAVITY;
    let stand = [0.0, 0.9, -1.8];
    for leg in 0..4 {
        for k in 0..3 {
            v[10 + 3 * leg + k] = stand[k];
        }
    }
    for f in &mut v[37..] {
        *f = 40.0;
    }
    v
}

/// `DeployStack.step` from Python: any f64 in every reading (NaN, infinities, subnormals,
/// huge values), foot forces present or not, a reset now and then. The bytes give up to 32
/// steps; a step's first byte picks raw f64 bit patterns (odd) or offsets from a standing
/// reading (even).
pub fn deploy_readings(data: &[u8]) {
    DEPLOY.with(|cell| {
        let mut slot = cell.borrow_mut();
        let fixture = slot.get_or_insert_with(|| {
            let model = Go2Model::load_default().expect("the Go2 model loads");
            let controller =
                crate::ControllerRef::parse_accepting("proposed", crate::RefForm::EPISODE)
                    .expect("the shipped policy");
            DeployFixture {
                stack: crate::episode::deploy_stack(&model, &controller, None, &[])
                    .expect("the deploy stack builds"),
            }
        });
        let stack = &mut fixture.stack;
        stack.reset();
        let base = standing_values();
        for chunk in data.chunks(1 + VALUES_PER_STEP * 8).take(32) {
            let (mode, rest) = chunk.split_first().unwrap_or((&0, &[]));
            let mut v = base;
            for (k, b) in rest.chunks(8).enumerate().take(VALUES_PER_STEP) {
                let mut w = [0u8; 8];
                w[..b.len()].copy_from_slice(b);
                v[k] = if mode % 2 == 1 {
                    f64::from_le_bytes(w)
                } else {
                    base[k] + f64::from(i16::from_le_bytes([w[0], w[1]])) / 1000.0
                };
            }
            if mode % 17 == 16 {
                stack.reset();
            }
            let readings = SensorReadings {
                imu_quat_wb: nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    v[0], v[1], v[2], v[3],
                )),
                gyro_b: nalgebra::Vector3::new(v[4], v[5], v[6]),
                accel_b: nalgebra::Vector3::new(v[7], v[8], v[9]),
                q: v[10..22].try_into().expect("12 values"),
                qd: v[22..34].try_into().expect("12 values"),
                foot_force: (mode & 2 == 2).then(|| v[37..41].try_into().expect("4 values")),
            };
            let command = Command {
                vx: v[34],
                vy: v[35],
                yaw_rate: v[36],
            };
            let out = *stack.step(&readings, &command);
            if stack.status() == locoref_deploy::StepStatus::Controlled {
                // the stack either controls with finite commands or falls back to damping
                let finite = out.kp.iter().chain(&out.kd).all(|x| x.is_finite());
                assert!(finite, "gains are configuration values: {out:?}");
            }
        }
    });
}

/// A small but complete checkpoint (4 → 8 → 3 actor, an `extra.` tensor, a stored config), so
/// that mutations reach past the header quickly.
pub fn small_checkpoint() -> Vec<u8> {
    let (actor_sizes, critic_sizes) = (vec![4, 8, 3], vec![4, 6, 1]);
    let count = |s: &[usize]| -> usize { s.windows(2).map(|w| w[0] * w[1] + w[1]).sum() };
    let mut normalizer = locoref_rl::RunningMeanStd::new(4, 5.0);
    normalizer.update(&[0.1, 0.2, 0.3, 0.4, 1.0, -2.0, 3.5, 0.7]);
    let config = serde_json::to_value(LocorefConfig::default()).expect("the default config");
    Checkpoint {
        actor_params: (0..count(&actor_sizes)).map(|k| k as f32 * 0.01).collect(),
        critic_params: (0..count(&critic_sizes))
            .map(|k| k as f32 * -0.02)
            .collect(),
        log_std: vec![-1.0; 3],
        actor_sizes,
        critic_sizes,
        normalizer,
        metadata: serde_json::json!({"iteration": 3, "seed": 0, "config": config}),
        extra: [("adam.m".to_string(), vec![0.5, -1.0])]
            .into_iter()
            .collect(),
        activation: locoref_rl::Activation::Elu,
        action_bound: 1.0,
    }
    .to_bytes()
    .expect("the small checkpoint saves")
}

/// Files of a tiny evaluation, written by the library itself: (results.json, the first
/// cell's cache file, shard 0 of 2 of that cell, eval-setup.json).
pub fn small_eval_files() -> (Vec<u8>, Vec<u8>, Vec<u8>, Vec<u8>) {
    let dir = scratch("seed-eval");
    let grid = fuzz_grid();
    let cell = grid.grid_cells()[0];
    let inst = run_grid(
        &SeedRunner,
        &grid,
        INSTANCE,
        0,
        &dir.join("cache"),
        1,
        |_, _| {},
    )
    .expect("the tiny grid runs");
    let set = locoref_eval::ResultSet::new("backbone".to_string(), vec![inst]);
    let results = locoref_eval::report::results_json(&set).expect("results serialise");
    let cache = std::fs::read(cache_path(&dir.join("cache"), INSTANCE, &cell)).expect("cache");
    let shards = dir.join("shards");
    let zero = Shard::new(0, 2).expect("shard 0/2");
    let _ = run_grid_shard(
        &SeedRunner,
        &grid,
        INSTANCE,
        0,
        &shards,
        1,
        Some(zero),
        |_, _| {},
    );
    let shard = std::fs::read(shard_path(&shards, INSTANCE, &cell, zero)).expect("shard");
    let setup = locoref_eval::job::EvalSetup {
        format: "locoref-eval-setup-v1".into(),
        instances: vec![locoref_eval::job::InstanceSetup {
            instance: INSTANCE.into(),
            controller: "backbone".into(),
            fingerprint: "backbone config 0".into(),
            config: LocorefConfig::default(),
        }],
    };
    let setup = serde_json::to_vec_pretty(&setup).expect("setup serialises");
    let _ = std::fs::remove_dir_all(&dir);
    (results.into_bytes(), cache, shard, setup)
}

/// Seed inputs of fuzz target `target`: the repository's own files (under `repo`, the
/// workspace root) where it has them and small ones written by the library.
pub fn seeds(target: &str, repo: &Path) -> Vec<Vec<u8>> {
    let files = |dir: &str, ext: &str| -> Vec<Vec<u8>> {
        let mut paths: Vec<PathBuf> = std::fs::read_dir(repo.join(dir))
            .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        paths.retain(|p| p.extension().is_some_and(|x| x == ext));
        paths.sort();
        paths.iter().filter_map(|p| std::fs::read(p).ok()).collect()
    };
    let is_plan = |b: &Vec<u8>| b.windows(7).any(|w| w == b"[[job]]");
    match target {
        "checkpoint" | "onnx_export" => {
            let mut v = vec![small_checkpoint()];
            v.extend(files("assets/policies", "safetensors").into_iter().take(1));
            v
        }
        "config_toml" => files("configs", "toml")
            .into_iter()
            .filter(|b| !is_plan(b))
            .collect(),
        "plan_file" => files("configs", "toml")
            .into_iter()
            .filter(is_plan)
            .collect(),
        "set_overrides" => vec![
            b"train.recipe=rsl_rl\ntrain.value_coef=1.0".to_vec(),
            b"env.ablations=[\"force\"]\nphysics.foot_condim=3".to_vec(),
            b"train.init_from=assets/policies/proposed-s0.safetensors".to_vec(),
            b"env.disturbance.mode=\"force\"\ntrain.keep_checkpoints = 2".to_vec(),
            b"controller.gait.duty=0.6\nenv.driver=\"joint\"".to_vec(),
        ],
        "results_json" => {
            let mut v = vec![small_eval_files().0];
            v.extend(
                ["reproduction/proposed-s0-grid/results.json"]
                    .iter()
                    .filter_map(|p| std::fs::read(repo.join(p)).ok()),
            );
            v
        }
        "cell_cache" => vec![small_eval_files().1],
        "shard_merge" => vec![small_eval_files().2],
        "replay_from_eval" => {
            let (results, _, _, setup) = small_eval_files();
            let mut both = results.clone();
            both.extend_from_slice(b"\n----\n");
            both.extend_from_slice(&setup);
            vec![results, both]
        }
        "deploy_readings" => {
            // standing readings (even mode bytes: offsets from them) and raw bit patterns
            let mut calm = Vec::new();
            let mut raw = Vec::new();
            for step in 0..8u8 {
                calm.push(2 * step);
                calm.extend(std::iter::repeat_n(0u8, VALUES_PER_STEP * 8));
                raw.push(2 * step + 1);
                for x in standing_values() {
                    raw.extend_from_slice(&x.to_le_bytes());
                }
            }
            vec![calm, raw]
        }
        _ => Vec::new(),
    }
}
