//! Checkpoints: actor / critic parameters and log-std as safetensors F32 tensors,
//! with layer sizes, the observation normalizer and free-form metadata stored as
//! JSON under the safetensors `__metadata__` key `locoref`. Writes are atomic
//! (temp file in the same directory, fsync, rename).

use crate::mlp::Activation;
use crate::normalize::RunningMeanStd;
use safetensors::{tensor::TensorView, Dtype, SafeTensors};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// Checkpoint format version written into the metadata.
pub const FORMAT_VERSION: u32 = 1;
const META_KEY: &str = "locoref";
const EXTRA_PREFIX: &str = "extra.";

/// Everything needed to resume training or run the policy.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// Actor layer widths (obs, hidden…, act).
    pub actor_sizes: Vec<usize>,
    /// Critic layer widths (obs, hidden…, 1).
    pub critic_sizes: Vec<usize>,
    /// Flat actor parameters (layout of [`crate::Mlp`]).
    pub actor_params: Vec<f32>,
    /// Flat critic parameters (layout of [`crate::Mlp`]).
    pub critic_params: Vec<f32>,
    /// Raw log-std parameters, one per action dimension.
    pub log_std: Vec<f32>,
    /// Observation normalizer statistics.
    pub normalizer: RunningMeanStd,
    /// Free-form metadata (iteration, learning rate, config, …).
    pub metadata: serde_json::Value,
    /// Further named F32 tensors (e.g. optimizer moments for resuming), stored as `extra.NAME`.
    pub extra: std::collections::BTreeMap<String, Vec<f32>>,
    /// Hidden-layer nonlinearity of actor and critic (tanh in checkpoints that predate it).
    pub activation: Activation,
    /// The deterministic action is clipped to ± this at evaluation (the environment's action
    /// box: 1 for the structured action, the recipe's `clip_actions` for joint offsets).
    pub action_bound: f32,
}

/// Why a checkpoint could not be saved or loaded.
#[derive(Debug)]
pub enum CheckpointError {
    /// Filesystem error.
    Io(std::io::Error),
    /// Not a readable safetensors file (e.g. truncated or corrupt).
    Format(String),
    /// A required tensor is absent.
    MissingTensor(String),
    /// A tensor or component has the wrong dtype / shape / dimension.
    Dimension(String),
    /// The JSON metadata is missing or invalid.
    Metadata(String),
}

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckpointError::Io(e) => write!(f, "checkpoint I/O error: {e}"),
            CheckpointError::Format(s) => write!(f, "checkpoint format error: {s}"),
            CheckpointError::MissingTensor(s) => write!(f, "checkpoint is missing tensor `{s}`"),
            CheckpointError::Dimension(s) => write!(f, "checkpoint dimension mismatch: {s}"),
            CheckpointError::Metadata(s) => write!(f, "checkpoint metadata error: {s}"),
        }
    }
}

impl std::error::Error for CheckpointError {}

impl From<std::io::Error> for CheckpointError {
    fn from(e: std::io::Error) -> Self {
        CheckpointError::Io(e)
    }
}

#[derive(Serialize, Deserialize)]
struct Meta {
    format_version: u32,
    actor_sizes: Vec<usize>,
    critic_sizes: Vec<usize>,
    normalizer: RunningMeanStd,
    user: serde_json::Value,
    #[serde(default)]
    activation: Activation,
    #[serde(default = "unit_bound")]
    action_bound: f32,
}

fn unit_bound() -> f32 {
    1.0
}

