#!/usr/bin/env bash
# Long fuzz campaigns over every reader of outside data (docs/reliability.md).
#
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET ...]     (default: 300 s, every target)
#
# With a nightly toolchain and cargo-fuzz (cargo install cargo-fuzz): coverage-guided libFuzzer
# runs of fuzz/, one target after another at nice 10. Corpora live in fuzz/corpus/TARGET/
# (seeded from the repository's files by the test suite's seed generator), failures in
# fuzz/artifacts/TARGET/, each run's log and final statistics in fuzz/artifacts/TARGET/log.txt.
# Without them, or with LOCOREF_FUZZ_STABLE=1: the test suite's mutation harness
# (crates/locoref/tests/fuzz_inputs.rs) for that long per target, on the stable toolchain.
# A failing input found either way goes to fuzz/regressions/TARGET-NAME with the fix, where
# the test suite replays it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
secs="${1:-300}"
shift || true
all=(checkpoint onnx_export config_toml set_overrides plan_file results_json cell_cache
  shard_merge replay_from_eval deploy_readings)
if [ "$#" -gt 0 ]; then targets=("$@"); else targets=("${all[@]}"); fi
root="$PWD"
export LD_LIBRARY_PATH="$root/third_party/mujoco/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
if [ "${LOCOREF_FUZZ_STABLE:-0}" != 1 ] && command -v cargo-fuzz >/dev/null \
  && rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
  LOCOREF_FUZZ_CORPUS="$root/fuzz/corpus" nice -n 10 cargo test --release -p locoref \
    --test fuzz_inputs -- --ignored write_seed_corpora --quiet
  # no sanitizer (the readers are safe Rust; a panic is the failure looked for), debug
  # assertions on (integer overflow panics)
  (cd fuzz && nice -n 10 cargo +nightly fuzz build -s none -a)
  for t in "${targets[@]}"; do
    mkdir -p "fuzz/artifacts/$t"
    echo "== $t: $secs s"
    # the built binary itself (cargo fuzz run would rebuild after any source change);
    # -rss_limit_mb: no input may grow the process past 1 GiB; -timeout: 20 s per input is a hang
    nice -n 10 "fuzz/target/x86_64-unknown-linux-gnu/release/$t" "fuzz/corpus/$t" \
      -artifact_prefix="fuzz/artifacts/$t/" -max_total_time="$secs" -rss_limit_mb=1024 \
      -timeout=20 -print_final_stats=1 \
      >"fuzz/artifacts/$t/log.txt" 2>&1 || { tail -40 "fuzz/artifacts/$t/log.txt"; exit 1; }
    grep -E 'stat::number_of_executed_units|stat::peak_rss_mb|Done [0-9]+ runs' \
      "fuzz/artifacts/$t/log.txt" || true
  done
else
  list="$(IFS=,; echo "${targets[*]}")"
  LOCOREF_FUZZ_SECS="$secs" LOCOREF_FUZZ_TARGETS="$list" nice -n 10 cargo test --release \
    -p locoref --test fuzz_inputs -- --test-threads=1 --nocapture 2>&1 | grep -E 'fuzz target|test result'
fi
