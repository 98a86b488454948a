#!/usr/bin/env bash
# Set up grasplog from scratch (idempotent): system GL libraries for offscreen MuJoCo
# rendering, then .venv holding exactly the lock (uv.lock): the package, its dev tools
# and Ray, each at the locked version and hash, whatever newer versions the index serves.
#
#   scripts/setup.sh            the main environment (.venv)
#   scripts/setup.sh peers      also .venv-peers: aeon and tslearn for bench/bench_replay_peers.py
#                               (numba needs numpy < 2.4, so it gets an environment of its own)
#
# Refresh the lock after editing the dependencies in pyproject.toml: .tools/bin/uv lock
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

# uv, the lock's tool, at the version and hashes of scripts/lock/uv.txt, in .tools/
PYTHON="${PYTHON:-python3}"
UV=.tools/bin/uv
UV_VERSION="$(sed -n 's/^uv==\([^ ]*\).*/\1/p' scripts/lock/uv.txt)"
if [ "$("$UV" --version 2>/dev/null | cut -d' ' -f2)" != "$UV_VERSION" ]; then
  rm -rf .tools
  "$PYTHON" -m venv .tools
  .tools/bin/python -m pip install -q --disable-pip-version-check --no-deps \
    --require-hashes -r scripts/lock/uv.txt 2>&1 | grep -v '^WARNING: Location' || true
  "$UV" --version >/dev/null
fi

export UV_PYTHON_DOWNLOADS=never UV_NO_PROGRESS=1
if ! "$UV" lock --check -q --python "$PYTHON" 2>/dev/null; then
  echo "setup: uv.lock is stale against pyproject.toml; refresh it with '.tools/bin/uv lock' and commit uv.lock" >&2
  exit 1
fi
# --frozen: install the lock as it is (no resolution); --exact is uv's default for sync,
# so packages the lock does not name are removed from .venv
# --compile-bytecode: every process the tests start imports from .pyc (where
# PYTHONDONTWRITEBYTECODE is set, nothing else would write them: each process would
# compile numpy, scipy, sklearn, ... again)
UV_PROJECT_ENVIRONMENT=.venv "$UV" sync --frozen -q --compile-bytecode --python "$PYTHON" \
  --extra dev --extra ray
.venv/bin/python -m compileall -q -j 0 grasplog recorder replay analytics schemas >/dev/null
if [ "${1:-}" = "peers" ]; then
  UV_PROJECT_ENVIRONMENT=.venv-peers "$UV" sync --frozen -q --python "$PYTHON" --extra dev --extra peers
fi
.venv/bin/python -c "import grasplog.cli, mujoco, mcap, rerun" # fail loudly if the install did not work
.venv/bin/rerun analytics disable >/dev/null 2>&1 || true
