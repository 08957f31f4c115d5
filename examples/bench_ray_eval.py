"""Wall time of one quick grid: the plain CLI (`locoref eval --threads T`) beside
`locoref.ray.evaluate` with 1 and 2 local Ray workers (shards of one CPU each), in the same run.

    python examples/bench_ray_eval.py [--controller backbone] [--episodes 10] [--reps 1] [--json F]

Every run starts from an empty cache and writes the same results (checked); the ratios
Ray / CLI at equal CPUs are Ray's overhead (start of workers, one task per shard and round,
the final report task). Needs the Ray extra and the release binary (LOCOREF_BIN or
target/release/locoref).
"""

import argparse
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import ray

import locoref.ray as lray

REPO = Path(__file__).resolve().parents[1]
BIN = os.environ.get("LOCOREF_BIN", str(REPO / "target" / "release" / "locoref"))


@ray.remote(num_cpus=1)
def _warm() -> int:
    import locoref  # noqa: F401

    time.sleep(0.5)
    return os.getpid()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--controller", default="backbone")
    p.add_argument("--episodes", type=int, default=10, help="episodes per cell (quick: 10)")
    p.add_argument("--reps", type=int, default=1)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-ray-"))
    args = dict(grid="quick", episodes=a.episodes, nominal=0)
    cli_args = ["--grid", "quick", "--episodes", str(a.episodes), "--nominal", "0"]
    times = {}
    results = {}

    def record(key, seconds, out):
        times.setdefault(key, []).append(seconds)
        results[key] = (out / "results.json").read_bytes()

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    # start both workers and import locoref there once (not timed), as on a running cluster
    ray.get([_warm.remote() for _ in range(2)])
    for rep in range(a.reps):
        for threads in (1, 2):
            out = work / f"cli{threads}-{rep}"
            t0 = time.perf_counter()
            r = subprocess.run([BIN, "eval", "--controller", a.controller, *cli_args,
                                "--threads", str(threads), "--out", str(out)],
                               capture_output=True, text=True)
            assert r.returncode == 0, r.stderr
            record(f"cli_{threads}_threads", time.perf_counter() - t0, out)
        for workers in (1, 2):
            out = work / f"ray{workers}-{rep}"
            t0 = time.perf_counter()
            lray.evaluate([a.controller], out=str(out), shards=workers, shard_cpus=1,
                          log=lambda s: None, **args)
            record(f"ray_{workers}_workers", time.perf_counter() - t0, out)
    ray.shutdown()
    same = len(set(results.values())) == 1
    best = {k: min(v) for k, v in times.items()}
    summary = {
        "controller": a.controller,
        "grid": "quick",
        "episodes_per_cell": a.episodes,
        "reps": a.reps,
        "wall_seconds": best,
        "ray_1_worker_over_cli_1_thread": best["ray_1_workers"] / best["cli_1_threads"],
        "ray_2_workers_over_cli_2_threads": best["ray_2_workers"] / best["cli_2_threads"],
        "ray_2_workers_speedup_over_1": best["ray_1_workers"] / best["ray_2_workers"],
        "cli_2_threads_speedup_over_1": best["cli_1_threads"] / best["cli_2_threads"],
        "results_identical": same,
    }
    print(f"quick grid, {a.controller}, {a.episodes} episodes per cell (best of {a.reps}):")
    for k, v in best.items():
        print(f"  {k:<16} {v:7.1f} s")
    print(f"  Ray 1 worker / CLI 1 thread   {summary['ray_1_worker_over_cli_1_thread']:.2f}x")
    print(f"  Ray 2 workers / CLI 2 threads {summary['ray_2_workers_over_cli_2_threads']:.2f}x")
    print(f"  results identical across all runs: {same}")
    if a.json:
        Path(a.json).write_text(json.dumps(summary, indent=2) + "\n")
    shutil.rmtree(work, ignore_errors=True)
    assert same, "a sharded grid differs from the CLI's"


if __name__ == "__main__":
    main()
