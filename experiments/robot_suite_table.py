#!/usr/bin/env python3
"""The robot-readiness suite of configs/reproduce-paper.toml (issue 40, item 3) as tables, and
the issue's acceptance checked against them. Prints Markdown.

  robot_suite_table.py OUT [--recipe mix|paper|down] [--json PATH] [--figure DIR] [--locoref BIN]

OUT: the plan's folder (reproduction/). Reads each job's results.json and nominal.json:
  - the paper grid from the robot's estimator of the robot policy's recipes (the third,
    robot-paper-grid; the fourth, robot-mix-grid; the fifth, robot-down-grid) beside the
    backbone's, seed 0's and the
    10.5 M arm's from the same estimator, and on noisy truth (robot-*-grid-truth);
  - the 16 headings (robot-headings-*);
  - per condition (payload, friction, latency, double pushes: robot-suite-<condition>-<row>;
    the robot rows measure the fourth recipe, the down rows the fifth) the quick grid's
    survival, the undisturbed survival and the survivors' forward speed.
The acceptance is checked for --recipe (default mix, the fourth; paper: the third, which has
no suite rows; down: the fifth).
--json writes the same as JSON (atomically); --figure writes DIR/robot-suite-figure.json and
draws DIR/robot-suite.{png,svg} with `locoref plot-terrain` (one group per condition)."""
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile

# (job key, label)
CONDITIONS = [
    ("payload3", "payload +3 kg"),
    ("payload5", "payload +5 kg"),
    ("friction03", "friction 0.3"),
    ("friction05", "friction 0.5"),
    ("latency4ms", "latency 4 ms"),
    ("latency10ms", "latency 10 ms"),
    ("latency20ms", "latency 20 ms"),
    ("double-same", "2 pushes, same side"),
    ("double-opposite", "2 pushes, opposite"),
]
# (job suffix, label): the suite's rows (its robot rows measure the fourth recipe, its down
# rows the fifth)
ROWS = [
    ("backbone", "backbone"),
    ("s0", "seed 0"),
    ("ft", "10.5 M estimator arm"),
    ("robot", "robot policy (fourth recipe)"),
    ("down", "robot policy (fifth recipe)"),
]
# the robot policy's recipes: label, grid from the robot's estimator, on noisy truth, headings,
# and the suite's row (ROWS suffix) that measures it (None: none)
RECIPES = {
    "paper": ("third recipe (robot-train-paper)", "robot-paper-grid", "robot-paper-grid-truth",
              "robot-headings-robot", None),
    "mix": ("fourth recipe (robot-train-mix)", "robot-mix-grid", "robot-mix-grid-truth",
            "robot-headings-mix", "robot"),
    "down": ("fifth recipe (robot-train-down)", "robot-down-grid", "robot-down-grid-truth",
             "robot-headings-down", "down"),
}
# the suite's policy rows (each a recipe's)
POLICY_ROWS = {v[4] for v in RECIPES.values() if v[4]}
# the paper grid from the robot's estimator (airborne rule on) per controller
GRIDS = {
    "backbone": "robot-backbone-air-grid",
    "s0": "robot-s0-air-grid",
    "ft": "robot-ft-grid",
    **{k: v[1] for k, v in RECIPES.items()},
}
TRUTH = {k: v[2] for k, v in RECIPES.items()}
HEADINGS = {"backbone": "robot-headings-backbone", **{k: v[3] for k, v in RECIPES.items()}}
DIRECTIONS = ["forward", "backward", "left", "right", "up", "down"]
COMMANDED = 0.8  # m/s: the undisturbed trials' forward command (docs/results/robot-policy)

# the acceptance
GRID_MIN, TRUTH_MIN, HEADING_C50_MIN = 80.0, 82.0, 4.0
LATENCY_SPEED_MIN, LATENCY_WALK_MIN = 0.7, 90.0
SURVIVAL_CONDITIONS = ["payload3", "payload5", "friction03", "friction05", "double-same",
                       "double-opposite"]


def direction_name(d):
    """A results.json direction: a paper direction's name, or a heading object's `name`."""
    return d["name"] if isinstance(d, dict) else d


def read_job(out, job):
    """A finished eval job's figures, or None while it is not."""
    d = os.path.join(out, job)
    try:
        r = json.load(open(os.path.join(d, "results.json")))
    except OSError:
        return None
    s = r["summary"]
    # c50 per direction (m/s; a right-censored one is its lower bound, the largest magnitude)
    # (a paper direction is its name; any other heading an object with its name)
    c50 = {direction_name(e["direction"]): e["c50"]["value"] for e in s.get("c50") or []}
    cell = {"grid": s["grid_score"]["mean"], "undisturbed": s["undisturbed"]["mean"], "c50": c50}
    try:
        n = json.load(open(os.path.join(d, "nominal.json")))
    except OSError:
        n = []
    alive = [e["forward_speed"] for e in n if not e.get("fell")]
    cell["trials"], cell["fell"] = len(n), len(n) - len(alive)
    cell["speed"] = statistics.mean(alive) if alive else None
    return cell


