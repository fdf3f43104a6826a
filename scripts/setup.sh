#!/usr/bin/env bash
# Set up a virtual environment in .venv with tmm_prob.
#   bash scripts/setup.sh                  # what `tmm-prob demo` needs: the package and its core dependencies (no torch)
#   bash scripts/setup.sh dev              # everything the tests need: all extras plus the test tools
#   bash scripts/setup.sh all              # all extras (perception, assist, cluster, ros, notebooks), no test tools
#   bash scripts/setup.sh perception,ros   # any extras by name
# It installs the system library open3d needs (Debian package libusb-1.0-0) where it is missing; with `dev` also
# the headless browser a report test uses (Debian package chromium) where `chromium` is not on PATH — a failure
# there is only a warning, as that test skips without it.  torch is pinned through constraints.txt (the CPU build
# on the project's package index), never as a hard requirement.
# Environment:
#   VENV=DIR              where to create the environment (default .venv, relative to the repository root)
#   PYTHON=python3.X      the interpreter that creates it (default python3)
#   TORCH_INDEX_URL=URL   install torch from this index first, e.g. https://download.pytorch.org/whl/cpu for the
#                         CPU build where the default index (public PyPI) would give the multi-GB CUDA build
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-}"
venv="${VENV:-.venv}"

apt_updated=""
apt_install() {  # apt_install PACKAGE...: apt-get update (once per run), then install; sudo when not root
  local sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  if [ -z "$apt_updated" ]; then
    $sudo apt-get update -qq || return 1
    apt_updated=1
  fi
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@"
}

has_extra() {  # has_extra NAME...: whether the requested extras name any of these
  local name
  for name in "$@"; do
    case ",${extras}," in *",${name},"*) return 0 ;; esac
  done
  return 1
}

# open3d (a core dependency: the simulator renders with it) loads libusb-1.0.so.0.  (No `grep -q`: it stops
# reading at the first match, ldconfig then dies of SIGPIPE and pipefail would report the library missing.)
if ! ldconfig -p 2>/dev/null | grep -F 'libusb-1.0.so.0' >/dev/null; then
  echo "==> installing libusb-1.0-0 (the system library open3d needs)"
  apt_install libusb-1.0-0
fi
if has_extra dev && ! command -v chromium >/dev/null 2>&1; then
  echo "==> installing chromium (headless browser for a report test)"
  apt_install chromium || echo "warning: could not install chromium; the test that needs it will be skipped" >&2
fi

PY="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  echo "==> creating the virtual environment $venv"
  "$PY" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --upgrade "pip>=24"
if [ -n "${TORCH_INDEX_URL:-}" ] && has_extra dev all perception assist; then
  echo "==> installing torch from $TORCH_INDEX_URL"
  "$venv/bin/python" -m pip install -c constraints.txt --index-url "$TORCH_INDEX_URL" torch
fi
target="."
if [ -n "$extras" ]; then target=".[${extras}]"; fi
echo "==> installing tmm_prob (${extras:-core dependencies only}) into $venv"
"$venv/bin/python" -m pip install -c constraints.txt -e "$target"
