#!/usr/bin/env python3
"""Table of quick-grid evaluations (issue 46): grid survival, its paired difference to the first
folder (same episode seeds: common random numbers), mean survival per direction and c50.
Usage: table.py NAME=DIR NAME=DIR ... (each DIR a `locoref eval` output folder, or a folder
holding its results.json.gz as committed here)."""
import gzip, json, math, os, sys

DIRS = ["forward", "backward", "left", "right", "up", "down"]


def load(d):
    p = f"{d}/results.json"
    r = json.load(open(p) if os.path.exists(p) else gzip.open(p + ".gz", "rt"))
    inst = r["instances"][0]
    cells = [c for c in inst["cells"] if c["direction"] is not None]
    n = cells[0]["episodes"]
    # per episode index: fraction of the scored cells survived
    per_ep = [sum(c["outcomes"][i]["survived"] for c in cells) / len(cells) for i in range(n)]
    by_dir = {k: [c["survival_pct"] for c in cells if c["direction"] == k] for k in DIRS}
    c50 = {e["direction"]: e["c50"] for e in r["summary"]["c50"]}
    return {
        "grid": r["summary"]["grid_score"]["mean"],
        "per_ep": per_ep,
        "dir": {k: sum(v) / len(v) for k, v in by_dir.items()},
        "c50": c50,
        "undisturbed": inst["undisturbed"]["survival_pct"],
    }


def main():
    base_name, base_dir = sys.argv[1].rsplit("=", 1)
    rows = [(base_name, load(base_dir))] + [
        (a.rsplit("=", 1)[0], load(a.rsplit("=", 1)[1])) for a in sys.argv[2:]
    ]
    base = rows[0][1]
    print("| variant | grid % | Δ (paired SE) | " + " | ".join(f"{k} %" for k in DIRS)
          + " | c50 F / B / L / R / U / D (m/s) | undist. % |")
    print("|---|---|---|" + "---|" * len(DIRS) + "---|---|")
    for name, r in rows:
        if r is base:
            delta = "—"
        else:
            d = [a - b for a, b in zip(r["per_ep"], base["per_ep"])]
            m = sum(d) / len(d)
            sd = math.sqrt(sum((x - m) ** 2 for x in d) / (len(d) - 1))
            delta = f"{100 * m:+.2f} ({100 * sd / math.sqrt(len(d)):.2f})"
        c50 = " / ".join(
            f"{r['c50'][k]['value']:.2f}{'+' if r['c50'][k]['censored'] else ''}" for k in DIRS
        )
        dirs = " | ".join(f"{r['dir'][k]:.1f}" for k in DIRS)
        print(f"| {name} | {r['grid']:.2f} | {delta} | {dirs} | {c50} | {r['undisturbed']:.0f} |")


main()
