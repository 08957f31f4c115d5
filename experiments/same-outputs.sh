#!/usr/bin/env bash
# Runs the same small jobs with two locoref binaries and compares their outputs byte for
# byte (wall times and the git revision recorded in checkpoints aside): `run --json`, a quick
# grid's results.json, report figures' inputs and cell cache, two training iterations'
# metrics and checkpoint tensors (one thread, same seed), the same for the joint-space baseline
# (configs/jointspace.toml, pushes and command resampling made frequent enough to happen), two
# iterations in the robot world (configs/robot-axes.toml: the estimator in the loop),
# those checkpoints run and (joint-space) evaluated as policies, the printed output of a tiny
# plan run and of replays (timings masked), and
# `reproduce --status` of a plan
# folder (of $PLAN, default configs/reproduce-paper.toml: each job's state, progress and result). Usage: experiments/same-outputs.sh OLD_BIN NEW_BIN [PLAN_OUT]
set -euo pipefail
old=$1 new=$2 plan_out=${3:-reproduction}
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# a binary copied out of target/ (the old build) no longer finds libmujoco through its rpath
export LD_LIBRARY_PATH="$root/third_party/mujoco/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail=0
same() { # label file_a file_b
  if cmp -s "$2" "$3"; then echo "same      $1"; else echo "DIFFERENT $1 ($2 vs $3)"; fail=1; fi
}
strip_json() { python3 -c '
import json,sys
v=json.load(open(sys.argv[1]))
def drop(x):
    if isinstance(x,dict):
        return {k:drop(w) for k,w in x.items() if not (k.startswith("wall") or k in ("git_revision","rollout_s","update_s","env_fps","session_wall_seconds","mean_rollout_seconds","mean_update_seconds","mean_env_fps","rollout_policy_s","update_gflops"))}
    if isinstance(x,list): return [drop(w) for w in x]
    return x
print(json.dumps(drop(v),sort_keys=True))' "$1"; }
tensors() { # a safetensors file's tensor bytes (hash), header and metadata but the git revision
  python3 - "$1" <<'PY'
import json,struct,sys,hashlib
d=open(sys.argv[1],'rb').read(); n=struct.unpack('<Q',d[:8])[0]; h=json.loads(d[8:8+n])
meta=h.pop('__metadata__',{})
print(hashlib.sha256(d[8+n:]).hexdigest(), json.dumps(h,sort_keys=True))
for k,v in sorted(meta.items()):
    if k!='metadata': print(k, v)
PY
}
for b in old new; do
  bin=${!b}
  "$bin" run --controller backbone --vx 0.6 --duration 4 --push 0,1.5,0 --seed 3 --json "$work/$b-run.json" >/dev/null
  strip_json "$work/$b-run.json" >"$work/$b-run.txt"
  "$bin" run --controller mpc --duration 3 --seed 1 --json "$work/$b-mpc.json" >/dev/null
  strip_json "$work/$b-mpc.json" >"$work/$b-mpc.txt"
  "$bin" eval --controller backbone --grid quick --episodes 1 --no-extension --nominal 1 --threads 2 \
    --out "$work/$b-eval" --json "$work/$b-eval.json" >/dev/null 2>&1
  strip_json "$work/$b-eval.json" >"$work/$b-eval.txt"
  "$bin" eval --controller mpc --grid quick --episodes 1 --no-extension --nominal 0 --threads 2 \
    --disturbance force-pulse --out "$work/$b-evalf" >/dev/null 2>&1
  "$bin" train --config configs/paper.toml --set train.envs=8 --set train.rollout_steps=64 \
    --set train.minibatch=128 --set train.total_transitions=1024 --set train.threads=1 \
    --set train.checkpoint_every=1 --seed 5 --out "$work/$b-train" --quiet >/dev/null
  for l in $(seq 1 2); do sed -n "${l}p" "$work/$b-train/metrics.jsonl" >"$work/$b-m$l.json"; strip_json "$work/$b-m$l.json" >"$work/$b-m$l.txt"; done
  tensors "$work/$b-train/final.safetensors" >"$work/$b-tensors.txt"
  "$bin" train --config configs/jointspace.toml --set train.envs=8 --set train.rollout_steps=64 \
    --set train.total_transitions=1024 --set train.threads=1 --set train.checkpoint_every=1 \
    --set env.joint.push_interval=0.3 --set env.joint.commands.resampling_time=0.4 \
    --set env.time_limit=0.8 --seed 5 --out "$work/$b-jtrain" --quiet >/dev/null
  for l in $(seq 1 2); do sed -n "${l}p" "$work/$b-jtrain/metrics.jsonl" >"$work/$b-jm$l.json"; strip_json "$work/$b-jm$l.json" >"$work/$b-jm$l.txt"; done
  tensors "$work/$b-jtrain/final.safetensors" >"$work/$b-jtensors.txt"
  # the robot world (configs/robot-axes.toml: the estimator with foot force and the impact
  # test in the loop, payload, latency, motors, gains, mixed 3-D pushes), init from seed 0
  "$bin" train --config configs/robot-axes.toml --set train.envs=8 --set train.rollout_steps=64 \
    --set train.minibatch=128 --set train.total_transitions=1024 --set train.threads=1 \
    --set train.checkpoint_every=1 --set env.time_limit=0.8 --seed 5 --out "$work/$b-rtrain" --quiet >/dev/null
  for l in $(seq 1 2); do sed -n "${l}p" "$work/$b-rtrain/metrics.jsonl" >"$work/$b-rm$l.json"; strip_json "$work/$b-rm$l.json" >"$work/$b-rm$l.txt"; done
  tensors "$work/$b-rtrain/final.safetensors" >"$work/$b-rtensors.txt"
  # the old binary's checkpoints acting through each interface (run: one supervised episode;
  # eval: a quick grid of the joint-space policy)
  "$bin" run --controller "policy:$work/old-train/final.safetensors" --vx 0.5 --duration 2 \
    --push 0,1.0,0 --seed 2 --json "$work/$b-prun.json" >/dev/null
  strip_json "$work/$b-prun.json" >"$work/$b-prun.txt"
  "$bin" run --controller "policy:$work/old-jtrain/final.safetensors" --vx 0.5 --duration 2 \
    --push 0,1.0,0 --seed 2 --json "$work/$b-jrun.json" >/dev/null
  strip_json "$work/$b-jrun.json" >"$work/$b-jrun.txt"
  "$bin" eval --controller "policy:$work/old-jtrain/final.safetensors" --grid quick --episodes 1 \
    --no-extension --nominal 1 --threads 2 --out "$work/$b-jeval" >/dev/null 2>&1
done
# printed output (timings masked): a tiny plan run and its status, replays of a run-style
# episode and of the force-pulse grid's failures
cat >"$work/plan.toml" <<'TOML'
[[job]]
name = "a"
kind = "train"
seed = 0
progress_every = 1024
progress_episodes = 1
sets = ["train.envs=8", "train.rollout_steps=32", "train.minibatch=128", "train.checkpoint_every=1", "train.epochs=1", "train.total_transitions=1024"]

[[job]]
name = "grid"
kind = "eval"
controllers = ["train:a"]
grid = "quick"
episodes = 1
no_extension = true
nominal = 0

[[job]]
name = "pulse"
kind = "eval"
controllers = ["mpc"]
grid = "quick"
episodes = 1
no_extension = true
nominal = 0
disturbance = "force_pulse"

[[job]]
name = "cmp"
kind = "report"
results = ["grid", "pulse"]
TOML
mask() { # file: timings masked, this binary's folder prefix unified
  python3 -c '
import re,sys
t=open(sys.argv[1]).read().replace(sys.argv[2],"WORK/")
for p in [r"fps \d+", r"(rollout|update) [\d.]+ ?s", r"\d+:\d\d:\d\d", r"[\d.]+ (tr|transitions)/s",
          r"elapsed \d+ s\s+eta \d+ s", r"Wall time: .*", r"wall \d+ s", r"(mean rollout|mean update) [\d.]+ s"]:
    t=re.sub(p,"#",t)
t=re.sub(r" {2,}"," ",t)  # table columns pad to the widest (masked) timing
print(t,end="")' "$1" "$2"; }
for b in old new; do
  bin=${!b}
  "$bin" reproduce --plan "$work/plan.toml" --out "$work/$b-plan" --threads 1 >"$work/$b-plan.out" 2>"$work/$b-plan.err"
  "$bin" reproduce --plan "$work/plan.toml" --out "$work/$b-plan" --status >"$work/$b-plan-status.out" 2>&1
  "$bin" replay --controller backbone --push 0,1.5,0 --push-time 1.0 --duration 2 \
    --out "$work/$b-r.html" --trajectory "$work/$b-r.csv" >"$work/$b-replay.out" 2>&1
  "$bin" replay --from-eval "$work/old-evalf" --failures 1 --out "$work/$b-fails" >"$work/$b-fails.out" 2>&1
  for f in plan.out plan.err plan-status.out replay.out fails.out; do mask "$work/$b-$f" "$work/$b-" >"$work/$b-$f.txt"; done
done
# old and new back to back: a plan still running moves on between reads far apart
for b in old new; do
  bin=${!b}
  if [ -d "$plan_out" ]; then
    "$bin" reproduce --plan "${PLAN:-configs/reproduce-paper.toml}" --out "$plan_out" --status --json "$work/$b-status.json" >/dev/null
    # what says the finished jobs stay valid: each job's state, note, progress and result
    # (rates, ETAs and their printed columns are timings)
    python3 -c '
import json,sys
s=json.load(open(sys.argv[1]))
keep=("name","state","note","progress","result")
print(json.dumps([{k:j.get(k) for k in keep} for j in s["jobs"]],sort_keys=True,indent=1))' \
      "$work/$b-status.json" >"$work/$b-status.txt"
  fi
done
same "run --json (backbone, pushed)" "$work/old-run.txt" "$work/new-run.txt"
same "run --json (mpc)" "$work/old-mpc.txt" "$work/new-mpc.txt"
same "eval --json (quick grid)" "$work/old-eval.txt" "$work/new-eval.txt"
same "eval results.json" "$work/old-eval/results.json" "$work/new-eval/results.json"
same "eval nominal.json" "$work/old-eval/nominal.json" "$work/new-eval/nominal.json"
same "eval results.csv" "$work/old-eval/results.csv" "$work/new-eval/results.csv"
same "force-pulse results.json" "$work/old-evalf/results.json" "$work/new-evalf/results.json"
for f in $(cd "$work/old-eval/cache" && find . -type f | sort); do
  same "eval cache $f" "$work/old-eval/cache/$f" "$work/new-eval/cache/$f"
done | sort | uniq -c -w9 | sed 's/^/  cache files: /'
diff -rq "$work/old-eval/cache" "$work/new-eval/cache" >/dev/null || { echo "DIFFERENT cell cache"; fail=1; }
diff -rq "$work/old-evalf/cache" "$work/new-evalf/cache" >/dev/null || { echo "DIFFERENT force-pulse cache"; fail=1; }
same "eval-setup.json" "$work/old-eval/eval-setup.json" "$work/new-eval/eval-setup.json"
same "train config.toml" "$work/old-train/config.toml" "$work/new-train/config.toml"
same "train iteration 1 metrics" "$work/old-m1.txt" "$work/new-m1.txt"
same "train iteration 2 metrics" "$work/old-m2.txt" "$work/new-m2.txt"
same "final checkpoint tensors + metadata" "$work/old-tensors.txt" "$work/new-tensors.txt"
same "joint-space train config.toml" "$work/old-jtrain/config.toml" "$work/new-jtrain/config.toml"
same "joint-space train iteration 1 metrics" "$work/old-jm1.txt" "$work/new-jm1.txt"
same "joint-space train iteration 2 metrics" "$work/old-jm2.txt" "$work/new-jm2.txt"
same "joint-space final checkpoint tensors + metadata" "$work/old-jtensors.txt" "$work/new-jtensors.txt"
same "robot-world train config.toml" "$work/old-rtrain/config.toml" "$work/new-rtrain/config.toml"
same "robot-world train iteration 1 metrics" "$work/old-rm1.txt" "$work/new-rm1.txt"
same "robot-world train iteration 2 metrics" "$work/old-rm2.txt" "$work/new-rm2.txt"
same "robot-world final checkpoint tensors + metadata" "$work/old-rtensors.txt" "$work/new-rtensors.txt"
same "run --json (structured policy)" "$work/old-prun.txt" "$work/new-prun.txt"
same "run --json (joint-space policy)" "$work/old-jrun.txt" "$work/new-jrun.txt"
same "joint-space policy eval results.json" "$work/old-jeval/results.json" "$work/new-jeval/results.json"
for f in plan.out plan.err plan-status.out replay.out fails.out; do
  same "printed: $f" "$work/old-$f.txt" "$work/new-$f.txt"
done
[ -f "$work/old-status.txt" ] && same "reproduce --status ($plan_out)" "$work/old-status.txt" "$work/new-status.txt"
exit $fail
