#!/usr/bin/env bash
# Makes the replay screenshots in docs/replay/: the backbone recovering from a 2.5 m/s left push
# and MPC+WBIC falling after the same push (seed 0, push at 1.2 s), with headless Chromium.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
chrome="${LOCOREF_CHROMIUM:-$(command -v chromium || command -v chromium-browser || true)}"
if [ -z "$chrome" ]; then
  echo "replay-screenshots.sh: no Chromium (apt-get install chromium, or set LOCOREF_CHROMIUM)" >&2
  exit 1
fi
bin=target/release/locoref
[ -x "$bin" ] || cargo build --release --locked
out=docs/replay
mkdir -p "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" replay --controller backbone --push 0,2.5,0 --push-time 1.2 --duration 6 --out "$tmp/backbone.html"
"$bin" replay --controller mpc --push 0,2.5,0 --push-time 1.2 --duration 6 --out "$tmp/mpc.html"
shot() { # HTML, PNG, time (s)
  "$chrome" --headless --no-sandbox --enable-unsafe-swiftshader --use-angle=swiftshader \
    --hide-scrollbars --window-size=1400,850 --virtual-time-budget=10000 \
    --screenshot="$2" "file://$tmp/$1?t=$3&paused" 2>/dev/null
}
shot backbone.html "$out/backbone-left-2.5-recovery.png" 1.45
shot mpc.html "$out/mpc-left-2.5-fall.png" 1.452
ls -l "$out"/*.png
