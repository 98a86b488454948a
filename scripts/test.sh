#!/usr/bin/env bash
# Set up, then lint, format-check and run the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# the report's browser test needs a real browser: headless Chromium (Debian package)
if ! command -v chromium >/dev/null && ! command -v chromium-browser >/dev/null \
  && command -v apt-get >/dev/null; then
  echo "test.sh: installing chromium for the report's browser test" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  { $SUDO apt-get update -qq && $SUDO apt-get install -y -qq chromium >/dev/null; } \
    || echo "test.sh: chromium not installed; the browser test will skip" >&2
fi
export MUJOCO_GL="${MUJOCO_GL:-egl}"
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy  # the public API and the examples ([tool.mypy] in pyproject.toml)
# the documentation site, strict: a broken reference or link fails (nothing is downloaded)
.venv/bin/mkdocs build --strict -q --site-dir "$(mktemp -d)"
set +e
# one test process per core (pytest-xdist); PYTEST_WORKERS=0 runs them in this process.
# --dist loadgroup: the files tests/conftest.py groups (a module fixture: a recorded
# session, a study) run on one process each, which builds the fixture once
.venv/bin/python -P -m pytest -n "${PYTEST_WORKERS:-auto}" --dist loadgroup "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "test.sh: pytest collected no tests; that is a failure" >&2
  exit 1
fi
exit "$rc"
