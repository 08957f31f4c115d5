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
/// Largest safetensors header (the JSON after the 8-byte length) a checkpoint may have: 16 MiB.
pub const MAX_HEADER_BYTES: u64 = 16 << 20;
/// Most tensors a checkpoint may hold (actor, critic, log-std and their extras).
pub const MAX_TENSORS: usize = 1024;
/// Most layer sizes an actor or critic may list (input, hidden layers, output).
pub const MAX_LAYERS: usize = 64;
/// Widest layer a checkpoint may describe.
pub const MAX_LAYER_WIDTH: usize = 1 << 20;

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

/// Refuses layer-size lists read from a file that are too long, have a zero or too wide
/// layer; with these bounds [`mlp_param_count`] cannot overflow.
fn check_sizes(field: &str, sizes: &[usize]) -> Result<(), CheckpointError> {
    if sizes.len() < 2 || sizes.len() > MAX_LAYERS {
        return Err(CheckpointError::Dimension(format!(
            "metadata `{field}` lists {} layer sizes, expected 2 to {MAX_LAYERS}",
            sizes.len()
        )));
    }
    if let Some((k, w)) = sizes
        .iter()
        .enumerate()
        .find(|(_, &w)| w == 0 || w > MAX_LAYER_WIDTH)
    {
        return Err(CheckpointError::Dimension(format!(
            "metadata `{field}[{k}]` is {w}, expected 1 to {MAX_LAYER_WIDTH}"
        )));
    }
    Ok(())
}

