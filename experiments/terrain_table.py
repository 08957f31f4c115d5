#!/usr/bin/env python3
"""The terrain table of experiments/terrain-quick.sh: for each controller, references and
terrain, the undisturbed survival and the realized forward speed of the nominal episodes beside
the quick grid's survival. Usage: terrain_table.py OUT (the script's folder); prints Markdown."""
import json
import os
import statistics
import sys

TERRAINS = [
    ("plane", "plane"),
    ("rough2", "rough 2 cm"),
    ("slope10up", "slope 10° up"),
    ("slope10down", "slope 10° down"),
    ("steps5up", "steps 5 cm up"),
]
ROWS = [
    ("backbone", "flat", "backbone"),
    ("backbone", "ground", "backbone + ground"),
    ("proposed", "flat", "proposed-s0"),
    ("proposed", "ground", "proposed-s0 + ground"),
]


def cell(out, controller, refs, terrain):
    d = os.path.join(out, f"{controller}-{refs}-{terrain}")
    try:
        r = json.load(open(os.path.join(d, "results.json")))
        n = json.load(open(os.path.join(d, "nominal.json")))
    except OSError:
        return None
    s = r["summary"]
    speeds = [e["forward_speed"] for e in n]
    return {
        "undisturbed": s["undisturbed"]["mean"],
        "undisturbed_n": r["instances"][0]["undisturbed"]["episodes"],
        "grid": s["grid_score"]["mean"],
        "speed": statistics.mean(speeds),
        "speed_min": min(speeds),
        "nominal_n": len(speeds),
    }


def main():
    out = sys.argv[1]
    head = "| controller | " + " | ".join(t for _, t in TERRAINS) + " |"
    print(head)
    print("|---" * (len(TERRAINS) + 1) + "|")
    for controller, refs, name in ROWS:
        row = [name]
        for key, _ in TERRAINS:
            c = cell(out, controller, refs, key)
            if c is None:
                row.append("—")
                continue
            row.append(
                f"{c['undisturbed']:.0f} % · {c['speed']:.2f} m/s (min {c['speed_min']:.2f}) · grid {c['grid']:.0f} %"
            )
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
