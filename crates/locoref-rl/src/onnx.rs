//! ONNX export of a trained policy: the actor of a checkpoint with its frozen observation
//! normalizer folded in, as a self-contained ONNX model (opset 17) that computes what
//! [`crate::Policy::act`] computes.
//!
//! Graph, for `obs` float32 `[N, obs_dim]` (N dynamic):
//! `x = Clip((obs − mean) · inv_std, −clip, clip)`, then per layer `Gemm(x, W, b)` with `Tanh`
//! or `Elu` (α = 1) on the hidden layers, then `action = Clip(mean action, −bound, bound)`,
//! float32 `[N, act_dim]`. `mean` and `inv_std = 1/√(var + eps)` are the f32 values
//! [`crate::Policy`] uses. The checkpoint's facts (dimensions, bound, transitions, recipe,
//! driver, observation and action layouts) go into the model's `metadata_props`.
//!
//! The protobuf is written here, by a small encoder for the few messages of `onnx.proto` the
//! model needs (ModelProto, GraphProto, NodeProto, AttributeProto, TensorProto,
//! ValueInfoProto and the type / shape messages); the file is written atomically.

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::mlp::Activation;
use std::fmt;
use std::path::{Path, PathBuf};

/// The ONNX operator set the exported graph uses (default domain).
pub const OPSET: i64 = 17;
/// The ONNX IR version written (8 is the one that goes with opset 17).
pub const IR_VERSION: i64 = 8;
/// Name of the graph's input: raw observations, float32 `[N, obs_dim]`.
pub const INPUT_NAME: &str = "obs";
/// Name of the graph's output: deterministic actions, float32 `[N, act_dim]`.
pub const OUTPUT_NAME: &str = "action";
/// Name of the input's dynamic batch dimension.
pub const BATCH_DIM: &str = "N";

// ---- protobuf wire format ----------------------------------------------------------------

const VARINT: u32 = 0;
const LEN: u32 = 2;
const FIXED32: u32 = 5;

/// One protobuf message being written (fields in the order they are added).
#[derive(Default)]
struct Msg(Vec<u8>);

impl Msg {
    fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.0.push((v as u8) | 0x80);
            v >>= 7;
        }
        self.0.push(v as u8);
    }

    fn key(&mut self, field: u32, wire: u32) {
        self.varint(((field << 3) | wire) as u64);
    }

    /// An int32 / int64 / enum field (negative values as ten-byte two's complement).
    fn int(&mut self, field: u32, v: i64) -> &mut Self {
        self.key(field, VARINT);
        self.varint(v as u64);
        self
    }

    fn float(&mut self, field: u32, v: f32) -> &mut Self {
        self.key(field, FIXED32);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }

    fn bytes(&mut self, field: u32, b: &[u8]) -> &mut Self {
        self.key(field, LEN);
        self.varint(b.len() as u64);
        self.0.extend_from_slice(b);
        self
    }

    fn str(&mut self, field: u32, s: &str) -> &mut Self {
        self.bytes(field, s.as_bytes())
    }

    fn msg(&mut self, field: u32, m: &Msg) -> &mut Self {
        self.bytes(field, &m.0)
    }
}

// ---- onnx.proto messages (field numbers from the ONNX specification) ---------------------

/// TensorProto.DataType FLOAT.
const FLOAT: i64 = 1;
/// AttributeProto.AttributeType FLOAT.
const ATTR_FLOAT: i64 = 1;

/// A dimension of a value's shape.
enum Dim<'a> {
    Fixed(usize),
    Param(&'a str),
}

/// TensorProto: dims (1), data_type (2), name (8), raw_data (9, little-endian).
fn tensor(name: &str, dims: &[usize], data: &[f32]) -> Msg {
    debug_assert_eq!(dims.iter().product::<usize>(), data.len());
    let mut t = Msg::default();
    for &d in dims {
        t.int(1, d as i64);
    }
    t.int(2, FLOAT).str(8, name);
    let raw: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
    t.bytes(9, &raw);
    t
}

