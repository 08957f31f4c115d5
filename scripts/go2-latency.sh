#!/usr/bin/env bash
# Forward speed and survival of `locoref go2` against the reading latency of the simulator
# stand-in (docs/go2.md): for each controller and each LowState delay (in 2 ms ticks; 2.5
# alternates 2 and 3), one lockstep run over loopback DDS: stand up from lying, walk at
# 0.8 m/s on the remote's stick, the six 0.5 m/s pushes, damp, lie down. Prints a Markdown
# table; the runs' logs stay in $OUT (default target/go2-latency).
# Usage: scripts/go2-latency.sh [PYTHON] (default target/pyenv/bin/python; needs
# scripts/setup-dds.sh) — environment: CONTROLLERS="backbone proposed", DELAYS="0 1 2.5 5".
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
py="${1:-target/pyenv/bin/python}"
bin=target/release/locoref
out="${OUT:-target/go2-latency}"
mkdir -p "$out"
printf '[go2]\nwatchdog = 0.25\n' > "$out/go2.toml"
echo "| controller | reading latency | mean forward speed 6–16 s (m/s) | survived the six pushes | loop period p50/p99 (ms) |"
echo "| --- | --- | --- | --- | --- |"
domain=70
for c in ${CONTROLLERS:-backbone proposed}; do
  for d in ${DELAYS:-0 1 2.5 5}; do
    domain=$((domain + 1))
    run="$out/$c-$d"
    mkdir -p "$run"
    "$bin" go2 --interface lo --domain "$domain" --controller "$c" --go2-config "$out/go2.toml" \
      --log "$run/log.csv" > "$run/go2.out" 2> "$run/go2.err" &
    pid=$!
    timeout 300 "$py" python/locoref/go2sim.py --domain "$domain" --lockstep --start lying \
      --duration 31.5 --state-delay "$d" --press 1:start --press 4:a --stick 4:ly=0.4 \
      --push 17:0.5,0,0 --push 19:-0.5,0,0 --push 21:0,0.5,0 --push 23:0,-0.5,0 \
      --push 25:0,0,0.5 --push 27:0,0,-0.5 --stick 28:ly=0 --press 28.5:b --press 29:x \
      --sigint "$pid@31.2" --truth "$run/truth.csv" --summary "$run/summary.json" \
      > /dev/null 2> "$run/sim.err" || true
    wait "$pid" || true
    "$py" - "$run" "$c" "$d" <<'PY'
import csv, sys
run, c, d = sys.argv[1:]
rows = list(csv.DictReader(open(run + "/truth.csv")))
walk = [float(r["vx_b"]) for r in rows if 6 <= float(r["t"]) < 16]
fell = [r for r in rows if 4.5 <= float(r["t"]) < 28.5 and (float(r["z"]) < 0.2 or abs(float(r["roll"])) > 0.6 or abs(float(r["pitch"])) > 0.6)]
log = list(csv.DictReader(open(run + "/log.csv")))
faults = sorted({r["cause"] for r in log if r["cause"] not in ("start", "operator", "done", "exit")})
per = sorted(float(r["period"]) * 1e3 for r in log if r["sent"] == "1" and r["mode"] == "walk")
p = lambda q: per[min(len(per) - 1, int(q * (len(per) - 1)))] if per else float("nan")
ok = "yes" if not fell and not faults else "no" + (f" (fell at {fell[0]['t']} s)" if fell else "") + (f" (guards: {', '.join(faults)})" if faults else "")
print(f"| {c} | {float(d) * 2:g} ms ({d} ticks) | {sum(walk) / max(1, len(walk)):.3f} | {ok} | {p(0.5):.2f} / {p(0.99):.2f} |")
PY
  done
done
