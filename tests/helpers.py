"""Helpers shared by tests (importable thanks to pytest's ``pythonpath = ["tests"]``)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from grasplog.recorder.config import SceneParams
from grasplog.schemas.ground.errors import RecordingError

#: A quick scene: a small settled-bin pool, otherwise the default world.
QUICK_SCENE = SceneParams(bin_pool=2)
#: the seed of the tiny session and of the short live runs: under the lock's engine and
#: scene version 5 its first six grasps hold 0, 4, 2, 0, 1 and 0 markers (QUICK_SCENE), the
#: mix of failures of both kinds and successes the tests need (conftest.tiny_session checks
#: it still does)
TINY_SEED = 6
#: the seed of the commands the tests run on the default scene: one seed, so that its bins
#: are settled once a run and every other session reads them from the bin-pool cache
CLI_SEED = "7"


def assert_refuses_non_mcap_and_missing(read, folder: Path, name: str, match: str) -> None:
    """``read`` raises a RecordingError matching ``match`` on a file ``name`` of non-MCAP
    bytes in ``folder``, and one saying "no such file" on a missing file."""
    bad = folder / name
    bad.write_bytes(b"not mcap at all")
    with pytest.raises(RecordingError, match=match):
        read(bad)
    with pytest.raises(RecordingError, match="no such file"):
        read(folder / "missing.mcap")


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


#: kinds of damage a grasp file can suffer, as :func:`damage` applies them
DAMAGE_KINDS = ("truncate", "flip", "zero", "garble", "empty", "foreign")


def damage(data: bytes, kind: str, rng) -> bytes:
    """A damaged copy of a file's bytes (seeded by ``rng``, a ``random.Random``).

    truncate: cut at a random offset; flip: 1-8 random bits inverted; zero / garble: a
    range of up to 4 KiB zeroed / overwritten with random bytes (often inside a
    compressed chunk); empty: nothing; foreign: a file of another format (PNG, JSON,
    ZIP) renamed ``.mcap``.
    """
    b = bytearray(data)
    if kind == "truncate":
        return bytes(b[: rng.randrange(len(b))])
    if kind == "flip":
        for _ in range(rng.randint(1, 8)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b)
    if kind in ("zero", "garble"):
        at, n = rng.randrange(len(b)), rng.randint(1, 4096)
        n = len(b[at : at + n])
        b[at : at + n] = bytes(n) if kind == "zero" else rng.randbytes(n)
        return bytes(b)
    if kind == "empty":
        return b""
    if kind == "foreign":
        return rng.choice(
            [
                b"\x89PNG\r\n\x1a\n" + rng.randbytes(rng.randint(0, 2000)),
                b'{"schema_version": 2, "grasps": [1, 2, 3]}\n',
                b"PK\x03\x04" + rng.randbytes(rng.randint(0, 2000)),
                b"\x89MCAP0\r\n",  # the magic alone
            ]
        )
    raise ValueError(f"unknown damage kind {kind!r}")


# -- tasks for the worker-pool tests (importable by spawned workers) ------------------------
_pool_state: dict = {"setups": 0}


def pool_setup(tag: str) -> dict:
    """A job's per-worker setup: counts how often this process was set up; its context
    holds the tag."""
    _pool_state["setups"] += 1
    return {"tag": tag}


def pool_task(ctx: dict, item: int) -> tuple[int, int, int, str]:
    """``(item squared, worker pid, setups of this worker, the context's tag)``; fails on
    item 13."""
    import os

    if item == 13:
        raise ValueError("item 13 is unlucky")
    return item * item, os.getpid(), _pool_state["setups"], ctx["tag"]


def reads_the_same(a, b) -> bool:
    """Whether two reads of a grasp (:class:`~grasplog.schemas.recording.reader.GraspRecord`) yield
    the same data: signature, markers held, metadata and palm image.

    A file whose damage the reader did not notice must read the same as its undamaged
    original (damage confined to the MCAP summary, which only repeats the data).
    """
    return (
        np.array_equal(a.signature, b.signature)
        and a.n_markers == b.n_markers
        and a.metadata == b.metadata
        and a.image_jpeg == b.image_jpeg
    )


#: the folders of the repository, and the package each installs as (pyproject.toml)
FOLDERS = {
    "schemas": "grasplog.schemas",
    "recorder": "grasplog.recorder",
    "replay": "grasplog.replay",
    "analytics": "grasplog.analytics",
    "grasplog": "grasplog",
}
REPO = Path(__file__).resolve().parents[1]


def module_name(path: Path) -> str:
    """The installed name of a file of the repository (``recorder/x.py``: ``grasplog.recorder.x``)."""
    folder, *parts = path.relative_to(REPO).with_suffix("").parts
    parts = parts[:-1] if parts and parts[-1] == "__init__" else parts
    return ".".join([FOLDERS[folder], *parts])