/// ValueInfoProto name (1), type (2) = TypeProto { tensor_type (1) = { elem_type (1), shape
/// (2) = TensorShapeProto { dim (1) = { dim_value (1) | dim_param (2) } } } }.
fn value_info(name: &str, dims: &[Dim<'_>]) -> Msg {
    let mut shape = Msg::default();
    for d in dims {
        let mut dm = Msg::default();
        match d {
            Dim::Fixed(n) => dm.int(1, *n as i64),
            Dim::Param(p) => dm.str(2, p),
        };
        shape.msg(1, &dm);
    }
    let mut tt = Msg::default();
    tt.int(1, FLOAT).msg(2, &shape);
    let mut ty = Msg::default();
    ty.msg(1, &tt);
    let mut v = Msg::default();
    v.str(1, name).msg(2, &ty);
    v
}

/// NodeProto: input (1), output (2), name (3), op_type (4), attribute (5) — float attributes
/// only (AttributeProto name (1), f (2), type (20)).
fn node(op: &str, name: &str, inputs: &[&str], output: &str, float_attrs: &[(&str, f32)]) -> Msg {
    let mut n = Msg::default();
    for i in inputs {
        n.str(1, i);
    }
    n.str(2, output).str(3, name).str(4, op);
    for (k, v) in float_attrs {
        let mut a = Msg::default();
        a.str(1, k).float(2, *v).int(20, ATTR_FLOAT);
        n.msg(5, &a);
    }
    n
}

// ---- the policy graph --------------------------------------------------------------------

/// An exported policy: the serialized ModelProto and what it says about itself.
#[derive(Clone, Debug)]
pub struct OnnxPolicy {
    /// The ONNX model file's bytes.
    pub bytes: Vec<u8>,
    /// Actor layer widths (obs, hidden…, act).
    pub sizes: Vec<usize>,
    /// Hidden-layer nonlinearity.
    pub activation: Activation,
    /// The model's `metadata_props`, in the order written.
    pub metadata: Vec<(String, String)>,
}

impl OnnxPolicy {
    /// Observation width (the input's second dimension).
    pub fn obs_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Action width (the output's second dimension).
    pub fn act_dim(&self) -> usize {
        *self.sizes.last().unwrap()
    }
}

/// The `metadata_props` of a checkpoint's export: dimensions, bounds, the actor's shape, and
/// what the checkpoint's metadata records (transitions, iteration, seed, recipe, driver,
/// revision; observation and action layout names where the driver is known and its widths
/// match).
fn metadata_props(ck: &Checkpoint) -> Vec<(String, String)> {
    let (o, a) = (ck.actor_sizes[0], *ck.actor_sizes.last().unwrap());
    let sizes: Vec<String> = ck.actor_sizes.iter().map(|s| s.to_string()).collect();
    let mut m: Vec<(String, String)> = vec![
        ("format".into(), "locoref-policy-onnx 1".into()),
        ("obs_dim".into(), o.to_string()),
        ("act_dim".into(), a.to_string()),
        ("action_bound".into(), ck.action_bound.to_string()),
        ("obs_clip".into(), ck.normalizer.clip.to_string()),
        ("activation".into(), ck.activation.name().into()),
        ("actor_sizes".into(), sizes.join(",")),
    ];
    let md = &ck.metadata;
    for key in ["transitions", "iteration", "seed"] {
        if let Some(v) = md.get(key).and_then(|v| v.as_u64()) {
            m.push((key.into(), v.to_string()));
        }
    }
    let cfg = md.get("config");
    let text = |v: Option<&serde_json::Value>| v.and_then(|v| v.as_str()).map(str::to_string);
    if let Some(r) = text(
        cfg.and_then(|c| c.get("train"))
            .and_then(|t| t.get("recipe")),
    ) {
        m.push(("recipe".into(), r));
    }
    let driver = text(cfg.and_then(|c| c.get("env")).and_then(|e| e.get("driver")));
    if let Some(d) = &driver {
        m.push(("driver".into(), d.clone()));
    }
    if let Some(g) = text(md.get("git_revision")) {
        m.push(("git_revision".into(), g));
    }
    if let Some((obs, act)) = driver.as_deref().and_then(|d| layouts(d, o, a)) {
        m.push(("observation_layout".into(), obs.to_string()));
        m.push(("action_layout".into(), act.to_string()));
    }
    m
}

/// The observation blocks (name, start, len) and action channel names of the policy a
/// `driver` trains, as JSON, when the widths are that driver's.
fn layouts(driver: &str, o: usize, a: usize) -> Option<(serde_json::Value, serde_json::Value)> {
    use locoref_env::{action, env, joint};
    use locoref_model::constants::{JOINT_KINDS, PAPER_LEGS};
    let blocks = |l: &[(&str, usize, usize)]| {
        serde_json::Value::Array(
            l.iter()
                .map(|(n, s, len)| serde_json::json!({"name": n, "start": s, "len": len}))
                .collect(),
        )
    };
    match driver {
        "structured" | "mpc" if (o, a) == (env::OBS_DIM, action::ACTION_DIM) => Some((
            blocks(&env::OBS_LAYOUT),
            (0..a).map(action::channel_name).collect(),
        )),
        "joint" if (o, a) == (joint::JOINT_OBS_DIM, joint::JOINT_ACTION_DIM) => Some((
            blocks(&joint::JOINT_OBS_LAYOUT),
            (0..a)
                .map(|j| {
                    format!(
                        "{} {} position offset",
                        PAPER_LEGS[j / 3],
                        JOINT_KINDS[j % 3]
                    )
                })
                .collect(),
        )),
        _ => None,
    }
}

/// The ONNX model of a checkpoint's deterministic policy (see the module documentation);
/// `source` (e.g. the checkpoint's file name) goes into the metadata as `source`.
pub fn policy_to_onnx(ck: &Checkpoint, source: &str) -> Result<OnnxPolicy, CheckpointError> {
    ck.validate()?;
    let sizes = &ck.actor_sizes;
    let (o, a) = (sizes[0], *sizes.last().unwrap());
    let (mut inits, mut nodes) = normalizer_graph(ck, o);
    let x = actor_graph(ck, "x0", &mut inits, &mut nodes);
    let b = ck.action_bound;
    inits.push(tensor("action_min", &[], &[-b]));
    inits.push(tensor("action_max", &[], &[b]));
    nodes.push(node(
        "Clip",
        "action_clip",
        &[&x, "action_min", "action_max"],
        OUTPUT_NAME,
        &[],
    ));
    let graph = graph_proto(&nodes, &inits, o, a);
    let mut metadata = metadata_props(ck);
    metadata.push(("source".into(), source.to_string()));
    Ok(OnnxPolicy {
        bytes: model_proto(&graph, &metadata).0,
        sizes: sizes.clone(),
        activation: ck.activation,
        metadata,
    })
}

/// The observation normalizer's initializers and nodes (`Policy::from_checkpoint`'s f32
/// values): `x0 = clip((obs - mean) * inv_std, -obs_clip, obs_clip)`.
fn normalizer_graph(ck: &Checkpoint, o: usize) -> (Vec<Msg>, Vec<Msg>) {
    let n = &ck.normalizer;
    let (mean, inv_std) = n.frozen_f32();
    let c = n.clip;
    let inits = vec![
        tensor("obs_mean", &[o], &mean),
        tensor("obs_inv_std", &[o], &inv_std),
        tensor("obs_clip_min", &[], &[-c]),
        tensor("obs_clip_max", &[], &[c]),
    ];
    let nodes = vec![
        node(
            "Sub",
            "normalize_sub",
            &[INPUT_NAME, "obs_mean"],
            "obs_centered",
            &[],
        ),
        node(
            "Mul",
            "normalize_mul",
            &["obs_centered", "obs_inv_std"],
            "obs_scaled",
            &[],
        ),
        node(
            "Clip",
            "normalize_clip",
            &["obs_scaled", "obs_clip_min", "obs_clip_max"],
            "x0",
            &[],
        ),
    ];
    (inits, nodes)
}

/// The actor MLP's layers from the value named `input` (Gemm, then the activation between
/// layers); returns the name of the last layer's linear output (the mean action).
fn actor_graph(ck: &Checkpoint, input: &str, inits: &mut Vec<Msg>, nodes: &mut Vec<Msg>) -> String {
    let sizes = &ck.actor_sizes;
    let layers = sizes.len() - 1;
    let mut off = 0;
    let mut x = input.to_string();
    for l in 0..layers {
        let (i, k) = (sizes[l], sizes[l + 1]);
        let (w, bias) = (format!("layer{l}_weight"), format!("layer{l}_bias"));
        // Mlp's layout: W row-major [n_in × n_out] (y = x·W + b), then b
        inits.push(tensor(&w, &[i, k], &ck.actor_params[off..off + i * k]));
        inits.push(tensor(
            &bias,
            &[k],
            &ck.actor_params[off + i * k..off + i * k + k],
        ));
        off += i * k + k;
        let z = format!("layer{l}_linear");
        nodes.push(node(
            "Gemm",
            &format!("layer{l}_gemm"),
            &[&x, &w, &bias],
            &z,
            &[],
        ));
        x = if l + 1 < layers {
            let h = format!("h{}", l + 1);
            let act = match ck.activation {
                Activation::Tanh => node("Tanh", &format!("layer{l}_tanh"), &[&z], &h, &[]),
                Activation::Elu => node(
                    "Elu",
                    &format!("layer{l}_elu"),
                    &[&z],
                    &h,
                    &[("alpha", 1.0)],
                ),
            };
            nodes.push(act);
            h
        } else {
            z
        };
    }
    debug_assert_eq!(off, ck.actor_params.len());
    x
}

/// The GraphProto: node (1), name (2), initializer (5), doc_string (10), input (11), output
/// (12), with a symbolic batch dimension on the input and output.
fn graph_proto(nodes: &[Msg], inits: &[Msg], o: usize, a: usize) -> Msg {
    let mut graph = Msg::default();
    for nd in nodes {
        graph.msg(1, nd);
    }
    graph.str(2, "locoref_policy");
    for t in inits {
        graph.msg(5, t);
    }
    graph.str(
        10,
        "deterministic policy: clip((obs - mean) * inv_std, -obs_clip, obs_clip) -> actor MLP -> \
         clip(mean action, -action_bound, action_bound)",
    );
    graph.msg(
        11,
        &value_info(INPUT_NAME, &[Dim::Param(BATCH_DIM), Dim::Fixed(o)]),
    );
    graph.msg(
        12,
        &value_info(OUTPUT_NAME, &[Dim::Param(BATCH_DIM), Dim::Fixed(a)]),
    );
    graph
}

/// The ModelProto: ir_version (1), producer_name (2), producer_version (3), doc_string (6),
/// graph (7), opset_import (8) = { domain (1), version (2) }, metadata_props (14) = { key
/// (1), value (2) }.
fn model_proto(graph: &Msg, metadata: &[(String, String)]) -> Msg {
    let mut model = Msg::default();
    model
        .int(1, IR_VERSION)
        .str(2, "locoref")
        .str(3, env!("CARGO_PKG_VERSION"))
        .str(
            6,
            "locoref policy: raw observation -> deterministic action (normalizer folded in)",
        )
        .msg(7, graph);
    let mut opset = Msg::default();
    opset.str(1, "").int(2, OPSET);
    model.msg(8, &opset);
    for (k, v) in metadata {
        let mut e = Msg::default();
        e.str(1, k).str(2, v);
        model.msg(14, &e);
    }
    model
}

// ---- the export job ----------------------------------------------------------------------

/// Why a policy could not be exported; each names the file concerned.
#[derive(Debug)]
pub enum ExportError {
    /// The checkpoint could not be read or is not a valid checkpoint.
    Checkpoint {
        /// The checkpoint path given.
        path: PathBuf,
        /// What was wrong with it.
        error: CheckpointError,
    },
    /// The ONNX file could not be written.
    Write {
        /// The output path given.
        path: PathBuf,
        /// The filesystem error.
        error: std::io::Error,
    },
}

impl fmt::Display for ExportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExportError::Checkpoint { path, error } => {
                write!(f, "cannot export {}: {error}", path.display())
            }
            ExportError::Write { path, error } => {
                write!(
                    f,
                    "cannot write the ONNX model to {}: {error}",
                    path.display()
                )
            }
        }
    }
}

