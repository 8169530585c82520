#!/usr/bin/env bash
# Set up affcli on a fresh Debian/Ubuntu machine with Python 3.11: the system library open3d needs,
# a virtual environment in .venv, torch (CPU build, pinned), and affcli itself (editable) with tests.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ldconfig -p 2>/dev/null | grep -q "libusb-1.0.so.0"; then
  echo "setup: installing libusb-1.0-0 (needed by open3d)" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq >/dev/null
  $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip 2>/dev/null || true
python -m pip install -q -c constraints.txt "torch==2.13.0" 2>&1 | grep -v "^WARNING: Location" || true
python -m pip install -q -c constraints.txt -e ".[test,ray]" 2>&1 | grep -v "^WARNING: Location" || true
python -c "import affcli, torch, pybullet, zarr, open3d" 2>/dev/null 1>&2 || { echo "setup: import check failed" >&2; exit 1; }
echo "setup: ok (.venv)" >&2
