#!/usr/bin/env bash
# Sets up MuJoCo (once) and runs the whole test suite.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-mujoco.sh
# Figures (locoref-eval) render text with a system TrueType font (or $LOCOREF_FONT).
font=/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf
if [ -z "${LOCOREF_FONT:-}" ] && [ ! -f "$font" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get update -qq && apt-get install -y -qq --no-install-recommends fonts-dejavu-core
  else
    echo "test.sh: no font at $font; install fonts-dejavu-core or set LOCOREF_FONT=/path/to/font.ttf" >&2
  fi
fi
# The replay's browser test needs headless Chromium (Debian: apt-get install chromium); without
# it that test is skipped.
if [ -z "${LOCOREF_CHROMIUM:-}" ] && ! command -v chromium >/dev/null && ! command -v chromium-browser >/dev/null; then
  echo "test.sh: no Chromium found: replay_plays_in_headless_chromium will be SKIPPED (apt-get install chromium, or set LOCOREF_CHROMIUM)" >&2
fi
# The Go2 DDS tests' Python (target/pyenv): Cyclone DDS 0.10.2, the robot's version (Debian's
# cyclonedds-dev, apt as root) and its Python binding built against it, mujoco, numpy. Without
# root and the Debian package the DDS tests skip with a message (fail under
# LOCOREF_REQUIRE_DDS=1, as in CI).
bash scripts/setup-dds.sh target/pyenv/bin/python || [ "${LOCOREF_REQUIRE_DDS:-0}" != 1 ]
# The Rust suite (the Python extension crate is tested through Python below).
cargo test --workspace --exclude locoref-py --locked "$@"
# The Python package: one wheel built by maturin (through python/_build's PEP 517 backend),
# installed the way users install it into its own venv for the pytest suite (which calls the
# release binary for the CLI side of its comparisons) ...
venv=target/pyenv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
rm -rf target/wheels
"$venv/bin/python" -m pip wheel --quiet --no-deps ./python -w target/wheels
wheel="$(ls target/wheels/locoref-*.whl)"
"$venv/bin/python" -m pip install --quiet --force-reinstall --no-deps "$wheel"
"$venv/bin/python" -m pip install --quiet "$wheel[test,ray]"
# ... and into a clean venv where no Rust toolchain is reachable, run from outside the
# repository: the shipped policy and libmujoco come with the wheel and its dependencies.
bash scripts/test-wheel.sh "$wheel"
cargo build --release --locked --bin locoref
LOCOREF_BIN="$PWD/target/release/locoref" "$venv/bin/python" -m pytest -q python/tests
