"""The Ray backend: same grasps as the local pool, and a killed worker loses nothing."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from grasplog.recorder.config import RecordConfig
from grasplog.recorder.session import record_session
from grasplog.schemas.ground.errors import GrasplogError
from grasplog.schemas.recording.layout import pending_grasps
from grasplog.schemas.recording.reader import read_grasp, read_session
from helpers import CLI_SEED, QUICK_SCENE, TINY_SEED, run_cli

ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'grasplog[ray]')")

from grasplog.schemas.ground.pool import RayBackend, WorkerJob, make_backend  # noqa: E402

TASK_TITLE = "ray::_ray_task"  # the process title of a Ray worker running a pool task


@pytest.fixture(scope="module")
def ray_backend():
    """One local Ray instance with 2 CPUs for the whole module."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="ERROR")
    try:
        yield RayBackend(workers=2)
    finally:
        ray.shutdown()


def _parent(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("PPid:"):
            return int(line.split()[1])
    return 0


def _task_workers() -> list[int]:
    """Pids of this test's Ray workers (children of the raylet this process started) busy
    with a pool task right now."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            title = (entry / "cmdline").read_bytes().split(b"\0")[0].decode()
            if title == TASK_TITLE and _parent(_parent(int(entry.name))) == os.getpid():
                pids.append(int(entry.name))
        except (OSError, ValueError):
            continue  # the process ended meanwhile
    return pids


def test_ray_records_the_same_grasps_as_the_local_pool(tiny_session, ray_backend, tmp_path):
    out = tmp_path / "ray"
    summary = record_session(
        RecordConfig(out=out, grasps=3, seed=TINY_SEED, scene=QUICK_SCENE), backend=ray_backend
    )
    assert summary["recorded"] == 3
    local, remote = read_session(tiny_session), read_session(out)
    np.testing.assert_array_equal(remote.signature, local.signature[:3])
    np.testing.assert_array_equal(remote.n_markers, local.n_markers[:3])
    for g in range(3):
        a = read_grasp(out / "grasps" / f"grasp_{g:06d}.mcap")
        b = read_grasp(tiny_session / "grasps" / f"grasp_{g:06d}.mcap")
        assert a.image_jpeg == b.image_jpeg  # the same frame, rendered by another process


def test_killed_ray_worker_loses_nothing_and_its_task_is_retried(
    tiny_session, ray_backend, tmp_path
):
    out = tmp_path / "killed"
    cfg = RecordConfig(out=out, grasps=6, seed=TINY_SEED, scene=QUICK_SCENE)
    result: dict = {}

    def record() -> None:
        try:
            result["summary"] = record_session(cfg, backend=ray_backend)
        except BaseException as e:  # reported by the assertion below
            result["error"] = e

    thread = threading.Thread(target=record)
    thread.start()
    victim = None
    deadline = time.time() + 60
    while victim is None and time.time() < deadline and thread.is_alive():
        busy = _task_workers()
        if busy:
            victim = busy[0]
            os.kill(victim, signal.SIGKILL)  # mid-task: its grasp is not written yet
        time.sleep(0.05)
    thread.join(timeout=120)
    assert victim is not None, "no Ray worker was seen running a task"
    assert "error" not in result, result.get("error")
    assert result["summary"]["recorded"] == 6
    assert pending_grasps(out, 6) == []
    local, remote = read_session(tiny_session), read_session(out)
    assert not remote.damaged
    np.testing.assert_array_equal(remote.signature, local.signature)
    np.testing.assert_array_equal(remote.n_markers, local.n_markers)


def _boom(_, item: int) -> int:  # sent to the workers by value (tests are not a package)
    if item == 2:
        raise ValueError(f"bad item {item}")
    return item * item


def test_ray_results_in_order_and_task_errors_as_they_are(ray_backend):
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    job = WorkerJob(_boom)
    assert list(ray_backend.run(job, [0, 1, 3, 4, 5], chunk=2, ordered=True)) == [0, 1, 9, 16, 25]
    with pytest.raises(ValueError, match="bad item 2"):  # not retried, not wrapped
        list(ray_backend.run(job, range(4)))


def test_backend_options_are_checked_in_one_line(tmp_path):
    with pytest.raises(GrasplogError, match="^address names a Ray cluster; set backend='ray'"):
        make_backend("local", 1, "10.0.0.1:6379")
    out = tmp_path / "s"
    res = run_cli("record", "--out", str(out), "--address", "10.0.0.1:6379", "--grasps", "1")
    assert res.returncode != 0 and not out.exists()
    assert res.stderr.strip().count("\n") == 0, res.stderr
    assert "add --backend ray" in res.stderr


def test_vision_on_ray_gives_the_local_rows(tiny_session, ray_backend):
    from grasplog.analytics.vision.evaluation import run_session

    local = run_session(tiny_session, workers=1)
    remote = run_session(tiny_session, backend=ray_backend)
    assert remote.table().equals(local.table()) and len(remote.rows) == 6


def test_task_trials_on_ray_are_the_in_process_trials(tmp_path, ray_backend):
    from grasplog.recorder.trials import record_trials
    from grasplog.schemas.recording.trials import TrialSpec, read_trials

    rng = np.random.default_rng(0)
    specs = [
        TrialSpec(i, "drop", "perturbed", (0.0, 0.0, 1.0), tuple(rng.normal(0, 0.01, 3)), i)
        for i in range(3)
    ]
    here = record_trials(tmp_path / "here", specs, workers=1)
    there = record_trials(tmp_path / "there", specs, backend=ray_backend)
    assert len(here) == 3 and here == there
    for a, b in zip(read_trials(tmp_path / "here"), read_trials(tmp_path / "there"), strict=True):
        np.testing.assert_array_equal(a.trajectory, b.trajectory)


def test_model_fits_on_ray_are_the_local_fits(ray_backend):
    from grasplog.replay.models import AbortPointModels

    rng = np.random.default_rng(1)
    success = rng.random(120) < 0.4
    signature = (
        rng.normal(size=(120, 20, 5))
        + success[:, None, None] * np.linspace(0, 1, 20)[None, :, None]
    )
    folds = np.arange(120) % 3
    kw = dict(n_samples=20, classifier="logistic", variance=0.95, features="state")
    local = AbortPointModels(**kw).fit(signature, success, [2], folds=folds, workers=1)
    remote = AbortPointModels(**kw).fit(signature, success, [2], folds=folds, backend=ray_backend)
    np.testing.assert_array_equal(
        remote.predict_out_of_fold(signature, 2, folds),
        local.predict_out_of_fold(signature, 2, folds),
    )


def test_record_command_on_ray_then_resume_locally(tmp_path):
    out = tmp_path / "cli"
    res = run_cli(
        "record", "--grasps", "2", "--seed", CLI_SEED, "--backend", "ray", "--workers", "2",
        "--out", str(out), "--quiet",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "2 grasps recorded" in res.stdout
    res = run_cli("record", "--grasps", "3", "--out", str(out), "--resume", "--quiet")
    assert res.returncode == 0 and "1 grasps recorded, 2 already there" in res.stdout, res.stdout
    assert pending_grasps(out, 3) == [] and not read_session(out).damaged
