#!/usr/bin/env python3
"""The terrain tables: for each controller and terrain, the undisturbed survival and the
realized forward speed of the nominal episodes beside the quick grid's survival. Prints Markdown.

  terrain_table.py OUT                    experiments/terrain-quick.sh's folder (first table)
  terrain_table.py --plan OUT [--figure DIR] [--locoref BIN]
                                          the plan's terrain suite (OUT/terrain-<terrain>-<row>/,
                                          experiments/terrain_plan.py): survival table, speed
                                          table; --figure writes DIR/terrain-figure.json and
                                          draws DIR/terrain.{png,svg} with `locoref plot-terrain`
"""
import json
import os
import statistics
import subprocess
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
    return read_cell(os.path.join(out, f"{controller}-{refs}-{terrain}"))


def read_cell(d):
    try:
        r = json.load(open(os.path.join(d, "results.json")))
        n = json.load(open(os.path.join(d, "nominal.json")))
    except OSError:
        return None
    s = r["summary"]
    # the speed tracked: the trials that did not fall (all of them where every one fell)
    speeds = [e["forward_speed"] for e in n if not e.get("fell")] or [e["forward_speed"] for e in n]
    return {
        "undisturbed": s["undisturbed"]["mean"],
        "undisturbed_n": r["instances"][0]["undisturbed"]["episodes"],
        "grid": s["grid_score"]["mean"],
        "speed": statistics.mean(speeds),
        "speed_min": min(speeds),
        "nominal_n": len(speeds),
    }


def fmt(c):
    if c is None:
        return "—"
    return (f"{c['undisturbed']:.0f} % · {c['speed']:.2f} m/s (min {c['speed_min']:.2f}) · "
            f"grid {c['grid']:.0f} %")


def plan_tables(out, figure=None, locoref="target/release/locoref"):
    """The plan's terrain suite: one row per controller, one column per terrain."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import terrain_plan as tp

    cells = {
        (row, key): read_cell(os.path.join(out, tp.job_name(key, row)))
        for key, _, _ in tp.TERRAINS
        for row, *_ in tp.ROWS
    }
    rows = [r for r in tp.ROWS if any(cells[(r[0], k)] for k, _, _ in tp.TERRAINS)]
    print("Each cell: undisturbed survival · mean realized forward speed of the nominal episodes "
          "(min) · quick-grid survival.\n")
    head = "| controller | " + " | ".join(label for _, _, label in tp.TERRAINS) + " |"
    print(head)
    print("|---" * (len(tp.TERRAINS) + 1) + "|")
    for row, *_, label in rows:
        print("| " + " | ".join([label] + [fmt(cells[(row, k)]) for k, _, _ in tp.TERRAINS]) + " |")
    missing = [tp.job_name(k, r[0]) for r in tp.ROWS for k, _, _ in tp.TERRAINS
               if cells[(r[0], k)] is None]
    if missing:
        print(f"\nnot measured yet: {len(missing)} of {len(cells)} jobs")
    # item 5's condition: the curriculum loses at most 2 points on the paper grid
    grids = {}
    robot = tp.ROBOT_TRUTH_GRID
    for job in (robot, "terrain-curriculum-grid"):
        try:
            r = json.load(open(os.path.join(out, job, "results.json")))
            grids[job] = r["summary"]["grid_score"]["mean"]
        except OSError:
            pass
    if len(grids) == 2:
        d = grids["terrain-curriculum-grid"] - grids[robot]
        print(f"\npaper grid, noisy truth: robot policy {grids[robot]:.2f} %, terrain "
              f"curriculum {grids['terrain-curriculum-grid']:.2f} % ({d:+.2f} points: "
              f"{'within' if d >= -2 else 'beyond'} the 2-point limit)")
    if figure is None:
        return
    os.makedirs(figure, exist_ok=True)
    val = lambda row, k, f: None if cells[(row, k)] is None else cells[(row, k)][f]
    data = {
        "terrains": [label for _, _, label in tp.TERRAINS],
        "rows": [
            {
                "label": label,
                "grid": [val(row, k, "grid") for k, _, _ in tp.TERRAINS],
                "undisturbed": [val(row, k, "undisturbed") for k, _, _ in tp.TERRAINS],
                "speed": [val(row, k, "speed") for k, _, _ in tp.TERRAINS],
            }
            for row, *_, label in rows
        ],
        "commanded_speed": 0.8,
    }
    path = os.path.join(figure, "terrain-figure.json")
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp, path)
    subprocess.run([locoref, "plot-terrain", path, "--out", figure], check=True,
                   stdout=subprocess.DEVNULL)


def main():
    args = sys.argv[1:]
    if args and args[0] == "--plan":
        opts = dict(zip(args[2::2], args[3::2]))
        plan_tables(args[1], opts.get("--figure"), opts.get("--locoref", "target/release/locoref"))
        return
    out = args[0]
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
