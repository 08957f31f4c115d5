"""A two-node Ray cluster on one machine (loopback only): `python -m locoref.ray eval` spreads a
sharded quick grid over both nodes and its merged report equals the single-process report."""

import json
import os
import socket
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

pytest.importorskip("ray", reason="the Ray extra is not installed (pip install './python[ray]')")

from test_locoref import binary  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ray_cli() -> str:
    exe = Path(sys.executable).with_name("ray")
    return str(exe) if exe.exists() else "ray"


def test_two_node_cluster_runs_a_sharded_grid_equal_to_one_process(tmp_path):
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    port = free_port()
    address = f"127.0.0.1:{port}"
    temp = tempfile.mkdtemp(prefix="lr-ray-")  # short: Ray's socket paths must fit 107 bytes
    head = [ray_cli(), "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
            "--num-cpus", "1", "--include-dashboard", "false", "--temp-dir", str(temp),
            "--disable-usage-stats"]
    worker = [ray_cli(), "start", "--address", address, "--node-ip-address", "127.0.0.1",
              "--num-cpus", "1", "--resources", '{"second_node": 1}', "--disable-usage-stats"]
    try:
        for cmd in (head, worker):
            r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180)
            assert r.returncode == 0, r.stdout + r.stderr
        out = tmp_path / "sharded"
        summary = tmp_path / "summary.json"
        args = ["--controller", "backbone", "--grid", "quick", "--episodes", "3", "--nominal", "1"]
        r = subprocess.run([sys.executable, "-m", "locoref.ray", "eval", "--address", address,
                            "--shards", "2", "--out", str(out), "--json", str(summary), *args],
                           env=env, capture_output=True, text=True, timeout=600, cwd=tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
        s = json.loads(summary.read_text())
        assert s["shards"] == 2 and s["rounds"] >= 1
        # the shards ran on both nodes (one CPU each)
        nodes = {a["node_id"] for k in range(2)
                 for a in json.loads((out / ".ray" / f"eval.shard-{k}-of-2.json").read_text())["history"]}
        assert len(nodes) == 2, nodes
    finally:
        subprocess.run([ray_cli(), "stop", "--force"], env=env, capture_output=True, timeout=120)
        shutil.rmtree(temp, ignore_errors=True)
    single = tmp_path / "single"
    r = subprocess.run([binary(), "eval", *args, "--threads", "2", "--out", str(single),
                        "--json", str(tmp_path / "single.json")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (out / "results.json").read_bytes() == (single / "results.json").read_bytes()
    assert (out / "results.csv").read_bytes() == (single / "results.csv").read_bytes()
    strip = lambda t: [ln for ln in t.splitlines() if not ln.startswith("Wall time")]  # noqa: E731
    assert strip((out / "report.md").read_text()) == strip((single / "report.md").read_text())
    assert s["grid_survival_percent"] == json.loads((tmp_path / "single.json").read_text())[
        "grid_survival_percent"]
