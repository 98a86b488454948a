#!/usr/bin/env bash
# Set up grasplog from scratch (idempotent): system GL libraries for offscreen MuJoCo
# rendering, a virtual environment in .venv, the package and its dev tools.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1'; then
  echo "setup: installing EGL/Mesa for offscreen rendering" >&2
  if command -v apt-get >/dev/null; then
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq && $SUDO apt-get install -y -qq libegl1 libgl1-mesa-dri libgles2 >/dev/null
  else
    echo "setup: please install libEGL (Mesa) with your package manager" >&2; exit 1
  fi
fi

PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip 2>&1 | grep -v '^WARNING: Location' || true
.venv/bin/python -m pip install -q --disable-pip-version-check -e ".[dev,ray]" 2>&1 | grep -v '^WARNING: Location' || true
.venv/bin/python -c "import grasplog.cli, mujoco, mcap, rerun" # fail loudly if the install did not work
.venv/bin/rerun analytics disable >/dev/null 2>&1 || true
