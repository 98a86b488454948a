"""Shared fixtures: a tiny recorded session, made once per test run."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from helpers import QUICK_SCENE  # noqa: E402

from recorder.config import RecordConfig
from recorder.session import record_session


@pytest.fixture(scope="session")
def tiny_session(tmp_path_factory) -> Path:
    """A recorded session of 6 grasps (seed 3), shared read-only by many tests."""
    out = tmp_path_factory.mktemp("sessions") / "tiny"
    record_session(RecordConfig(out=out, grasps=6, seed=3, workers=2, scene=QUICK_SCENE))
    return out
