//! The ONNX export against `Policy::act`, run by an independent ONNX runtime (tract): the
//! shipped tanh policy (54 → 25) and an ELU joint-space-shaped checkpoint (48 → 12) with
//! random parameters, on observations beyond the normalizer's clip, at batch sizes 1 and
//! more; the metadata; and the export's errors.

use locoref_rl::onnx::{export_policy, ExportError, IR_VERSION};
use locoref_rl::{Activation, Checkpoint, LocorefConfig, Mlp, Network, Policy, RunningMeanStd};
use locoref_test_support::tempdir::fresh_pid_dir;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use tract_onnx::prelude::*;

/// The parity bound on actions (absolute).
const TOL: f32 = 1e-5;

fn shipped_policy() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/policies/proposed-s0.safetensors")
}

/// Raw observations whose normalized values span ±1.6 × the clip: `mean + z·σ·clip`, z
/// uniform in [−1.6, 1.6], so about a third of the entries are clamped.
fn observations(ck: &Checkpoint, rows: usize, seed: u64) -> Vec<f32> {
    let n = &ck.normalizer;
    let var = n.variance();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut obs = Vec::with_capacity(rows * n.dim());
    for _ in 0..rows {
        for (m, v) in n.mean.iter().zip(&var) {
            let z: f64 = rng.random_range(-1.6..1.6);
            obs.push((m + z * (v + n.eps).sqrt() * n.clip as f64) as f32);
        }
    }
    obs
}

/// The fraction of normalized entries beyond the clip (the clamp is exercised).
fn clamped_fraction(ck: &Checkpoint, obs: &[f32]) -> f64 {
    let n = &ck.normalizer;
    let var = n.variance();
    let beyond = obs
        .chunks_exact(n.dim())
        .flat_map(|r| r.iter().enumerate())
        .filter(|(j, &x)| {
            ((x as f64 - n.mean[*j]) / (var[*j] + n.eps).sqrt()).abs() > n.clip as f64
        })
        .count();
    beyond as f64 / obs.len() as f64
}

/// Actions of the ONNX model at `path` for `rows` observations (the batch dimension left
/// symbolic in the model, as written).
fn onnx_act(path: &Path, obs: &[f32], rows: usize) -> TractResult<Vec<f32>> {
    let model = tract_onnx::onnx()
        .model_for_path(path)?
        .into_optimized()?
        .into_runnable()?;
    let dim = obs.len() / rows;
    let input = Tensor::from_shape(&[rows, dim], obs)?;
    let out = model.run(tvec!(input.into()))?;
    let a = out[0].to_plain_array_view::<f32>()?;
    assert_eq!(a.shape()[0], rows);
    Ok(a.iter().copied().collect())
}

/// Max |ONNX − Policy::act| over batches of 1 and `big` rows; asserts ≤ TOL and returns it.
fn parity(ck: &Checkpoint, path: &Path, big: usize, label: &str) -> f32 {
    let mut policy = Policy::from_checkpoint(ck, big).unwrap();
    let mut worst = 0.0f32;
    for (rows, seed) in [(1, 11), (1, 12), (big, 13)] {
        let obs = observations(ck, rows, seed);
        let frac = clamped_fraction(ck, &obs);
        assert!(
            frac > 0.2,
            "{label}: only {frac} of the entries are clamped"
        );
        let mut want = vec![0.0f32; rows * policy.act_dim()];
        policy.act(&obs, &mut want);
        let got = onnx_act(path, &obs, rows).unwrap();
        assert_eq!(got.len(), want.len());
        let err = got
            .iter()
            .zip(&want)
            .map(|(g, w)| (g - w).abs())
            .fold(0.0f32, f32::max);
        println!("{label}: batch {rows}: max |onnx − act| = {err:.3e} (clamped {frac:.2})");
        assert!(err <= TOL, "{label}: batch {rows}: max error {err} > {TOL}");
        worst = worst.max(err);
    }
    worst
}

/// The value of a scalar tensor.
fn scalar<T: Datum + Clone>(t: &Tensor) -> T {
    t.to_plain_array_view::<T>()
        .unwrap()
        .iter()
        .next()
        .unwrap()
        .clone()
}

