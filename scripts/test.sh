#!/usr/bin/env bash
# Sets up MuJoCo (once) and runs the whole test suite.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-mujoco.sh
cargo test --workspace --locked "$@"
