"""Shared fixtures: a tiny recorded session, made once per test run."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
# the commands the tests start import grasplog as an installed user's do: the working
# directory (the repository) is not put on sys.path, so the old top-level folder names
# (analytics, replay, ...) cannot be imported by accident
os.environ["PYTHONSAFEPATH"] = "1"

from grasplog.recorder.config import RecordConfig
from grasplog.recorder.session import record_session
from helpers import QUICK_SCENE, TINY_SEED  # noqa: E402


@pytest.fixture(scope="session")
def tiny_session(tmp_path_factory) -> Path:
    """A recorded session of 6 grasps (seed ``TINY_SEED``), shared read-only by many tests:
    it holds successes and failures of both kinds (else the engine changed the grasps:
    choose another seed, see helpers.TINY_SEED)."""
    from grasplog.schemas.recording.reader import read_session

    out = tmp_path_factory.mktemp("sessions") / "tiny"
    record_session(RecordConfig(out=out, grasps=6, seed=TINY_SEED, workers=2, scene=QUICK_SCENE))
    held = read_session(out).n_markers
    assert {0, 1} <= set(held.tolist()) and held.max() >= 2, f"tiny session holds {held}"
    return out


#: the repository's folders, importable only under grasplog. (pyproject.toml)
OLD_TOP_LEVEL = ("recorder", "replay", "analytics", "schemas")


@pytest.fixture(scope="session", autouse=True)
def no_module_imported_by_its_folder_name():
    """After the tests: nothing was imported as ``analytics.x`` instead of
    ``grasplog.analytics.x`` (which works only inside the tree, and makes a second copy)."""
    yield
    import sys

    wrong = sorted(m for m in sys.modules if m.split(".")[0] in OLD_TOP_LEVEL)
    assert not wrong, f"imported by folder name, not grasplog.*: {wrong[:5]}"
