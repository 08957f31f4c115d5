//! The trainer against the build before the update's kernels changed (issue 25): two
//! iterations of each recipe from the same seed, compared with figures that build wrote to
//! `tests/data/previous-build.json`.
//!
//! - The paper recipe (tanh) must be bit-identical: every metric and every parameter (by
//!   hash). Its GEMM calls are unchanged and its elementwise kernels run the same IEEE
//!   operations, so a plan job resumed on this build continues exactly as it would have.
//! - The joint-space recipe (ELU) now evaluates `eˣ − 1` with a polynomial instead of libm's
//!   `expm1f` (absolute error < 1.2e-7), so it agrees within a stated tolerance: metrics within
//!   1e-4 relative (+1e-6 absolute), parameters within 1e-4 relative (+1e-5 absolute).
//!
//! `LOCOREF_WRITE_PREVIOUS_BUILD=1` rewrites the file (run it on the build to compare against).

use locoref_model::Go2Model;
use locoref_rl::{LocorefConfig, Trainer};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Timing figures, which no two runs share.
const TIMING_KEYS: &[&str] = &[
    "rollout_s",
    "update_s",
    "env_fps",
    "rollout_policy_s",
    "update_gflops",
];

fn data_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/previous-build.json")
}

fn fnv64(v: &[f32]) -> String {
    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    format!("{:016x}", locoref_io::fnv1a64(&bytes))
}

/// The paper's networks and recipe at a few hundred transitions.
fn paper() -> LocorefConfig {
    LocorefConfig::default()
        .with_overrides(&[
            "train.envs=8".into(),
            "train.rollout_steps=64".into(),
            "train.minibatch=128".into(),
            "train.epochs=2".into(),
            "train.total_transitions=1024".into(),
            "train.threads=2".into(),
        ])
        .unwrap()
}

/// configs/jointspace.toml's networks and recipe at a few hundred transitions.
fn joint() -> LocorefConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/jointspace.toml");
    LocorefConfig::load(&path)
        .unwrap()
        .with_overrides(&[
            "train.envs=16".into(),
            "train.rollout_steps=16".into(),
            "train.epochs=2".into(),
            "train.total_transitions=512".into(),
            "train.threads=2".into(),
        ])
        .unwrap()
}

/// Two iterations from seed 11: the metrics without timings, and the final parameters.
fn two_iterations(model: &Go2Model, cfg: &LocorefConfig) -> (Vec<Value>, [Vec<f32>; 3]) {
    let mut t = Trainer::new(model, cfg, 11).unwrap();
    let mut metrics = Vec::new();
    for _ in 0..2 {
        let mut v = serde_json::to_value(t.iterate().unwrap()).unwrap();
        for k in TIMING_KEYS {
            v.as_object_mut().unwrap().remove(*k);
        }
        metrics.push(v);
    }
    let ck = t.checkpoint(Value::Null);
    (metrics, [ck.actor_params, ck.critic_params, ck.log_std])
}

/// `a` within `rel`·|b| + `abs` of `b`, recursively; keys of `b` absent from `a` fail.
fn close(path: &str, a: &Value, b: &Value, rel: f64, abs: f64) -> Result<(), String> {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            if (x - y).abs() <= rel * y.abs() + abs {
                Ok(())
            } else {
                Err(format!("{path}: {x} vs previous {y}"))
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .try_for_each(|(i, (x, y))| close(&format!("{path}[{i}]"), x, y, rel, abs)),
        (Value::Object(x), Value::Object(y)) => y.iter().try_for_each(|(k, yv)| match x.get(k) {
            Some(xv) => close(&format!("{path}.{k}"), xv, yv, rel, abs),
            None => Err(format!("{path}.{k} missing")),
        }),
        _ if a == b => Ok(()),
        _ => Err(format!("{path}: {a} vs previous {b}")),
    }
}

#[test]
fn two_iterations_match_the_previous_build() {
    let model = Go2Model::load_default().unwrap();
    let (pm, pp) = two_iterations(&model, &paper());
    let (jm, jp) = two_iterations(&model, &joint());
    let now = json!({
        "paper": {
            "metrics": pm,
            "params_fnv64": pp.iter().map(|p| fnv64(p)).collect::<Vec<_>>(),
        },
        "joint": {
            "metrics": jm,
            // every 97th parameter: a sample through all layers
            "actor_params": jp[0].iter().step_by(97).collect::<Vec<_>>(),
            "critic_params": jp[1].iter().step_by(97).collect::<Vec<_>>(),
            "log_std": jp[2],
        },
    });
    if std::env::var_os("LOCOREF_WRITE_PREVIOUS_BUILD").is_some() {
        std::fs::create_dir_all(data_path().parent().unwrap()).unwrap();
        let text = serde_json::to_string(&now).unwrap() + "\n";
        std::fs::write(data_path(), text).unwrap();
        return;
    }
    let text = std::fs::read_to_string(data_path()).expect("tests/data/previous-build.json");
    let prev: Value = serde_json::from_str(&text).unwrap();
    // the paper recipe: bit for bit
    close("paper", &now["paper"], &prev["paper"], 0.0, 0.0).unwrap();
    // the joint-space recipe: within the tolerance of the new expm1
    close(
        "joint.metrics",
        &now["joint"]["metrics"],
        &prev["joint"]["metrics"],
        1e-4,
        1e-6,
    )
    .unwrap();
    for k in ["actor_params", "critic_params", "log_std"] {
        close(k, &now["joint"][k], &prev["joint"][k], 1e-4, 1e-5).unwrap();
    }
}
