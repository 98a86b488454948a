"""Shared fixtures: a tiny recorded session, made once per test run."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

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
