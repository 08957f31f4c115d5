"""`locoref export --onnx` against `locoref.Policy.act`, run by onnxruntime: the shipped tanh
policy and a freshly trained joint-space (ELU) checkpoint, on observations beyond the
normalizer's clip, at batch sizes 1 and more; the model's inputs, outputs and metadata;
`Policy.export_onnx`; the command's errors."""

import json
import os
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

import locoref

ort = pytest.importorskip("onnxruntime")

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("LOCOREF_BIN", REPO / "target" / "release" / "locoref"))
SHIPPED = REPO / "assets" / "policies" / "proposed-s0.safetensors"
TOL = 1e-5


def binary():
    if not BIN.exists():
        pytest.skip(f"{BIN} is not built (cargo build --release)")
    return str(BIN)


def normalizer(checkpoint):
    """The observation normalizer stored in a checkpoint's safetensors header."""
    raw = Path(checkpoint).read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    meta = json.loads(json.loads(raw[8:8 + n])["__metadata__"]["locoref"])
    return meta["normalizer"]


def observations(checkpoint, rows, seed):
    """Raw observations whose normalized values span ±1.6 × the clip (a third are clamped)."""
    nz = normalizer(checkpoint)
    mean = np.array(nz["mean"])
    var = np.array(nz["m2"]) / nz["count"] if nz["count"] > 0 else np.ones_like(mean)
    scale = np.sqrt(var + nz["eps"]) * nz["clip"]
    z = np.random.default_rng(seed).uniform(-1.6, 1.6, size=(rows, mean.size))
    beyond = np.mean(np.abs(z) > 1.0)
    assert beyond > 0.2
    return (mean + z * scale).astype(np.float32)


def joint_space_checkpoint(tmp_path):
    run = tmp_path / "joint"
    subprocess.run([binary(), "train", "--config", str(REPO / "configs" / "jointspace.toml"),
                    "--out", str(run), "--quiet", "--set", "train.envs=2",
                    "--set", "train.rollout_steps=8", "--set", "train.total_transitions=16",
                    "--set", "train.minibatch=8", "--set", "train.threads=1"],
                   check=True, capture_output=True)
    return run / "final.safetensors"


@pytest.mark.parametrize("kind", ["tanh", "elu"])
def test_exported_onnx_matches_policy_act(tmp_path, kind):
    ck = SHIPPED if kind == "tanh" else joint_space_checkpoint(tmp_path)
    dims = (54, 25) if kind == "tanh" else (48, 12)
    out = tmp_path / "policy.onnx"
    r = subprocess.run([binary(), "export", "--onnx", str(out), "--policy", str(ck)],
                       check=True, capture_output=True, text=True)
    assert f"obs float32 [N, {dims[0]}] -> action float32 [N, {dims[1]}]" in r.stdout
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]

    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    (inp,), (outp,) = sess.get_inputs(), sess.get_outputs()
    assert (inp.name, inp.type, inp.shape) == ("obs", "tensor(float)", ["N", dims[0]])
    assert (outp.name, outp.type, outp.shape) == ("action", "tensor(float)", ["N", dims[1]])
    meta = sess.get_modelmeta().custom_metadata_map
    assert (meta["obs_dim"], meta["act_dim"]) == tuple(str(d) for d in dims)
    assert meta["activation"] == kind
    assert meta["driver"] == ("structured" if kind == "tanh" else "joint")
    assert meta["recipe"] == ("sb3" if kind == "tanh" else "rsl_rl")
    assert len(json.loads(meta["action_layout"])) == dims[1]
    assert sum(b["len"] for b in json.loads(meta["observation_layout"])) == dims[0]

    policy = locoref.Policy.load(ck)
    assert meta["action_bound"] == f"{policy.action_bound:g}"
    assert meta["transitions"] == str(policy.metadata["transitions"])
    worst = 0.0
    for rows, seed in [(1, 1), (1, 2), (7, 3), (256, 4)]:
        obs = observations(ck, rows, seed)
        want = policy.act(obs)
        (got,) = sess.run(["action"], {"obs": obs})
        assert got.dtype == np.float32 and got.shape == want.shape
        err = float(np.max(np.abs(got - want)))
        print(f"{kind}: batch {rows}: max |onnxruntime - Policy.act| = {err:.3e}")
        assert err <= TOL, (rows, err)
        worst = max(worst, err)
    print(f"{kind}: worst {worst:.3e}")

    # the Python binding writes the same file
    props = policy.export_onnx(tmp_path / ck.name.replace(".safetensors", ".onnx"))
    assert props == dict(meta)
    assert (tmp_path / ck.name.replace(".safetensors", ".onnx")).read_bytes() == out.read_bytes()


def test_export_errors_name_what_was_wrong(tmp_path):
    def fails(*args):
        r = subprocess.run([binary(), "export", *map(str, args)], capture_output=True, text=True)
        assert r.returncode != 0
        return r.stderr

    assert "missing.safetensors" in fails("--onnx", tmp_path / "p.onnx",
                                          "--policy", tmp_path / "missing.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(SHIPPED.read_bytes()[:1000])
    err = fails("--onnx", tmp_path / "p.onnx", "--policy", bad)
    assert "bad.safetensors" in err and "truncated" in err and "bytes 0..8" in err
    err = fails("--onnx", tmp_path / "no-such-folder" / "p.onnx", "--policy", SHIPPED)
    assert "cannot write the ONNX model to" in err and "no-such-folder" in err
    assert not (tmp_path / "p.onnx").exists()
    with pytest.raises(ValueError, match="no-such-folder"):
        locoref.Policy.load(SHIPPED).export_onnx(tmp_path / "no-such-folder" / "p.onnx")