/// Checks the 8-byte header length of safetensors bytes against the file and the header
/// limit, before anything is parsed.
fn check_header_length(buf: &[u8]) -> Result<(), CheckpointError> {
    let Some(head) = buf.first_chunk::<8>() else {
        return Err(CheckpointError::Format(format!(
            "the file is {} bytes, expected at least 8 (bytes 0..8 hold the header length)",
            buf.len()
        )));
    };
    let n = u64::from_le_bytes(*head);
    let rest = buf.len() as u64 - 8;
    if n > MAX_HEADER_BYTES {
        return Err(CheckpointError::Format(format!(
            "bytes 0..8 give a header of {n} bytes, expected at most {MAX_HEADER_BYTES}"
        )));
    }
    if n > rest {
        return Err(CheckpointError::Format(format!(
            "bytes 0..8 give a header of {n} bytes, but only {rest} bytes follow \
             (truncated file?)"
        )));
    }
    Ok(())
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn build_map<M: Default + Extend<(String, String)>>(k: &str, v: String) -> M {
    let mut m = M::default();
    m.extend([(k.to_string(), v)]);
    m
}

fn read_f32(
    st: &SafeTensors<'_>,
    md: &safetensors::tensor::Metadata,
    data_start: usize,
    name: &str,
    len: usize,
) -> Result<Vec<f32>, CheckpointError> {
    let t = st
        .tensor(name)
        .map_err(|_| CheckpointError::MissingTensor(name.to_string()))?;
    let at = || {
        md.info(name).map_or_else(String::new, |i| {
            format!(
                " (data at bytes {}..{} of the file)",
                data_start + i.data_offsets.0,
                data_start + i.data_offsets.1
            )
        })
    };
    if t.dtype() != Dtype::F32 {
        return Err(CheckpointError::Dimension(format!(
            "`{name}` has dtype {:?}, expected F32{}",
            t.dtype(),
            at()
        )));
    }
    if t.shape() != [len] {
        return Err(CheckpointError::Dimension(format!(
            "`{name}` has shape {:?}, expected [{len}]{}",
            t.shape(),
            at()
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
        let n = &self.normalizer;
        let negative = |x: f64| x.is_nan() || x < 0.0;
        if n.m2.len() != n.mean.len()
            || negative(n.count)
            || negative(n.eps)
            || negative(f64::from(n.clip))
        {
            return dim(format!(
                "normalizer has {} means and {} M2 entries, count {}, eps {}, clip {}: \
                 expected as many M2 entries as means and count, eps and clip ≥ 0",
                n.mean.len(),
                n.m2.len(),
                n.count,
                n.eps,
                n.clip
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

    /// Parse from safetensors bytes, with dimension / tensor / truncation errors. The header
    /// length is checked against the bytes and [`MAX_HEADER_BYTES`], the tensor count against
    /// [`MAX_TENSORS`] and every tensor's shape against the one the metadata implies before
    /// anything is copied, so the bytes bound what is allocated.
    pub fn from_bytes(buf: &[u8]) -> Result<Self, CheckpointError> {
        check_header_length(buf)?;
        let st = SafeTensors::deserialize(buf).map_err(|e| {
            CheckpointError::Format(format!("truncated or corrupt safetensors data: {e}"))
        })?;
        let (header_len, md) =
            SafeTensors::read_metadata(buf).map_err(|e| CheckpointError::Format(format!("{e}")))?;
        let data_start = 8 + header_len;
        if st.len() > MAX_TENSORS {
            return Err(CheckpointError::Format(format!(
                "the header (bytes 8..{data_start}) lists {} tensors, expected at most {MAX_TENSORS}",
                st.len()
            )));
        }
        let json = md
            .metadata()
            .as_ref()
            .and_then(|m| m.get(META_KEY))
            .ok_or_else(|| {
                CheckpointError::Metadata(format!("no `{META_KEY}` entry in __metadata__"))
            })?;
        let meta: Meta = serde_json::from_str(json)
            .map_err(|e| CheckpointError::Metadata(format!("`__metadata__.{META_KEY}`: {e}")))?;
        if meta.format_version != FORMAT_VERSION {
            return Err(CheckpointError::Metadata(format!(
                "format version {} (this build reads {FORMAT_VERSION})",
                meta.format_version
            )));
        }
        check_sizes("actor_sizes", &meta.actor_sizes)?;
        check_sizes("critic_sizes", &meta.critic_sizes)?;
        let mut extra = std::collections::BTreeMap::new();
        for name in st.names() {
            if let Some(short) = name.strip_prefix(EXTRA_PREFIX) {
                // its own element count (safetensors checked it against its byte range)
                let len = st
                    .tensor(name)
                    .map_err(|e| CheckpointError::Format(format!("{e}")))?
                    .shape()
                    .iter()
                    .product();
                extra.insert(
                    short.to_string(),
                    read_f32(&st, &md, data_start, name, len)?,
                );
            }
        }
        let read = |name: &str, len: usize| read_f32(&st, &md, data_start, name, len);
        let ck = Checkpoint {
            extra,
            actor_params: read("actor", mlp_param_count(&meta.actor_sizes))?,
            critic_params: read("critic", mlp_param_count(&meta.critic_sizes))?,
            log_std: read("log_std", *meta.actor_sizes.last().unwrap())?,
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

    /// Read and validate a checkpoint from `path` (at most
    /// [`locoref_io::MAX_CHECKPOINT_BYTES`], refused before reading); I/O errors name the
    /// file, [`CheckpointError::in_file`] names it in the others.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        Self::from_bytes(&read_checkpoint_bytes(path)?)
    }
}

/// The bytes of the checkpoint file `path`, refused before reading when larger than
/// [`locoref_io::MAX_CHECKPOINT_BYTES`].
pub fn read_checkpoint_bytes(path: &Path) -> Result<Vec<u8>, CheckpointError> {
    locoref_io::read_limited(path, "policy checkpoint", locoref_io::MAX_CHECKPOINT_BYTES)
        .map_err(|e| CheckpointError::Io(e.into_io()))
}

impl CheckpointError {
    /// The error with the file it concerns named in its message (I/O errors name it already).
    pub fn in_file(self, path: &Path) -> Self {
        let named = |s: String| format!("{}: {s}", path.display());
        match self {
            CheckpointError::Io(e) => CheckpointError::Io(e),
            CheckpointError::Format(s) => CheckpointError::Format(named(s)),
            CheckpointError::MissingTensor(s) => CheckpointError::Format(named(format!(
                "no tensor `{s}` (a checkpoint holds actor, critic and log_std)"
            ))),
            CheckpointError::Dimension(s) => CheckpointError::Dimension(named(s)),
            CheckpointError::Metadata(s) => CheckpointError::Metadata(named(s)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Policy;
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

    /// A checkpoint whose `locoref` metadata is `meta` (tensors: those of `sample()`).
    fn with_meta(meta: serde_json::Value) -> Vec<u8> {
        let ck = sample();
        let (a, c, l) = (
            f32_bytes(&ck.actor_params),
            f32_bytes(&ck.critic_params),
            f32_bytes(&ck.log_std),
        );
        fn view(b: &[u8]) -> TensorView<'_> {
            TensorView::new(Dtype::F32, vec![b.len() / 4], b).unwrap()
        }
        let views = vec![
            ("actor", view(&a)),
            ("critic", view(&c)),
            ("log_std", view(&l)),
        ];
        safetensors::serialize(views, Some(build_map(META_KEY, meta.to_string()))).unwrap()
    }

    fn sample_meta() -> serde_json::Value {
        let ck = sample();
        serde_json::json!({
            "format_version": FORMAT_VERSION,
            "actor_sizes": ck.actor_sizes,
            "critic_sizes": ck.critic_sizes,
            "normalizer": ck.normalizer,
            "user": null,
        })
    }

    #[test]
    fn a_header_length_past_the_file_or_the_limit_is_refused_before_parsing() {
        let mut bytes = sample().to_bytes().unwrap();
        // a length claiming terabytes: refused, naming bytes 0..8 and the limit
        bytes[..8].copy_from_slice(&(1u64 << 40).to_le_bytes());
        let e = Checkpoint::from_bytes(&bytes).unwrap_err().to_string();
        assert!(
            e.contains("bytes 0..8") && e.contains(&MAX_HEADER_BYTES.to_string()),
            "{e}"
        );
        // a length within the limit but past the end of the file
        bytes[..8].copy_from_slice(&(1u64 << 20).to_le_bytes());
        let e = Checkpoint::from_bytes(&bytes).unwrap_err().to_string();
        assert!(e.contains("only") && e.contains("truncated"), "{e}");
        let e = Checkpoint::from_bytes(&[1, 2, 3]).unwrap_err().to_string();
        assert!(e.contains("3 bytes, expected at least 8"), "{e}");
    }

    #[test]
    fn layer_sizes_whose_parameter_count_overflows_are_refused_with_the_field() {
        // sizes whose w[0]·w[1] overflows usize panicked (debug builds) or wrapped (release)
        let mut meta = sample_meta();
        meta["actor_sizes"] = serde_json::json!([4, usize::MAX / 2, 3]);
        let e = Checkpoint::from_bytes(&with_meta(meta))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`actor_sizes[1]`") && e.contains("expected 1 to"),
            "{e}"
        );
        let mut meta = sample_meta();
        meta["critic_sizes"] = serde_json::json!(vec![4; MAX_LAYERS + 1]);
        let e = Checkpoint::from_bytes(&with_meta(meta))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`critic_sizes` lists 65 layer sizes"), "{e}");
        let mut meta = sample_meta();
        meta["actor_sizes"] = serde_json::json!([4, 0, 3]);
        let e = Checkpoint::from_bytes(&with_meta(meta))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`actor_sizes[1]` is 0"), "{e}");
        // the sample's own metadata loads
        Checkpoint::from_bytes(&with_meta(sample_meta())).unwrap();
    }

    #[test]
    fn a_normalizer_with_mismatched_statistics_is_refused() {
        let mut meta = sample_meta();
        meta["normalizer"]["m2"] = serde_json::json!([1.0, 1.0]);
        let e = Checkpoint::from_bytes(&with_meta(meta))
            .unwrap_err()
            .to_string();
        assert!(e.contains("normalizer has 4 means and 2 M2 entries"), "{e}");
        let mut meta = sample_meta();
        meta["normalizer"]["count"] = serde_json::json!(-1.0);
        let e = Checkpoint::from_bytes(&with_meta(meta))
            .unwrap_err()
            .to_string();
        assert!(e.contains("count -1"), "{e}");
    }

    #[test]
    fn errors_of_a_loaded_file_name_it() {
        let d = pid_dir("locoref-rl-ck-named");
        let p = d.join("bad.safetensors");
        let bytes = with_meta(serde_json::json!({"format_version": FORMAT_VERSION}));
        std::fs::write(&p, &bytes).unwrap();
        let e = Checkpoint::load(&p).unwrap_err().in_file(&p).to_string();
        assert!(
            e.contains(&p.display().to_string()) && e.contains("actor_sizes"),
            "{e}"
        );
        let e = Policy::load(&p, 4, 3, 1).err().unwrap().to_string();
        assert!(e.contains(&p.display().to_string()), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
