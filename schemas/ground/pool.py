"""One way to run many independent tasks: a local process pool or a Ray cluster.

A :class:`WorkerJob` says "set up a worker once, then run a task per item"; a
:class:`Backend` runs it (``local``: a spawn process pool, ``ray``: a Ray cluster,
in-process for small batches: :meth:`Backend.for_items` is the one rule for when a pool
pays).  Details: docs/recording.md, "The worker pool".
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

from grasplog.schemas.ground.errors import ConfigError, GrasplogError

#: where worker tasks run (:func:`make_backend`); ``record``, ``replay`` and the rest take it
BACKENDS = ("local", "ray")


def address_needs_ray() -> ConfigError:
    """The refusal of an ``address`` without the Ray backend (every config that takes both)."""
    return ConfigError("address", "names a Ray cluster", add={"backend": "ray"})


RAY_TASK_RETRIES = 3  # reruns of a task whose worker process died
#: seconds a local pool costs before its first result: spawning the workers and importing
#: the task's modules (a bare pool of 2 took 1.7 s here, one importing MuJoCo about 3 s)
POOL_START_SECONDS = 2.0


@dataclass(frozen=True)
class WorkerJob:
    """What each worker runs: ``ctx = setup(*setup_args)`` once per process, then
    ``task(ctx, item)`` for each of its items (``ctx`` is None without a ``setup``).

    ``setup`` and ``task`` must be module-level functions (they are pickled by name). The
    context stays in the worker (a simulator, open models): the backend keeps it, so no
    user needs a module-level dict of worker state.
    """

    task: Callable[[Any, Any], Any]
    setup: Callable[..., Any] | None = None
    setup_args: tuple = ()

    def context(self) -> Any:
        """This process's context for the job: what ``setup`` returns."""
        return None if self.setup is None else self.setup(*self.setup_args)


def exit_with_parent(parent: int) -> None:
    """End this worker when the driver process dies (e.g. ``kill -9``), not linger."""
    import threading

    try:  # Linux: the kernel signals us when the parent goes
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass

    def watch() -> None:  # portable fallback: poll the parent id
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _chunks(items: Sequence, size: int) -> list[tuple[int, list]]:
    """``(index of the first item, items)`` per chunk of ``size``."""
    size = max(1, int(size))
    return [(i, list(items[i : i + size])) for i in range(0, len(items), size)]


def _run_chunk(task: Callable, ctx: Any, chunk: list) -> list:
    return [task(ctx, item) for item in chunk]


def _in_order(tagged: Iterator[tuple[int, list]], n_items: int, ordered: bool) -> Iterator:
    """Flatten chunk results; with ``ordered``, hold them back until all earlier ones came."""
    if not ordered:
        for _, results in tagged:
            yield from results
        return
    pending: dict[int, list] = {}
    nxt = 0
    for start, results in tagged:
        pending[start] = results
        while nxt in pending:
            results = pending.pop(nxt)
            yield from results
            nxt += len(results)
    assert nxt == n_items or not n_items


class Backend:
    """Runs a :class:`WorkerJob` over items; subclasses say where."""

    name = ""
    workers = 1

    @staticmethod
    def for_items(n_items: int, workers: int | None = 0, item_seconds: float = 1.0) -> Backend:
        """Where a batch of ``n_items`` runs on this machine: the one rule every command
        uses. ``workers`` processes (0: one per core) save about ``n_items * item_seconds
        * (1 - 1 / workers)`` seconds and cost :data:`POOL_START_SECONDS` to start, so
        a pool is started only when it saves more than that; else this process runs them.
        ``item_seconds`` is what one item takes here (the caller's measured figure)."""
        workers = workers or 0  # None: one per core, as 0
        if workers < 0:
            raise ConfigError("workers", f"must be 0 (one per core) or more (got {workers})")
        workers = workers or os.cpu_count() or 1
        saved = n_items * item_seconds * (1 - 1 / workers)
        return LocalBackend(workers) if saved > POOL_START_SECONDS else InProcessBackend()

    def run(
        self,
        job: WorkerJob,
        items: Iterable,
        *,
        chunk: int = 1,
        ordered: bool = False,
        in_flight: int | None = None,
    ) -> Iterator:
        """``job.task(ctx, item)`` for every item: results as they finish, or in item order.

        ``chunk`` items go to a worker together (less overhead for short tasks);
        ``in_flight`` chunks are submitted at a time (default: two per worker).
        """
        items = list(items)
        if not items:
            return iter(())
        chunks = _chunks(items, chunk)
        bound = max(1, in_flight or 2 * self.workers)
        return _in_order(self._run_chunks(job, chunks, bound), len(items), ordered)

    def _run_chunks(self, job: WorkerJob, chunks, in_flight: int) -> Iterator:
        raise NotImplementedError


class InProcessBackend(Backend):
    """This process, one item after the other: small batches that a pool would only slow."""

    name = "local"
    workers = 1

    def _run_chunks(self, job, chunks, in_flight):
        ctx = job.context()
        for start, chunk in chunks:
            yield start, _run_chunk(job.task, ctx, chunk)


_local_context: dict = {}  # in a local pool's worker process: its job's context


def _local_worker_init(parent: int, job: WorkerJob) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver handles Ctrl-C
    exit_with_parent(parent)
    _local_context["ctx"] = job.context()


