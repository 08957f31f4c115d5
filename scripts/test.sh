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
cargo test --workspace --locked "$@"
