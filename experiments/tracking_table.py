"""Velocity-tracking progress of joint-space training runs, side by side, as a Markdown table.

For each run directory (its `metrics.jsonl` and `config.toml`, as `locoref train` writes them)
the recipe's two tracking terms — `reward_terms[0]` (tracking_lin_vel) and `reward_terms[1]`
(tracking_ang_vel), mean reward per policy step — are divided by their maximum (the term's
weight × the policy period), averaged over windows of iterations, and printed as
"linear / yaw" fractions, one column per run. Standing still scores ≈ 0.20 linear under the
recipe's command distribution (E[exp(−|v_cmd|²/0.25)] = 0.195 at v = 0).

    python experiments/tracking_table.py --window 10 --every 20 \\
        "Kp 20=runs/joint-ab2-kp20" "Kp 50=runs/joint-ab2-kp50"
"""

import argparse
import json
import pathlib
import sys
import tomllib


def load_run(path):
    """Per-iteration (transitions, linear fraction, yaw fraction) of one run directory."""
    run = pathlib.Path(path)
    metrics, config = run / "metrics.jsonl", run / "config.toml"
    for f in (metrics, config):
        if not f.is_file():
            sys.exit(f"tracking_table: {f} does not exist (is {run} a `locoref train --out` folder?)")
    cfg = tomllib.loads(config.read_text())
    if cfg.get("env", {}).get("driver") != "joint":
        sys.exit(f"tracking_table: {config} is not a joint-space run (env.driver != \"joint\")")
    period = cfg["controller"]["gait"]["dt"] * cfg["env"]["ticks_per_step"]
    weights = cfg["env"]["joint"]["reward"]
    lin_max = weights["tracking_lin_vel"] * period
    yaw_max = weights["tracking_ang_vel"] * period
    rows = {}
    for line in metrics.read_text().splitlines():
        if not line.strip():
            continue
        m = json.loads(line)
        # a resumed run may log an iteration twice (from its checkpoint on): the later one wins
        rows[m["iteration"]] = (
            m["transitions"],
            m["reward_terms"][0] / lin_max,
            m["reward_terms"][1] / yaw_max,
        )
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", metavar="LABEL=DIR", help="a column label and a run directory")
    ap.add_argument("--window", type=int, default=10, help="iterations averaged per row (default 10)")
    ap.add_argument("--every", type=int, default=20, help="iterations between rows (default 20)")
    args = ap.parse_args()
    if args.window < 1 or args.every < 1:
        sys.exit("tracking_table: --window and --every must be positive")
    labels, runs = [], []
    for spec in args.runs:
        if "=" not in spec:
            sys.exit(f"tracking_table: `{spec}` is not LABEL=DIR")
        label, path = spec.split("=", 1)
        labels.append(label)
        runs.append(load_run(path))
    last = max(max(r) for r in runs if r)
    print("| iterations (transitions) | " + " | ".join(labels) + " |")
    print("|---|" + "---:|" * len(labels))
    end = args.window
    while end <= last:
        start = end - args.window + 1
        cells, transitions = [], None
        for r in runs:
            window = [r[i] for i in range(start, end + 1) if i in r]
            if len(window) < args.window:
                cells.append("–")
                continue
            transitions = window[-1][0]
            lin = sum(w[1] for w in window) / len(window)
            yaw = sum(w[2] for w in window) / len(window)
            cells.append(f"{lin:.2f} / {yaw:.2f}")
        if transitions is not None:
            print(f"| {start}–{end} ({transitions / 1e6:.2f} M) | " + " | ".join(cells) + " |")
        end += args.every


if __name__ == "__main__":
    main()
