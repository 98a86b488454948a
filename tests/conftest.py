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
from grasplog.schemas.ground.pool import LocalBackend
from helpers import QUICK_SCENE, TINY_SEED  # noqa: E402


def pytest_configure(config):
    """One cache of settled bin pools for this run (grasplog.recorder.pool_cache), shared
    by its workers and the commands they start, and removed after: never the user's."""
    if hasattr(config, "workerinput"):
        return  # an xdist worker: the controller's folder is in the environment it inherited
    import tempfile

    config._grasplog_cache = tempfile.mkdtemp(prefix="grasplog-test-cache-")
    os.environ["GRASPLOG_CACHE_DIR"] = config._grasplog_cache


def pytest_unconfigure(config):
    import shutil

    folder = getattr(config, "_grasplog_cache", None)
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="session")
def tiny_session(tmp_path_factory) -> Path:
    """A recorded session of 6 grasps (seed ``TINY_SEED``), shared read-only by many tests:
    it holds successes and failures of both kinds (else the engine changed the grasps:
    choose another seed, see helpers.TINY_SEED)."""
    from grasplog.schemas.recording.reader import read_session

    out = tmp_path_factory.mktemp("sessions") / "tiny"
    cfg = RecordConfig(out=out, grasps=6, seed=TINY_SEED, workers=2, scene=QUICK_SCENE)
    record_session(cfg, backend=LocalBackend(2))  # on a pool: tests compare it with one process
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


#: the files whose tests take longest (a recorded session of their own, a real study, an
#: installed wheel, a Ray cluster, live runs): they run first, so that the workers end
#: together, are marked ``slow`` (``pytest -m "not slow"`` is the quick lane), and each
#: of those with a module fixture runs on one worker, which builds the fixture once
SLOW_FILES = {
    "cli/test_examples.py": True,  # True: a module fixture, kept on one worker
    "study/test_study.py": True,
    "cli/test_wheel.py": True,
    "recorder/test_ray_backend.py": False,
    "analytics/test_postgrasp_plots.py": False,
    "replay/test_live.py": False,
    "replay/test_live_task.py": True,
    "replay/test_crossfit.py": True,
    "analytics/test_report.py": True,
    "schemas/test_session_lock.py": False,
    "recorder/test_recording.py": False,
    "recorder/test_sequential.py": False,
}


def pytest_collection_modifyitems(config, items):
    root = Path(__file__).parent

    def slow_file(item) -> str | None:
        name = Path(item.path).relative_to(root).as_posix()
        return name if name in SLOW_FILES else None

    for item in items:
        name = slow_file(item)
        if name is not None:
            item.add_marker(pytest.mark.slow)
            if SLOW_FILES[name]:
                item.add_marker(pytest.mark.xdist_group(name))
    order = list(SLOW_FILES)
    items.sort(key=lambda it: order.index(n) if (n := slow_file(it)) else len(order))
