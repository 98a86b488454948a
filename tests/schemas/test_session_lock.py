"""One writer per session: a second live writer is refused, a dead one's lock taken over."""

from __future__ import annotations

import os
import signal

import pytest
from grasplog.schemas.ground.errors import SessionError
from grasplog.schemas.recording.lock import LOCK_FILE, writer_lock
from helpers import CLI_SEED, run_cli, start_cli, wait_for_grasp_files


def test_a_second_writer_is_refused_and_a_dead_writers_lock_is_taken_over(tmp_path):
    out = tmp_path / "s"
    first = start_cli("record", "--grasps", "300", "-j", "1", "-q", "--seed", CLI_SEED,
                      "--out", str(out), new_session=True)  # fmt: skip
    try:
        wait_for_grasp_files(out, 1, first)
        assert first.poll() is None, first.communicate()
        second = run_cli("record", "--out", str(out), "--resume", "-q")
        assert second.returncode == 1
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and f"being written by pid {first.pid}" in lines[0], lines
        before = sorted(p.name for p in (out / "grasps").glob("grasp_*.mcap"))
        assert before, "the first writer keeps going"
        run = run_cli("run", "--policy", "never", "--successes", "1", "--out", str(out))
        assert first.poll() is None, "the first writer must still hold the lock here"
        assert run.returncode == 1 and f"pid {first.pid}" in run.stderr
    finally:
        os.killpg(first.pid, signal.SIGKILL)  # dies holding the lock
        first.wait()
    with writer_lock(out, "test") as stale:  # the kernel dropped the dead writer's lock
        assert stale["pid"] == first.pid and stale["command"] == "record"
        with pytest.raises(SessionError, match=f"being written by pid {os.getpid()}"):
            with writer_lock(out, "again"):
                pass
    with writer_lock(out, "test") as stale:  # released cleanly: nothing stale
        assert stale is None
    assert (out / LOCK_FILE).read_bytes() == b""


def test_a_refused_start_leaves_no_directory(tmp_path):
    out = run_cli("record", "--out", str(tmp_path / "new"), "--resume")
    assert out.returncode == 1 and "nothing to resume" in out.stderr
    assert not (tmp_path / "new").exists()
