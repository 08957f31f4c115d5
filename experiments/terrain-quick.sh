#!/usr/bin/env bash
# Issue 44 item 4, first measurements: the backbone and the shipped seed-0 policy, each with the
# paper's flat-floor references and with [controller.ground] (touchdowns and body height on the
# local ground plane), on the plane, rough ground (2 cm), a 10° slope up and down and 5 cm
# steps up: a quick grid (six directions × 1-4 m/s × EPISODES, no extension) and NOMINAL
# undisturbed episodes each; then the table (experiments/terrain_table.py).
# Usage: experiments/terrain-quick.sh [OUT] [EPISODES] [NOMINAL]   (default runs/terrain-quick 5 10)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
out=${1:-runs/terrain-quick} episodes=${2:-5} nominal=${3:-10}
bin=${LOCOREF:-target/release/locoref}
mkdir -p "$out"
declare -A terrains=(
  [plane]=""
  [rough2]="--set terrain.kind=rough --set terrain.amplitude=0.02"
  [slope10up]="--set terrain.kind=slope --set terrain.angle_deg=10"
  [slope10down]="--set terrain.kind=slope --set terrain.angle_deg=10 --set terrain.direction=down"
  [steps5up]="--set terrain.kind=steps --set terrain.step_height=0.05 --set terrain.resolution=0.02 --set terrain.length=16 --set terrain.width=3"
)
ground="--set controller.ground.footholds=true --set controller.ground.body_height=true"
for controller in backbone proposed; do
  for refs in flat ground; do
    for t in plane rough2 slope10up slope10down steps5up; do
      dir="$out/$controller-$refs-$t"
      extra=${terrains[$t]}
      [ "$refs" = ground ] && extra="$extra $ground"
      # shellcheck disable=SC2086
      nice -n 10 "$bin" eval --controller "$controller" --grid quick --episodes "$episodes" \
        --no-extension --nominal "$nominal" $extra --out "$dir" > "$dir.log" 2>&1
      echo "done $dir"
    done
  done
done
python3 experiments/terrain_table.py "$out"