class LocalBackend(Backend):
    """A process pool of ``workers`` on this machine (0 = one per core)."""

    name = "local"

    def __init__(self, workers: int = 0):
        if workers < 0:
            raise ConfigError("workers", f"must be 0 (one per core) or more (got {workers})")
        self.workers = workers or os.cpu_count() or 1

    def _run_chunks(self, job, chunks, in_flight):
        n = max(1, min(self.workers, len(chunks)))
        with ProcessPoolExecutor(
            max_workers=n,
            mp_context=mp.get_context("spawn"),
            initializer=_local_worker_init,
            initargs=(os.getpid(), job),
        ) as ex:
            yield from bounded_results(ex, _run_tagged, [(job.task, c) for c in chunks], in_flight)


def _run_tagged(arg: tuple) -> tuple[int, list]:
    task, (start, chunk) = arg
    return start, _run_chunk(task, _local_context.get("ctx"), chunk)


def bounded_results(executor, fn, items: Iterable, in_flight: int):
    """``fn(item)`` for every item on ``executor``, at most ``in_flight`` at a time.

    Yields results as they finish (any order); on an error or interruption the tasks
    not yet started are cancelled, so a kill loses at most those in flight.
    """
    queue = iter(items)
    running = set()
    for _ in range(in_flight):
        item = next(queue, None)
        if item is not None:
            running.add(executor.submit(fn, item))
    try:
        while running:
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                yield fut.result()
                item = next(queue, None)
                if item is not None:
                    running.add(executor.submit(fn, item))
    except BaseException:
        for fut in running:
            fut.cancel()
        raise


# -- Ray ------------------------------------------------------------------------------------
_ray_state: dict = {"job": None, "ctx": None}  # in a Ray worker: the job set up last, its context
_ray_remote = None


def _ray_task(job_key: str, job: WorkerJob, setup_args: tuple, start: int, chunk: list):
    """Runs in a Ray worker: set the job up on first sight, then run the chunk."""
    if _ray_state["job"] != job_key:
        _ray_state["ctx"] = WorkerJob(job.task, job.setup, setup_args).context()
        _ray_state["job"] = job_key
    return start, _run_chunk(job.task, _ray_state["ctx"], chunk)


def import_ray():
    """``ray``, or a one-line error that says how to install it."""
    try:
        import ray
    except ImportError:
        raise ConfigError(
            "backend", "ray needs Ray: pip install 'grasplog[ray]' (or pip install ray)"
        ) from None
    return ray


class RayBackend(Backend):
    """Tasks on a Ray cluster.

    Parameters
    ----------
    address : str, optional
        A running cluster (``ray start --head`` prints it; ``auto`` finds a local one).
        Without it a Ray instance is started on this machine with ``workers`` CPUs
        (0 = every core) -- unless this process is already connected to one.
    workers : int
        Tasks running at once; 0 = every CPU of the cluster.
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int = 0):
        if workers < 0:
            raise ConfigError("workers", f"must be 0 (all CPUs) or more (got {workers})")
        ray = import_ray()
        if not ray.is_initialized():
            kwargs: dict = {"include_dashboard": False, "logging_level": "ERROR"}
            if address:
                kwargs["address"] = address
            else:  # a new instance, never one that happens to run here already
                kwargs.update(address="local", num_cpus=workers or os.cpu_count() or 1)
            try:
                ray.init(**kwargs)
            except (ConnectionError, RuntimeError, ValueError) as e:
                where = f"the Ray cluster at {address}" if address else "a local Ray instance"
                first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                raise GrasplogError(f"cannot start or reach {where}: {first}") from None
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = min(workers, cpus) if workers else max(1, cpus)
        self._ray = ray

    def _run_chunks(self, job, chunks, in_flight):
        global _ray_remote
        ray = self._ray
        if _ray_remote is None:
            _ray_remote = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES)(_ray_task)
        key = uuid.uuid4().hex
        args_ref = ray.put(job.setup_args)  # once for all tasks, not once per task
        bare = WorkerJob(job.task, job.setup, ())
        queue = iter(chunks)
        running = []

        def submit() -> None:
            nxt = next(queue, None)
            if nxt is not None:
                running.append(_ray_remote.remote(key, bare, args_ref, nxt[0], nxt[1]))

        for _ in range(in_flight):
            submit()
        try:
            while running:
                ready, rest = ray.wait(running, num_returns=1)
                running[:] = rest
                for ref in ready:
                    try:
                        yield ray.get(ref)
                    except ray.exceptions.RayTaskError as e:  # the task's own error, as is
                        cause = getattr(e, "cause", None)
                        if isinstance(cause, Exception):
                            raise cause from None
                        raise
                    except ray.exceptions.RayError as e:  # lost workers, nodes, objects
                        raise GrasplogError(
                            f"Ray gave up on a task ({type(e).__name__}, after "
                            f"{RAY_TASK_RETRIES} retries); finished files are kept, "
                            "run the command again to do the rest"
                        ) from None
                    submit()
        except BaseException:
            for ref in running:
                ray.cancel(ref, force=True)
            raise


def make_backend(name: str = "local", workers: int = 0, address: str | None = None) -> Backend:
    """The backend named ``name`` (``local`` or ``ray``), with a one-line error for a bad
    name or an ``address`` that only Ray takes."""
    if name not in BACKENDS:
        raise ConfigError("backend", f"must be one of {', '.join(BACKENDS)} (got {name!r})")
    if name == "local":
        if address:
            raise address_needs_ray()
        return LocalBackend(workers)
    return RayBackend(address, workers)
