#!/usr/bin/env bash
# Set up a virtual environment in .venv with tmm_prob and everything its tests need.
#   bash scripts/setup.sh            # the package with all extras (perception, assist, cluster, ros, notebooks)
#   bash scripts/setup.sh dev        # the same plus the test tools
# It installs the system library open3d needs (Debian package libusb-1.0-0) where it is missing,
# and pins torch through constraints.txt (the CPU build), never as a hard requirement.
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-all}"
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq libusb-1.0-0
fi
PY="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade "pip>=24"
.venv/bin/python -m pip install -q -c constraints.txt -e ".[${extras}]"
