#!/usr/bin/env bash
# Installs what the Go2 DDS tests need (idempotent): Debian's Cyclone DDS 0.10.2 (the version
# the robot runs) and, into the Python interpreter given as $1 (default: target/pyenv's, created
# if missing), the `cyclonedds==0.10.2` Python package built against it, plus the simulator
# stand-in's own needs (mujoco==3.17.0, numpy). Run as root for the apt part (CI does); without
# root and without cyclonedds-dev it says what to install and exits 1.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
py="${1:-target/pyenv/bin/python}"
if [ ! -x "$py" ]; then
  python3 -m venv "$(dirname "$(dirname "$py")")"
fi
# the binding's C extension needs a compiler and the interpreter's headers
pkgs="cyclonedds-dev cyclonedds-tools gcc"
if ! "$py" -c "import os, sysconfig, sys; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()['include'], 'Python.h')))"; then
  pkgs="$pkgs python3-dev"
fi
missing=""
for p in $pkgs; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get update -qq
    # shellcheck disable=SC2086
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing
  else
    echo "setup-dds.sh: missing Debian packages:$missing (run as root, or apt-get install them)" >&2
    exit 1
  fi
fi
# The Python binding builds against a folder laid out as a Cyclone install: the Debian files.
home="${CYCLONEDDS_HOME:-target/cyclonedds-home}"
if [ -z "${CYCLONEDDS_HOME:-}" ]; then
  multiarch="$(gcc -print-multiarch 2>/dev/null || echo x86_64-linux-gnu)"
  mkdir -p "$home"
  ln -sfn /usr/include "$home/include"
  ln -sfn /usr/bin "$home/bin"
  ln -sfn "/usr/lib/$multiarch" "$home/lib"
  home="$(cd "$home" && pwd -P)"
fi
have() { "$py" -c "import importlib.metadata as m, sys; sys.exit(m.version('$1') != '$2')" 2>/dev/null; }
if ! have cyclonedds 0.10.2; then
  CYCLONEDDS_HOME="$home" "$py" -m pip install --quiet --no-binary cyclonedds cyclonedds==0.10.2
fi
have mujoco 3.17.0 || "$py" -m pip install --quiet mujoco==3.17.0
"$py" -c "import numpy" 2>/dev/null || "$py" -m pip install --quiet numpy
"$py" -c "import cyclonedds, mujoco; from cyclonedds.domain import DomainParticipant; print('setup-dds.sh: cyclonedds', __import__('importlib.metadata').metadata.version('cyclonedds'), 'mujoco', mujoco.__version__)"
