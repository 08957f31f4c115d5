#!/usr/bin/env bash
# Sets up MuJoCo (once), builds locoref in release mode and runs the demo.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-mujoco.sh
cargo run --release --locked -p locoref -- demo "$@"
