"""Python `VectorEnv.step` throughput against `locoref bench env` in the same run.

    python examples/bench_vector_env.py [--envs 256] [--steps 60] [--json PATH]

For 1 and 2 threads: the Rust pool as `locoref bench env` measures it (zero actions, seed 0,
5 warm-up steps), the extension's raw step from Python (GIL released, preallocated buffers),
and gymnasium's `VectorEnv.step` (action checks, infos, copies). Reports transitions/s and the
Python overhead as a ratio against the CLI figure of the same thread count. Run it on a quiet
machine (pause training runs: kill -STOP / kill -CONT).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import locoref

REPO = Path(__file__).resolve().parents[1]


def python_rate(envs, steps, threads, raw):
    env = locoref.VectorEnv(envs, seed=0, threads=threads, copy=True)
    a = np.zeros((envs, env.single_action_space.shape[0]), np.float32)
    b = env._buf
    step = (lambda: env._env.step(a, b.args())) if raw else (lambda: env.step(a))
    for _ in range(5):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    wall = time.perf_counter() - t0
    env.close()
    return envs * steps / wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--bin", default=os.environ.get("LOCOREF_BIN", str(REPO / "target/release/locoref")))
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "bench.json"
        subprocess.run([args.bin, "bench", "env", "--envs", str(args.envs), "--steps",
                        str(args.steps), "--json", str(out)], check=True, stdout=subprocess.DEVNULL)
        cli = json.loads(out.read_text())
    cli_rows = {r["threads"]: r["transitions_per_second"] for r in cli["runs"]}
    rows = []
    print(f"{args.envs} envs, {args.steps} steps, zero actions, seed 0")
    print(f"{'threads':<8} {'cli tr/s':>10} {'raw tr/s':>10} {'gym tr/s':>10} {'raw/cli':>8} {'gym/cli':>8}")
    for threads in (1, 2):
        raw = python_rate(args.envs, args.steps, threads, raw=True)
        gym = python_rate(args.envs, args.steps, threads, raw=False)
        c = cli_rows[threads]
        rows.append({"threads": threads, "cli_transitions_per_second": c,
                     "python_raw_transitions_per_second": raw,
                     "python_vector_env_transitions_per_second": gym,
                     "raw_over_cli": raw / c, "vector_env_over_cli": gym / c})
        print(f"{threads:<8} {c:>10.0f} {raw:>10.0f} {gym:>10.0f} {raw / c:>8.3f} {gym / c:>8.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"envs": args.envs, "steps": args.steps,
                                               "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(main())
