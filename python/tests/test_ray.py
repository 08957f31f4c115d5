"""locoref.ray on a local Ray cluster: a tiny plan gives the results of `locoref reproduce`,
killed tasks are retried (an eval shard to the same results, a train job from its checkpoint),
and a sharded grid equals the single-process grid."""

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="the Ray extra is not installed (pip install './python[ray]')")

import locoref.ray as lray  # noqa: E402

from test_locoref import binary  # noqa: E402

TINY = ('"train.envs=8", "train.rollout_steps=32", "train.minibatch=128", '
        '"train.checkpoint_every=1", "train.epochs=1"')


def tiny_plan(iterations_b: int = 4) -> str:
    return f"""
[[job]]
name = "a"
kind = "train"
seed = 0
progress_every = 1024
progress_episodes = 1
sets = [{TINY}, "train.total_transitions=1024"]

[[job]]
name = "b"
kind = "train"
seed = 1
progress_every = 0
sets = [{TINY}, "train.total_transitions={256 * iterations_b}"]

[[job]]
name = "grid"
kind = "eval"
controllers = ["train:a", "train:b"]
set_name = "tiny"
grid = "quick"
episodes = 2
nominal = 0

[[job]]
name = "cmp"
kind = "report"
results = ["grid"]
"""


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def reproduce(plan: Path, out: Path, *extra: str) -> str:
    r = subprocess.run([binary(), "reproduce", "--plan", str(plan), "--out", str(out),
                        "--threads", "1", *extra], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout + r.stderr


def read(p: Path) -> bytes:
    return Path(p).read_bytes()


def quiet(_msg: str) -> None:
    pass


def test_tiny_plan_on_ray_equals_locoref_reproduce(tmp_path, local_ray):
    plan = tmp_path / "plan.toml"
    plan.write_text(tiny_plan())
    cli, on_ray = tmp_path / "cli", tmp_path / "ray"
    reproduce(plan, cli)
    st = lray.run_plan(str(plan), str(on_ray), train_cpus=1, shards=2, shard_cpus=1,
                       poll_seconds=1.0, log=quiet)
    assert [j["state"] for j in st["jobs"]] == ["done"] * 4
    for f in ["a/final.safetensors", "b/final.safetensors", "grid/results.json",
              "grid/results.csv", "cmp/comparison.md", "a/progress.csv",
              "a/progress/0.001024M/results.json"]:
        assert read(cli / f) == read(on_ray / f), f
    # the grid ran as shards (and as more than one round: the c50 extension)
    shares = os.listdir(on_ray / "grid" / "cache" / "shards")
    assert any(s.endswith("__shard-1-of-2.json") for s in shares)
    tasks = json.loads(read(on_ray / ".ray" / "grid.shard-0-of-2.json"))
    assert tasks["attempt"] >= 2, "each extension step reruns the shard task"
    assert not (on_ray / "reproduce.lock").exists()
    assert ".ray/" in (on_ray / ".gitignore").read_text()
    # the same layout: locoref reproduce sees every job done and redoes nothing
    assert "ran 0 job(s)" in reproduce(plan, on_ray)
    # a rerun of the driver has nothing to do
    again = lray.run_plan(str(plan), str(on_ray), train_cpus=1, shards=2, log=quiet)
    assert [j["state"] for j in again["jobs"]] == ["done"] * 4


def run_in_thread(fn):
    box = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as e:  # noqa: BLE001 - reported by the test
            box["error"] = e

    t = threading.Thread(target=target, daemon=True)
    t.start()
    return t, box


def wait_for(cond, what, timeout=120.0):
    t0 = time.time()
    while not cond():
        assert time.time() - t0 < timeout, f"timed out waiting for {what}"
        time.sleep(0.01)


def kill_task(out: Path, label: str) -> int:
    info = json.loads(read(out / ".ray" / f"{label}.json"))
    os.kill(int(info["pid"]), signal.SIGKILL)
    return int(info["attempt"])


def test_killed_tasks_are_retried_with_unchanged_results(tmp_path, local_ray):
    # an eval shard killed mid-grid: retried, and the grid equals the uninterrupted one
    plan = tmp_path / "eval.toml"
    plan.write_text('[[job]]\nname = "grid"\nkind = "eval"\ncontrollers = ["backbone"]\n'
                    'grid = "quick"\nepisodes = 6\nno_extension = true\nnominal = 0\n')
    cli, killed = tmp_path / "cli", tmp_path / "killed"
    reproduce(plan, cli)
    t, box = run_in_thread(lambda: lray.run_plan(str(plan), str(killed), shards=2,
                                                 shard_cpus=1, poll_seconds=0.5, log=quiet))
    label = "grid.shard-0-of-2"
    shares = killed / "grid" / "cache" / "shards"
    wait_for(lambda: (killed / ".ray" / f"{label}.json").exists() and shares.is_dir()
             and any("shard-0-of-2" in n for n in os.listdir(shares)), "the first share")
    assert not (killed / "grid" / "results.json").exists(), "killed too late"
    assert kill_task(killed, label) == 1
    t.join(timeout=300)
    assert not t.is_alive() and "error" not in box, box.get("error")
    assert json.loads(read(killed / ".ray" / f"{label}.json"))["attempt"] >= 2, "not retried"
    assert read(cli / "grid" / "results.json") == read(killed / "grid" / "results.json")

    # a train job killed after its first checkpoint: retried, resumed, every iteration once
    iterations = 80
    plan = tmp_path / "train.toml"
    plan.write_text(f'[[job]]\nname = "b"\nkind = "train"\nseed = 1\nprogress_every = 0\n'
                    f'sets = [{TINY}, "train.total_transitions={256 * iterations}"]\n')
    out = tmp_path / "train"
    t, box = run_in_thread(lambda: lray.run_plan(str(plan), str(out), train_cpus=1,
                                                 poll_seconds=0.5, log=quiet))
    cks = out / "b" / "checkpoints"
    wait_for(lambda: cks.is_dir() and any(n.endswith(".safetensors") and not n.startswith(".")
                                          for n in os.listdir(cks)), "the first checkpoint")
    assert not (out / "b" / "final.safetensors").exists(), "killed too late"
    # --status reads the folder while the driver runs: the job is running, the driver's lock
    # refuses a second runner
    st = tmp_path / "status.json"
    subprocess.run([binary(), "reproduce", "--plan", str(plan), "--out", str(out), "--status",
                    "--json", str(st)], check=True, capture_output=True)
    assert json.loads(st.read_text())["jobs"][0]["state"] == "running"
    r = subprocess.run([binary(), "reproduce", "--plan", str(plan), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "is running in" in r.stderr, r.stderr
    assert kill_task(out, "b") == 1
    t.join(timeout=300)
    assert not t.is_alive() and "error" not in box, box.get("error")
    assert json.loads(read(out / ".ray" / "b.json"))["attempt"] == 2
    its = [json.loads(line)["iteration"] for line in (out / "b" / "metrics.jsonl").read_text().splitlines()]
    assert its == list(range(1, iterations + 1))
    assert (out / "b" / "final.safetensors").exists()


def test_plan_errors_are_raised_before_any_work(tmp_path, local_ray):
    plan = tmp_path / "bad.toml"
    plan.write_text('[[job]]\nname = "g"\nkind = "eval"\ncontrollers = ["train:nope"]\n')
    with pytest.raises(ValueError, match="nope"):
        lray.run_plan(str(plan), str(tmp_path / "out"), log=quiet)
    ok = tmp_path / "ok.toml"
    ok.write_text('[[job]]\nname = "g"\nkind = "eval"\ncontrollers = ["backbone"]\n')
    with pytest.raises(ValueError, match="shards"):
        lray.run_plan(str(ok), str(tmp_path / "out"), shards=0, log=quiet)
    with pytest.raises(ValueError, match="unknown evaluation argument"):
        lray.evaluate(["backbone"], out=str(tmp_path / "e"), gird="quick")
    with pytest.raises(ValueError, match="controller must be backbone, mpc"):
        lray.evaluate(["nope"], out=str(tmp_path / "e"))
    with pytest.raises(ValueError, match="no checkpoint at"):
        lray.evaluate(["policy:missing.safetensors"], out=str(tmp_path / "e"))
    # an error inside a task names the job and carries the job's own message
    bad = tmp_path / "badkey.toml"
    bad.write_text('[[job]]\nname = "g"\nkind = "eval"\ncontrollers = ["backbone"]\n'
                   'sets = ["env.no_such_key=1"]\n')
    with pytest.raises((RuntimeError, ValueError), match="no_such_key"):
        lray.run_plan(str(bad), str(tmp_path / "out2"), shards=2, log=quiet)