fn property(model: &InferenceModel, key: &str) -> Option<String> {
    model
        .properties
        .get(&format!("onnx.metadata_props.{key}"))
        .map(|t| scalar::<String>(t))
}

#[test]
fn shipped_tanh_policy_matches_policy_act() {
    let dir = fresh_pid_dir("locoref-onnx-tanh");
    let out = dir.join("proposed.onnx");
    let exported = export_policy(&shipped_policy(), &out).unwrap();
    assert_eq!((exported.obs_dim(), exported.act_dim()), (54, 25));
    let ck = Checkpoint::load(&shipped_policy()).unwrap();
    assert_eq!(ck.activation, Activation::Tanh);
    let err = parity(&ck, &out, 64, "proposed-s0 (tanh)");
    println!("proposed-s0 (tanh): worst {err:.3e}");

    let model = tract_onnx::onnx().model_for_path(&out).unwrap();
    let p = |k| property(&model, k);
    assert_eq!(p("obs_dim").as_deref(), Some("54"));
    assert_eq!(p("act_dim").as_deref(), Some("25"));
    assert_eq!(p("action_bound").as_deref(), Some("1"));
    assert_eq!(p("activation").as_deref(), Some("tanh"));
    assert_eq!(p("actor_sizes").as_deref(), Some("54,256,128,25"));
    assert_eq!(p("transitions").as_deref(), Some("85065728"));
    assert_eq!(p("recipe").as_deref(), Some("sb3"));
    assert_eq!(p("driver").as_deref(), Some("structured"));
    assert_eq!(p("source").as_deref(), Some("proposed-s0.safetensors"));
    let obs: serde_json::Value = serde_json::from_str(&p("observation_layout").unwrap()).unwrap();
    assert_eq!(obs[0]["name"], "commanded_vx");
    assert_eq!(obs.as_array().unwrap().len(), 10);
    let act: Vec<String> = serde_json::from_str(&p("action_layout").unwrap()).unwrap();
    assert_eq!(act.len(), 25);
    assert_eq!(act[5], "FR force f_z");
    let props = &model.properties;
    assert_eq!(scalar::<String>(&props["onnx.producer_name"]), "locoref");
    assert_eq!(scalar::<i64>(&props["onnx.ir_version"]), IR_VERSION);
    // only the temp file's rename put the model there
    let names: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(names.len(), 1, "temp file left behind");
    std::fs::remove_dir_all(&dir).ok();
}

/// The ELU checkpoint's weights are the default init's times this.
const WEIGHT_SCALE: f32 = 1.5;
/// The ELU checkpoint's action bound.
const ELU_BOUND: f32 = 1.0;

