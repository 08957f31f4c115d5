#!/usr/bin/env bash
# Installs libmujoco.so (MuJoCo 3.17.0) into third_party/mujoco/lib/ from the PyPI wheel
# mujoco==3.17.0. Idempotent, checksum-verified, needs no root. Only PyPI is contacted.
set -euo pipefail

MUJOCO_VERSION="3.17.0"
WHEEL="mujoco-${MUJOCO_VERSION}-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl"
WHEEL_SHA256="d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874"
LIB_SHA256="23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad"

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
libdir="$root/third_party/mujoco/lib"
lib="$libdir/libmujoco.so.${MUJOCO_VERSION}"

sha() { python3 -c 'import hashlib,sys; print(hashlib.sha256(open(sys.argv[1],"rb").read()).hexdigest())' "$1"; }

if [ -f "$lib" ] && [ "$(sha "$lib")" = "$LIB_SHA256" ] && [ -L "$libdir/libmujoco.so" ]; then
  exit 0
fi

if [ "$(uname -s)-$(uname -m)" != "Linux-x86_64" ]; then
  echo "setup-mujoco: only Linux x86_64 is supported by this script (got $(uname -s)-$(uname -m))" >&2
  exit 1
fi

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "setup-mujoco: downloading the mujoco==${MUJOCO_VERSION} wheel from PyPI" >&2
python3 -m pip download --quiet --no-deps --only-binary=:all: \
  --platform manylinux_2_28_x86_64 --python-version 3.11 --implementation cp --abi cp311 \
  -d "$tmp" "mujoco==${MUJOCO_VERSION}"
whl="$tmp/$WHEEL"
if [ ! -f "$whl" ]; then
  echo "setup-mujoco: expected wheel $WHEEL not found; pip fetched: $(ls "$tmp")" >&2
  exit 1
fi
got="$(sha "$whl")"
if [ "$got" != "$WHEEL_SHA256" ]; then
  echo "setup-mujoco: wheel checksum mismatch: expected $WHEEL_SHA256, got $got" >&2
  exit 1
fi
mkdir -p "$libdir"
python3 - "$whl" "$lib.tmp" <<'PY'
import sys, zipfile
with zipfile.ZipFile(sys.argv[1]) as z, open(sys.argv[2], "wb") as out:
    out.write(z.read("mujoco/libmujoco.so.3.17.0"))
PY
got="$(sha "$lib.tmp")"
if [ "$got" != "$LIB_SHA256" ]; then
  rm -f "$lib.tmp"
  echo "setup-mujoco: libmujoco checksum mismatch: expected $LIB_SHA256, got $got" >&2
  exit 1
fi
chmod 755 "$lib.tmp"
mv -f "$lib.tmp" "$lib"
ln -sfn "libmujoco.so.${MUJOCO_VERSION}" "$libdir/libmujoco.so"
echo "setup-mujoco: installed $lib" >&2
