#!/usr/bin/env bash
# The backbone acceptance runs of docs/results/backbone.md: 20 random initial states at
# 0.8 m/s for 20 s, the command sweep, and the six 0.5 m/s pushes. Prints one line per run.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bin=target/release/locoref
[ -x "$bin" ] || cargo build --release --locked -p locoref
echo "== 0.8 m/s, 20 s, seeds 0..19"
for s in $(seq 0 19); do "$bin" run --vx 0.8 --duration 20 --seed "$s" | sed -n 3p | sed "s/^run /seed $s/"; done
echo "== command sweep, 20 s each"
for a in "--vx 0" "--vx 0.5" "--vx 1.0" "--vx 0.5 --vy 0.2" "--vx 0.5 --vy -0.2" "--vx 0.5 --yaw-rate 0.2" "--vx 0.5 --yaw-rate -0.2"; do
  printf '%-28s ' "$a"; "$bin" run $a --duration 20 --seed 3 | sed -n 3,4p | paste -sd' ' | cut -c30-200
done
echo "== 0.5 m/s pushes after three gait cycles (t = 1.2 s), 5.5 s window"
for p in 0.5,0,0 -0.5,0,0 0,0.5,0 0,-0.5,0 0,0,0.5 0,0,-0.5; do
  printf '%-12s ' "$p"; "$bin" run --duration 6.7 --seed 1 --push="$p" | sed -n 3p | cut -c30-
done