impl std::error::Error for ExportError {}

/// Exports the policy of the checkpoint at `policy` to the ONNX file `out` (written
/// atomically: a temporary file beside it, fsync, rename); what was written.
pub fn export_policy(policy: &Path, out: &Path) -> Result<OnnxPolicy, ExportError> {
    let ck = Checkpoint::load(policy).map_err(|error| ExportError::Checkpoint {
        path: policy.to_path_buf(),
        error,
    })?;
    export_checkpoint(&ck, policy, out)
}

/// Exports a loaded checkpoint (read from `policy`, which errors and the `source` metadata
/// name) to the ONNX file `out`, atomically; what was written.
pub fn export_checkpoint(
    ck: &Checkpoint,
    policy: &Path,
    out: &Path,
) -> Result<OnnxPolicy, ExportError> {
    let source = policy
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let model = policy_to_onnx(ck, &source).map_err(|error| ExportError::Checkpoint {
        path: policy.to_path_buf(),
        error,
    })?;
    locoref_io::atomic_write(out, &model.bytes).map_err(|e| ExportError::Write {
        path: out.to_path_buf(),
        error: e.source,
    })?;
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_and_keys_follow_the_wire_format() {
        let mut m = Msg::default();
        m.varint(0);
        m.varint(1);
        m.varint(127);
        m.varint(128);
        m.varint(300);
        assert_eq!(m.0, [0, 1, 127, 0x80, 1, 0xac, 0x02]);
        let mut m = Msg::default();
        m.int(1, -1);
        assert_eq!(
            m.0.len(),
            11,
            "negative int64 is ten varint bytes after the key"
        );
        assert_eq!(m.0[0], 0x08);
        let mut m = Msg::default();
        m.str(2, "ab").float(20, 1.0);
        assert_eq!(m.0, [0x12, 2, b'a', b'b', 0xa5, 0x01, 0, 0, 0x80, 0x3f]);
    }
}