def c50_of(cell):
    """c50 per paper direction (m/s), from results.json's summary."""
    return [cell["c50"].get(d) for d in DIRECTIONS] if cell else [None] * 6


def fmt(v, spec, unit=""):
    return "—" if v is None else format(v, spec) + unit


def gather(out):
    grids = {row: read_job(out, job) for row, job in GRIDS.items()}
    truth = {k: read_job(out, job) for k, job in TRUTH.items()}
    headings = {row: read_job(out, job) for row, job in HEADINGS.items()}
    suite = {(c, r): read_job(out, f"robot-suite-{c}-{r}") for c, _ in CONDITIONS for r, _ in ROWS}
    return grids, truth, headings, suite


def min_heading_c50(cell):
    if cell is None:
        return None
    vals = [v for v in cell["c50"].values() if v is not None]
    return min(vals) if vals else None


def acceptance(grids, truth, headings, suite, recipe):
    """Each acceptance line for `recipe` (a RECIPES key): (what, measured, holds); holds is None
    while not measured (and for the suite's lines of a recipe it does not measure)."""
    checks = []
    g = grids[recipe]
    truth = truth[recipe]
    row = RECIPES[recipe][4]
    checks.append(("paper grid from the estimator ≥ 80 %", fmt(g and g["grid"], ".2f"),
                   None if g is None else g["grid"] >= GRID_MIN))
    b = grids["backbone"]
    if g is None or b is None:
        checks.append(("every direction's c50 ≥ the backbone's", "—", None))
    else:
        low = [d for d, x, y in zip(DIRECTIONS, c50_of(g), c50_of(b))
               if x is not None and y is not None and x < y]
        checks.append(("every direction's c50 ≥ the backbone's",
                       "below in " + ", ".join(low) if low else "all", not low))
    h = min_heading_c50(headings[recipe])
    checks.append(("16-heading minimum c50 ≥ 4.0 m/s", fmt(h, ".2f"),
                   None if h is None else h >= HEADING_C50_MIN))
    checks.append(("paper grid on noisy truth ≥ 82 %", fmt(truth and truth["grid"], ".2f"),
                   None if truth is None else truth["grid"] >= TRUTH_MIN))
    for c in SURVIVAL_CONDITIONS:
        r = suite[(c, row)] if row else None
        bb, s0 = (suite[(c, k)] for k in ("backbone", "s0"))
        label = dict(CONDITIONS)[c]
        if None in (r, bb, s0):
            checks.append((f"{label}: survival ≥ backbone's and seed 0's", "—", None))
            continue
        checks.append((f"{label}: survival ≥ backbone's and seed 0's",
                       f"{r['grid']:.1f} vs {bb['grid']:.1f} / {s0['grid']:.1f} %",
                       r["grid"] >= bb["grid"] and r["grid"] >= s0["grid"]))
    r = suite[("latency10ms", row)] if row else None
    v = r and r["speed"]
    checks.append(("10 ms latency: survivors' speed ≥ 0.7 m/s at 0.8", fmt(v, ".3f"),
                   None if v is None else v >= LATENCY_SPEED_MIN))
    r = suite[("latency20ms", row)] if row else None
    checks.append(("20 ms latency: undisturbed survival ≥ 90 %", fmt(r and r["undisturbed"], ".1f"),
                   None if r is None else r["undisturbed"] >= LATENCY_WALK_MIN))
    return checks


def grid_labels():
    """(GRIDS key, label) of the grid table's rows: the three references, then the recipes."""
    return [(r, label) for r, label in ROWS if r not in POLICY_ROWS] + [
        (k, v[0]) for k, v in RECIPES.items()]