fn mlp_param_count(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn build_map<M: Default + Extend<(String, String)>>(k: &str, v: String) -> M {
    let mut m = M::default();
    m.extend([(k.to_string(), v)]);
    m
}

fn read_f32(st: &SafeTensors<'_>, name: &str, len: usize) -> Result<Vec<f32>, CheckpointError> {
    let t = st
        .tensor(name)
        .map_err(|_| CheckpointError::MissingTensor(name.to_string()))?;
    if t.dtype() != Dtype::F32 {
        return Err(CheckpointError::Dimension(format!(
            "`{name}` has dtype {:?}, expected F32",
            t.dtype()
        )));
    }
    if t.shape() != [len] {
        return Err(CheckpointError::Dimension(format!(
            "`{name}` has shape {:?}, expected [{len}]",
            t.shape()
        )));
    }
    Ok(t.data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

impl Checkpoint {
    /// Check internal consistency: parameter counts match layer sizes, log-std and
    /// normalizer dimensions match the actor's output / input.
    pub fn validate(&self) -> Result<(), CheckpointError> {
        let dim = |s: String| Err(CheckpointError::Dimension(s));
        if self.actor_sizes.len() < 2 || self.critic_sizes.len() < 2 {
            return dim("actor and critic need at least two layer sizes".into());
        }
        let (na, nc) = (
            mlp_param_count(&self.actor_sizes),
            mlp_param_count(&self.critic_sizes),
        );
        if self.actor_params.len() != na {
            return dim(format!(
                "actor has {} params, sizes {:?} need {na}",
                self.actor_params.len(),
                self.actor_sizes
            ));
        }
        if self.critic_params.len() != nc {
            return dim(format!(
                "critic has {} params, sizes {:?} need {nc}",
                self.critic_params.len(),
                self.critic_sizes
            ));
        }
        let act = *self.actor_sizes.last().unwrap();
        if self.log_std.len() != act {
            return dim(format!(
                "log_std has {} entries, actor outputs {act}",
                self.log_std.len()
            ));
        }
        if self.critic_sizes[0] != self.actor_sizes[0] || *self.critic_sizes.last().unwrap() != 1 {
            return dim(format!(
                "critic sizes {:?} incompatible with actor {:?}",
                self.critic_sizes, self.actor_sizes
            ));
        }
        if self.normalizer.dim() != self.actor_sizes[0] {
            return dim(format!(
                "normalizer has dim {}, actor input is {}",
                self.normalizer.dim(),
                self.actor_sizes[0]
            ));
        }
        Ok(())
    }

    /// Check that the checkpoint fits an `obs_dim` → `act_dim` policy.
    pub fn expect_dims(&self, obs_dim: usize, act_dim: usize) -> Result<(), CheckpointError> {
        let (o, a) = (self.actor_sizes[0], *self.actor_sizes.last().unwrap());
        if o != obs_dim || a != act_dim {
            return Err(CheckpointError::Dimension(format!(
                "checkpoint policy is {o} → {a}, expected {obs_dim} → {act_dim}"
            )));
        }
        Ok(())
    }

    /// Serialize to safetensors bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, CheckpointError> {
        self.validate()?;
        let meta = Meta {
            format_version: FORMAT_VERSION,
            actor_sizes: self.actor_sizes.clone(),
            critic_sizes: self.critic_sizes.clone(),
            normalizer: self.normalizer.clone(),
            user: self.metadata.clone(),
            activation: self.activation,
            action_bound: self.action_bound,
        };
        let meta =
            serde_json::to_string(&meta).map_err(|e| CheckpointError::Metadata(e.to_string()))?;
        let mut bufs = vec![
            ("actor".to_string(), f32_bytes(&self.actor_params)),
            ("critic".to_string(), f32_bytes(&self.critic_params)),
            ("log_std".to_string(), f32_bytes(&self.log_std)),
        ];
        for (name, v) in &self.extra {
            bufs.push((format!("{EXTRA_PREFIX}{name}"), f32_bytes(v)));
        }
        let mut views = Vec::with_capacity(bufs.len());
        for (name, b) in &bufs {
            let v = TensorView::new(Dtype::F32, vec![b.len() / 4], b)
                .map_err(|e| CheckpointError::Format(format!("{e:?}")))?;
            views.push((name.as_str(), v));
        }
        safetensors::serialize(views, Some(build_map(META_KEY, meta)))
            .map_err(|e| CheckpointError::Format(format!("{e:?}")))
    }

    /// Parse from safetensors bytes, with dimension / tensor / truncation errors.
    pub fn from_bytes(buf: &[u8]) -> Result<Self, CheckpointError> {
        let st = SafeTensors::deserialize(buf).map_err(|e| {
            CheckpointError::Format(format!("truncated or corrupt safetensors data: {e:?}"))
        })?;
        let (_, md) = SafeTensors::read_metadata(buf)
            .map_err(|e| CheckpointError::Format(format!("{e:?}")))?;
        let json = md
            .metadata()
            .as_ref()
            .and_then(|m| m.get(META_KEY))
            .ok_or_else(|| {
                CheckpointError::Metadata(format!("no `{META_KEY}` entry in __metadata__"))
            })?;
        let meta: Meta =
            serde_json::from_str(json).map_err(|e| CheckpointError::Metadata(e.to_string()))?;
        if meta.format_version != FORMAT_VERSION {
            return Err(CheckpointError::Metadata(format!(
                "format version {} (this build reads {FORMAT_VERSION})",
                meta.format_version
            )));
        }
        if meta.actor_sizes.len() < 2 || meta.critic_sizes.len() < 2 {
            return Err(CheckpointError::Dimension(
                "layer size lists need at least two entries".into(),
            ));
        }
        let mut extra = std::collections::BTreeMap::new();
        for name in st.names() {
            if let Some(short) = name.strip_prefix(EXTRA_PREFIX) {
                let len = st
                    .tensor(name)
                    .map_err(|e| CheckpointError::Format(format!("{e:?}")))?
                    .shape()
                    .iter()
                    .product();
                extra.insert(short.to_string(), read_f32(&st, name, len)?);
            }
        }
        let ck = Checkpoint {
            extra,
            actor_params: read_f32(&st, "actor", mlp_param_count(&meta.actor_sizes))?,
            critic_params: read_f32(&st, "critic", mlp_param_count(&meta.critic_sizes))?,
            log_std: read_f32(&st, "log_std", *meta.actor_sizes.last().unwrap())?,
            actor_sizes: meta.actor_sizes,
            critic_sizes: meta.critic_sizes,
            normalizer: meta.normalizer,
            metadata: meta.user,
            activation: meta.activation,
            action_bound: meta.action_bound,
        };
        ck.validate()?;
        Ok(ck)
    }

    /// Atomically write to `path` (temp file alongside, fsync, rename).
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let bytes = self.to_bytes()?;
        locoref_io::atomic_write(path, &bytes).map_err(|e| {
            // the step and file in the message, the OS error's kind kept
            CheckpointError::Io(std::io::Error::new(e.source.kind(), e.to_string()))
        })
    }

    /// Read and validate a checkpoint from `path`.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        Self::from_bytes(&std::fs::read(path)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use locoref_test_support::tempdir::pid_dir;

    fn sample() -> Checkpoint {
        let actor_sizes = vec![4, 8, 3];
        let critic_sizes = vec![4, 6, 1];
        let mut normalizer = RunningMeanStd::new(4, 5.0);
        normalizer.update(&[0.1, 0.2, 0.3, 0.4, 1.0, -2.0, 3.5, 0.7]);
        Checkpoint {
            actor_params: (0..mlp_param_count(&actor_sizes))
                .map(|k| k as f32 * 0.01)
                .collect(),
            critic_params: (0..mlp_param_count(&critic_sizes))
                .map(|k| -(k as f32) * 0.02)
                .collect(),
            log_std: vec![-1.5, -2.0, -2.5],
            actor_sizes,
            critic_sizes,
            normalizer,
            metadata: serde_json::json!({"iteration": 12, "lr": 1e-5}),
            extra: [("adam.m".to_string(), vec![0.5, -1.0])]
                .into_iter()
                .collect(),
            activation: Activation::Elu,
            action_bound: 100.0,
        }
    }

    #[test]
    fn save_load_round_trip_atomic() {
        let d = pid_dir("locoref-rl-ck-rt");
        let p = d.join("policy.safetensors");
        let ck = sample();
        ck.save(&p).unwrap();
        ck.save(&p).unwrap(); // overwrite via rename
        assert_eq!(Checkpoint::load(&p).unwrap(), ck);
        let leftovers: Vec<_> = std::fs::read_dir(&d).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "temp file left behind");
        ck.expect_dims(4, 3).unwrap();
        assert!(matches!(
            ck.expect_dims(54, 25),
            Err(CheckpointError::Dimension(_))
        ));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn wrong_dimensions_rejected() {
        let mut ck = sample();
        ck.log_std.push(0.0);
        let e = ck.to_bytes().unwrap_err();
        assert!(matches!(e, CheckpointError::Dimension(_)), "{e}");
        assert!(e.to_string().contains("log_std"), "{e}");
        let mut ck = sample();
        ck.critic_params.pop();
        assert!(ck.validate().unwrap_err().to_string().contains("critic"));
        let mut ck = sample();
        ck.critic_sizes = vec![4, 6, 2];
        ck.critic_params = vec![0.0; mlp_param_count(&ck.critic_sizes)];
        assert!(matches!(ck.validate(), Err(CheckpointError::Dimension(_))));
        let mut ck = sample();
        ck.normalizer = RunningMeanStd::new(5, 5.0);
        assert!(ck
            .validate()
            .unwrap_err()
            .to_string()
            .contains("normalizer"));
    }

    #[test]
    fn metadata_written_before_activation_and_action_bound_reads_as_tanh_and_unit_box() {
        let ck = sample();
        let json = serde_json::json!({
            "format_version": FORMAT_VERSION,
            "actor_sizes": ck.actor_sizes,
            "critic_sizes": ck.critic_sizes,
            "normalizer": ck.normalizer,
            "user": null,
        });
        let meta: Meta = serde_json::from_value(json).unwrap();
        assert_eq!(meta.activation, Activation::Tanh);
        assert_eq!(meta.action_bound, 1.0);
    }

    #[test]
    fn tensor_shape_mismatch_and_missing_tensor_rejected() {
        let ck = sample();
        let meta = Meta {
            format_version: FORMAT_VERSION,
            actor_sizes: ck.actor_sizes.clone(),
            critic_sizes: ck.critic_sizes.clone(),
            normalizer: ck.normalizer.clone(),
            user: serde_json::Value::Null,
            activation: ck.activation,
            action_bound: ck.action_bound,
        };
        let meta = serde_json::to_string(&meta).unwrap();
        let a = f32_bytes(&ck.actor_params[1..]);
        let c = f32_bytes(&ck.critic_params);
        let views = vec![
            (
                "actor",
                TensorView::new(Dtype::F32, vec![a.len() / 4], &a).unwrap(),
            ),
            (
                "critic",
                TensorView::new(Dtype::F32, vec![c.len() / 4], &c).unwrap(),
            ),
        ];
        let short =
            safetensors::serialize(views.clone(), Some(build_map(META_KEY, meta.clone()))).unwrap();
        let e = Checkpoint::from_bytes(&short).unwrap_err();
        assert!(matches!(e, CheckpointError::Dimension(_)), "{e}");
        assert!(e.to_string().contains("actor"), "{e}");
        let a = f32_bytes(&ck.actor_params);
        let views = vec![
            (
                "actor",
                TensorView::new(Dtype::F32, vec![a.len() / 4], &a).unwrap(),
            ),
            (
                "critic",
                TensorView::new(Dtype::F32, vec![c.len() / 4], &c).unwrap(),
            ),
        ];
        let missing = safetensors::serialize(views, Some(build_map(META_KEY, meta))).unwrap();
        let e = Checkpoint::from_bytes(&missing).unwrap_err();
        assert!(
            matches!(&e, CheckpointError::MissingTensor(n) if n == "log_std"),
            "{e}"
        );
    }

    #[test]
    fn truncated_and_garbage_files_rejected() {
        let bytes = sample().to_bytes().unwrap();
        for cut in [0, 4, 8, 20, bytes.len() / 2, bytes.len() - 1] {
            let e = Checkpoint::from_bytes(&bytes[..cut]).unwrap_err();
            assert!(matches!(e, CheckpointError::Format(_)), "cut {cut}: {e}");
        }
        let d = pid_dir("locoref-rl-ck-tr");
        let p = d.join("bad.safetensors");
        std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
        assert!(matches!(
            Checkpoint::load(&p),
            Err(CheckpointError::Format(_))
        ));
        assert!(matches!(
            Checkpoint::load(&d.join("nope")),
            Err(CheckpointError::Io(_))
        ));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