/// A joint-space-shaped checkpoint (the recipe's 48 → 512 → 256 → 128 → 12 ELU actor) with
/// random parameters, fitted normalizer statistics and an action bound that clips some
/// actions.
fn elu_checkpoint() -> Checkpoint {
    let cfg = LocorefConfig::jointspace_recipe();
    let actor_sizes = vec![48, 512, 256, 128, 12];
    let critic_sizes = vec![48, 8, 1];
    let mut actor = Mlp::new(&actor_sizes, 1, 7);
    // somewhat larger weights than the default init, so the outputs reach the bound
    for p in actor.params_mut() {
        *p *= WEIGHT_SCALE;
    }
    let mut normalizer = RunningMeanStd::new(48, 5.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let batch: Vec<f32> = (0..48 * 200)
        .map(|k| rng.random_range(-1.0..1.0) * (1.0 + (k % 48) as f32 * 0.1) + (k % 7) as f32)
        .collect();
    normalizer.update(&batch);
    Checkpoint {
        actor_params: actor.params().to_vec(),
        critic_params: Mlp::new(&critic_sizes, 1, 8).params().to_vec(),
        log_std: vec![0.0; 12],
        actor_sizes,
        critic_sizes,
        normalizer,
        metadata: serde_json::json!({"transitions": 98304, "seed": 4, "config": cfg}),
        extra: Default::default(),
        activation: Activation::Elu,
        action_bound: ELU_BOUND,
    }
}

#[test]
fn elu_joint_space_checkpoint_matches_policy_act() {
    let dir = fresh_pid_dir("locoref-onnx-elu");
    let ck_path = dir.join("joint.safetensors");
    let ck = elu_checkpoint();
    ck.save(&ck_path).unwrap();
    let out = dir.join("joint.onnx");
    let exported = export_policy(&ck_path, &out).unwrap();
    assert_eq!(exported.activation, Activation::Elu);
    let err = parity(&ck, &out, 33, "joint-space (elu)");
    println!("joint-space (elu): worst {err:.3e}");
    // the bound is exercised: some actions sit on it
    let mut policy = Policy::from_checkpoint(&ck, 33).unwrap();
    let obs = observations(&ck, 33, 13);
    let mut a = vec![0.0; 33 * 12];
    policy.act(&obs, &mut a);
    let on_bound = a.iter().filter(|x| x.abs() == ELU_BOUND).count();
    let mut unbounded = ck.clone();
    unbounded.action_bound = f32::MAX;
    let mut raw = vec![0.0; 33 * 12];
    Policy::from_checkpoint(&unbounded, 33)
        .unwrap()
        .act(&obs, &mut raw);
    let peak = raw.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    println!(
        "joint-space (elu): {on_bound} of {} actions on the bound {ELU_BOUND}, max |mean action| {peak}",
        a.len()
    );
    assert!(on_bound > 0, "no action reaches the bound");

    let model = tract_onnx::onnx().model_for_path(&out).unwrap();
    let p = |k| property(&model, k);
    assert_eq!(p("obs_dim").as_deref(), Some("48"));
    assert_eq!(p("act_dim").as_deref(), Some("12"));
    assert_eq!(
        p("action_bound").as_deref(),
        Some(ELU_BOUND.to_string().as_str())
    );
    assert_eq!(p("obs_clip").as_deref(), Some("5"));
    assert_eq!(p("activation").as_deref(), Some("elu"));
    assert_eq!(p("recipe").as_deref(), Some("rsl_rl"));
    assert_eq!(p("driver").as_deref(), Some("joint"));
    assert_eq!(p("transitions").as_deref(), Some("98304"));
    let act: Vec<String> = serde_json::from_str(&p("action_layout").unwrap()).unwrap();
    assert_eq!(act[0], "FR hip position offset");
    assert_eq!(act[11], "HL calf position offset");
    let obs: serde_json::Value = serde_json::from_str(&p("observation_layout").unwrap()).unwrap();
    assert_eq!(obs[6]["name"], "last_actions");
    assert_eq!(obs[6]["start"], 36);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn export_errors_name_what_was_wrong() {
    let dir = fresh_pid_dir("locoref-onnx-errors");
    let out = dir.join("p.onnx");
    let missing = dir.join("missing.safetensors");
    let e = export_policy(&missing, &out).unwrap_err();
    assert!(matches!(e, ExportError::Checkpoint { .. }), "{e}");
    assert!(e.to_string().contains("missing.safetensors"), "{e}");

    let corrupt = dir.join("corrupt.safetensors");
    let bytes = std::fs::read(shipped_policy()).unwrap();
    std::fs::write(&corrupt, &bytes[..bytes.len() / 2]).unwrap();
    let e = export_policy(&corrupt, &out).unwrap_err().to_string();
    assert!(
        e.contains("corrupt.safetensors") && e.contains("truncated or corrupt"),
        "{e}"
    );

    let unwritable = dir.join("no-such-folder").join("p.onnx");
    let e = export_policy(&shipped_policy(), &unwritable).unwrap_err();
    assert!(matches!(e, ExportError::Write { .. }), "{e}");
    assert!(e.to_string().contains("no-such-folder/p.onnx"), "{e}");
    // a folder in the way: the rename fails, the temp file is removed
    std::fs::create_dir(dir.join("taken.onnx")).unwrap();
    let e = export_policy(&shipped_policy(), &dir.join("taken.onnx")).unwrap_err();
    assert!(e.to_string().contains("taken.onnx"), "{e}");
    assert!(!out.exists());
    let left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "temp files left: {left:?}");
    std::fs::remove_dir_all(&dir).ok();
}