def markdown(grids, truth, headings, suite, recipe):
    lines = ["## Paper grid from the robot's estimator (100 episodes a cell)", "",
             "| controller | grid survival | c50 " + " / ".join(DIRECTIONS) + " (m/s) |",
             "|---|---:|---|"]
    rows = [(grids[k], label) for k, label in grid_labels()]
    rows += [(truth[k], v[0] + ", noisy truth") for k, v in RECIPES.items()]
    for g, label in rows:
        lines.append(f"| {label} | {fmt(g and g['grid'], '.2f', ' %')} | "
                     + " / ".join(fmt(v, ".2f") for v in c50_of(g)) + " |")
    lines += ["", "## 16 headings (20 episodes a cell): the smallest c50 over the headings", ""]
    for row, label in grid_labels():
        if row in headings:
            lines.append(f"- {label}: {fmt(min_heading_c50(headings[row]), '.2f', ' m/s')}")
    lines += ["", "## Conditions (quick grid; 20 undisturbed trials at 0.8 m/s)", "",
              "Each cell: quick-grid survival · undisturbed survival · forward speed of the "
              "trials that did not fall (falls of the 20, if any).", "",
              "| condition | " + " | ".join(label for _, label in ROWS) + " |",
              "|---" * (len(ROWS) + 1) + "|"]
    for c, clabel in CONDITIONS:
        cells = []
        for r, _ in ROWS:
            x = suite[(c, r)]
            if x is None:
                cells.append("—")
                continue
            fell = f" ({x['fell']} fell)" if x["fell"] else ""
            cells.append(f"{x['grid']:.1f} % · {x['undisturbed']:.0f} % · "
                         f"{fmt(x['speed'], '.3f', ' m/s')}{fell}")
        lines.append(f"| {clabel} | " + " | ".join(cells) + " |")
    lines += ["", f"## The issue's acceptance: {RECIPES[recipe][0]}", "",
              "| condition | measured | holds |", "|---|---|---|"]
    for what, measured, holds in acceptance(grids, truth, headings, suite, recipe):
        mark = "not measured yet" if holds is None else ("yes" if holds else "**no**")
        lines.append(f"| {what} | {measured} | {mark} |")
    missing = [k for k, v in suite.items() if v is None]
    if missing:
        lines += ["", f"not measured yet: {len(missing)} of {len(suite)} condition jobs"]
    return "\n".join(lines) + "\n"


def atomic_json(path, data):
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp, path)


def figure(suite, out_dir, locoref):
    rows = [(r, label) for r, label in ROWS if any(suite[(c, r)] for c, _ in CONDITIONS)]
    if not rows:
        print("no condition measured yet: no figure", file=sys.stderr)
        return
    val = lambda r, c, f: None if suite[(c, r)] is None else suite[(c, r)][f]  # noqa: E731
    data = {
        "terrains": [label for _, label in CONDITIONS],
        "rows": [{"label": label,
                  "grid": [val(r, c, "grid") for c, _ in CONDITIONS],
                  "undisturbed": [val(r, c, "undisturbed") for c, _ in CONDITIONS],
                  "speed": [val(r, c, "speed") for c, _ in CONDITIONS]} for r, label in rows],
        "commanded_speed": COMMANDED,
    }
    spec = os.path.join(out_dir, "robot-suite-figure.json")
    atomic_json(spec, data)
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        subprocess.run([locoref, "plot-terrain", spec, "--out", tmp], check=True,
                       stdout=subprocess.DEVNULL)
        for ext in ("png", "svg"):
            shutil.move(os.path.join(tmp, f"terrain.{ext}"),
                        os.path.join(out_dir, f"robot-suite.{ext}"))


def main():
    args = sys.argv[1:]
    if not args or args[0].startswith("-"):
        sys.exit(__doc__)
    out = args[0]
    if not os.path.isdir(out):
        sys.exit(f"robot_suite_table.py: {out}: no such folder (the plan's --out)")
    opts = dict(zip(args[1::2], args[2::2]))
    unknown = set(opts) - {"--recipe", "--json", "--figure", "--locoref"}
    if unknown or len(args[1:]) % 2:
        sys.exit(f"robot_suite_table.py: unknown or incomplete options {sorted(unknown) or args[-1:]}")
    recipe = opts.get("--recipe", "mix")
    if recipe not in RECIPES:
        sys.exit(f"robot_suite_table.py: --recipe {recipe}: expected one of {sorted(RECIPES)}")
    grids, truth, headings, suite = gather(out)
    print(markdown(grids, truth, headings, suite, recipe), end="")
    if "--json" in opts:
        atomic_json(opts["--json"], {
            "grids": grids, "truth": truth, "headings": headings,
            "suite": {f"{c}/{r}": v for (c, r), v in suite.items()},
            "recipe": recipe,
            "acceptance": [{"check": w, "measured": m, "holds": h}
                           for w, m, h in acceptance(grids, truth, headings, suite, recipe)],
        })
    if "--figure" in opts:
        figure(suite, opts["--figure"], opts.get("--locoref", "target/release/locoref"))


if __name__ == "__main__":
    main()
