#!/usr/bin/env bash
# Command tracking of a policy over undisturbed seeds: `locoref run` episodes at a fixed
# forward command, then the per-seed mean forward speeds and whether each lies within the
# tolerance. Usage: experiments/tracking.sh CONTROLLER OUT_DIR [VX] [SEEDS] [TOL] [DURATION]
#   experiments/tracking.sh policy:runs/joint-short-s0/final.safetensors docs/results/jointspace-short/tracking
set -euo pipefail
controller="$1"; out="$2"; vx="${3:-0.8}"; seeds="${4:-20}"; tol="${5:-0.1}"; duration="${6:-20}"
bin="${LOCOREF_BIN:-target/release/locoref}"
mkdir -p "$out"
for ((s = 0; s < seeds; s++)); do
  "$bin" run --controller "$controller" --vx "$vx" --duration "$duration" --seed "$s" \
    --json "$out/seed$s.json" > /dev/null
done
python3 - "$out" "$vx" "$seeds" "$tol" "$controller" <<'PY'
import json, sys, os
out, vx, seeds, tol, controller = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
rows = [json.load(open(os.path.join(out, f"seed{s}.json"))) for s in range(seeds)]
speeds = [r["mean_forward_speed"] for r in rows]
ok = [r["survived"] and abs(v - vx) <= tol for r, v in zip(rows, speeds)]
summary = {
    "controller": controller, "command_vx": vx, "seeds": seeds, "tolerance": tol,
    "survived": sum(r["survived"] for r in rows),
    "within_tolerance": sum(ok),
    "mean_forward_speed": sum(speeds) / len(speeds),
    "min_forward_speed": min(speeds), "max_forward_speed": max(speeds),
    "mean_lateral_speed": sum(r["mean_lateral_speed"] for r in rows) / len(rows),
    "mean_torque_rms": sum(r["torque_rms"] for r in rows) / len(rows),
    "per_seed_forward_speed": speeds,
}
tmp = os.path.join(out, "summary.json.tmp")
json.dump(summary, open(tmp, "w"), indent=2)
os.replace(tmp, os.path.join(out, "summary.json"))
print(f"{controller}: {summary['within_tolerance']}/{seeds} seeds within ±{tol} m/s of {vx} m/s; "
      f"survived {summary['survived']}/{seeds}; forward speed mean {summary['mean_forward_speed']:.3f} "
      f"[{summary['min_forward_speed']:.3f}, {summary['max_forward_speed']:.3f}] m/s")
PY
