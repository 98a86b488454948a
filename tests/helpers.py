"""Helpers shared by tests (importable thanks to pytest's ``pythonpath = ["tests"]``)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from recorder.scene import SceneParams

#: A quick scene: a small settled-bin pool, otherwise the default world.
QUICK_SCENE = SceneParams(bin_pool=2)


def rerun_cli() -> str:
    """The ``rerun`` command that ships inside rerun-sdk (the venv's, if not on PATH)."""
    return shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")


def rerun_mcap_check(path: Path) -> subprocess.CompletedProcess:
    """Run the independent reader ``rerun mcap check`` on one file."""
    return subprocess.run([rerun_cli(), "mcap", "check", str(path)], capture_output=True, text=True)


def run_cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run the real ``grasplog`` command in a subprocess."""
    return subprocess.run(
        [sys.executable, "-m", "grasplog.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def start_cli(*args: str, new_session: bool = False) -> subprocess.Popen:
    """Start the real ``grasplog`` command in the background."""
    return subprocess.Popen(
        [sys.executable, "-m", "grasplog.cli", *args],
        start_new_session=new_session,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def wait_for_grasp_files(out, n: int, proc: subprocess.Popen, timeout: float = 300) -> None:
    """Wait until ``out/grasps`` holds ``n`` grasp files, or the process ended."""
    import time

    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if len(list((out / "grasps").glob("*.mcap"))) >= n:
            return
        time.sleep(0.2)


# -- tasks for the worker-pool tests (importable by spawned workers) ------------------------
_pool_state: dict = {"setups": 0}


def pool_setup(tag: str) -> None:
    """A job's per-worker setup: counts how often this process was set up."""
    _pool_state["setups"] += 1
    _pool_state["tag"] = tag


def pool_task(item: int) -> tuple[int, int, int, str]:
    """``(item squared, worker pid, setups of this worker, tag)``; fails on item 13."""
    import os

    if item == 13:
        raise ValueError("item 13 is unlucky")
    return item * item, os.getpid(), _pool_state["setups"], _pool_state["tag"]
