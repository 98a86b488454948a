"""The worker pool every parallel command uses (the local backend; Ray: test_ray_backend)."""

from __future__ import annotations

import os
import sys

import pytest
from grasplog.schemas.ground.errors import GrasplogError
from grasplog.schemas.ground.pool import InProcessBackend, LocalBackend, WorkerJob, make_backend
from helpers import pool_setup, pool_task

JOB = WorkerJob(pool_task, pool_setup, ("t",))


def test_local_pool_sets_each_worker_up_once_and_can_keep_item_order():
    out = list(LocalBackend(2).run(JOB, range(10), chunk=3, ordered=True))
    assert [r[0] for r in out] == [i * i for i in range(10)]
    pids = {r[1] for r in out}
    assert 1 <= len(pids) <= 2 and os.getpid() not in pids  # other processes
    assert {r[2] for r in out} == {1} and {r[3] for r in out} == {"t"}


def test_results_as_they_finish_are_the_same_set():
    out = LocalBackend(2).run(JOB, range(12), in_flight=3)
    assert sorted(r[0] for r in out) == [i * i for i in range(12)]


def test_a_task_error_reaches_the_driver_as_it_was_raised():
    with pytest.raises(ValueError, match="item 13 is unlucky"):
        list(LocalBackend(2).run(JOB, range(10, 16)))
    with pytest.raises(ValueError, match="item 13 is unlucky"):
        list(InProcessBackend().run(JOB, [13]))


def test_in_process_backend_runs_here():
    assert [r[1] for r in InProcessBackend().run(JOB, [1, 2])] == [os.getpid()] * 2


def test_a_pool_is_started_only_when_it_saves_more_than_it_costs_to_start():
    """Backend.for_items, the one rule: n items of s seconds on w workers save
    n s (1 - 1/w) seconds, and a pool costs POOL_START_SECONDS to start."""
    from grasplog.schemas.ground.pool import POOL_START_SECONDS, Backend

    assert isinstance(Backend.for_items(10**6, 1, 1.0), InProcessBackend)  # one worker
    at = 2 * POOL_START_SECONDS  # items of 1 s on 2 workers save n / 2 s
    assert isinstance(Backend.for_items(int(at), 2, 1.0), InProcessBackend)
    pool = Backend.for_items(int(at) + 1, 2, 1.0)
    assert isinstance(pool, LocalBackend) and pool.workers == 2
    assert Backend.for_items(10**6, 0, 1.0).workers == (os.cpu_count() or 1)
    with pytest.raises(GrasplogError, match="^workers must be 0"):
        Backend.for_items(5, -1)


def test_backend_choice_errors_are_one_line(monkeypatch):
    with pytest.raises(GrasplogError, match="^backend must be one of local, ray"):
        make_backend("slurm")
    with pytest.raises(GrasplogError, match="^workers must be 0"):
        make_backend("local", -1)
    monkeypatch.setitem(sys.modules, "ray", None)  # as if ray were not installed
    with pytest.raises(GrasplogError, match=r"pip install 'grasplog\[ray\]'"):
        make_backend("ray")
