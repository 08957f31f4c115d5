#!/usr/bin/env bash
# Installs a built locoref wheel into a fresh venv and runs it where no Rust toolchain is on
# PATH and the working directory is outside the repository:
#   bash scripts/test-wheel.sh target/wheels/locoref-0.1.0-*.whl
set -euo pipefail
wheel="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
[ -f "$wheel" ] || { echo "test-wheel: no wheel at $1" >&2; exit 1; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet "$wheel"
cd "$work"
# Only the venv and the system's own folders: no ~/.cargo/bin, no rustup.
env -i HOME="$work" PATH="$work/venv/bin:/usr/bin:/bin" LOCOREF_CACHE_DIR="$work/cache" \
  "$work/venv/bin/python" - <<'PY'
import os, shutil
assert shutil.which("cargo") is None and shutil.which("rustc") is None, "a Rust toolchain is on PATH"
assert not os.path.exists("reproduction")
import locoref
fig = locoref.Controller("proposed").episode(duration=2.0, push=[0.0, 0.5, 0.0], push_time=1.0)
assert fig["survived"], fig
assert abs(fig["mean_forward_speed"] - 0.8) < 0.2, fig
# the paper's other two training seeds come with it
for seed in (1, 2):
    f = locoref.Controller(f"proposed:s{seed}").episode(duration=2.0, push=[0.0, 0.5, 0.0], push_time=1.0)
    assert f["survived"], (seed, f)
assert len(os.listdir(os.path.join("cache", "policies"))) == 3
try:
    locoref.Controller("proposed:local").episode(duration=1.0)
except Exception as e:
    assert os.path.join(os.getcwd(), "reproduction") in str(e), e
else:
    raise AssertionError("proposed:local ran without a ./reproduction")
print(f"test-wheel: {os.path.basename(locoref.__file__)} from a clean venv, no Rust on PATH: "
      f"proposed (and seeds 1, 2) survived a 0.5 m/s push, {fig['mean_forward_speed']:.3f} m/s")
PY
