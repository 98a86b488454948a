"""Record post-grasp task trials as MCAP, one self-contained file per trial.

A trial executes the state-parameterised action ``a_p`` on a marker truly at in-hand
state ``x`` (:func:`recorder.tasks.run_trial`; post-grasp paper Sec. II-B and III). Each
is written to ``<dir>/trial_<id>.mcap`` with the marker's world pose from the release on
(``/task/marker``, ``foxglove.FrameTransform``, 100 Hz), one ``grasplog.TaskTrial``
message with the state, action, error and outcome (``/task/trial``), and a metadata
record holding the trial's full specification, the task parameters and the package
versions, so a file stands alone and a run can be checked and resumed.

Files are written atomically (via ``.partial/``). Recording a list of trials into a
directory that already holds some of them re-uses every file whose specification is
identical and runs the rest; a file of the same id with a *different* specification is
an error (another run's trials), never silently overwritten.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from grasplog.errors import DataError
from grasplog.inhand import action_error
from schemas import SCHEMA_VERSION, topics
from schemas.grasplog_pb2 import TaskTrial

TRIAL_GLOB = "trial_*.mcap"
TRIAL_KINDS = ("perturbed", "belief", "most-likely")
SAMPLE_RATE = 100.0  # Hz, marker pose samples in a trial file
FILE_KIND = "task_trial"


@dataclass(frozen=True)
class TrialSpec:
    """Everything that determines one trial (with :class:`~recorder.tasks.TaskParams`).

    Attributes
    ----------
    trial_id : int
    task : {"place", "drop", "insert"}
    kind : {"perturbed", "belief", "most-likely"}
        A Sec. II-B trial with ``p = x + eps``, or a validation trial whose action was
        chosen by the belief rule (Eq. 3) or by the most-likely pose.
    state, action : tuple of 3 float
        True ``x`` and believed ``p`` (``x_palm`` m, ``y_palm`` m, ``theta`` rad).
    seed : int
        Release-noise seed of :func:`~recorder.tasks.run_trial`.
    source_session : str
        Session id of the grasp that gave ``x`` ("" if none).
    source_grasp : int
        Its grasp id (-1 if none).
    predicted, belief_probability : float
        Success probability the deciding rule claimed, and Eq. 3's for the action (NaN
        for perturbed trials).
    """

    trial_id: int
    task: str
    kind: str
    state: tuple[float, float, float]
    action: tuple[float, float, float]
    seed: int
    source_session: str = ""
    source_grasp: int = -1
    predicted: float = math.nan
    belief_probability: float = math.nan

    def to_json(self) -> str:
        """Canonical JSON (floats as ``repr``: equal specs give equal strings)."""
        d = asdict(self)
        for k in ("predicted", "belief_probability"):
            d[k] = repr(float(d[k]))
        d["state"] = [repr(float(v)) for v in self.state]
        d["action"] = [repr(float(v)) for v in self.action]
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> TrialSpec:
        d = json.loads(text)
        d["state"] = tuple(float(v) for v in d["state"])
        d["action"] = tuple(float(v) for v in d["action"])
        d["predicted"] = float(d["predicted"])
        d["belief_probability"] = float(d["belief_probability"])
        return cls(**d)


def trial_path(directory: Path, trial_id: int) -> Path:
    """``<directory>/trial_<id:06d>.mcap``."""
    return Path(directory) / f"trial_{int(trial_id):06d}.mcap"


def trial_metadata(spec: TrialSpec, params, versions: dict) -> dict[str, str]:
    """The metadata record of a trial file (all values are strings)."""
    return {
        "schema_version": str(SCHEMA_VERSION),
        "file_kind": FILE_KIND,
        "trial_id": str(spec.trial_id),
        "task": spec.task,
        "spec": spec.to_json(),
        "task_params": json.dumps(asdict(params), sort_keys=True),
        "versions": json.dumps(versions, sort_keys=True),
    }


def _messages(spec: TrialSpec, result) -> list:
    from recorder.writer import frame_transform, stamp

    out = [
        (
            row[0],
            topics.TASK_MARKER,
            frame_transform(row[0], topics.WORLD_FRAME, topics.TASK_MARKER_FRAME, row[1:]),
        )
        for row in result.trajectory
    ]
    t_end = float(result.trajectory[-1, 0]) if len(result.trajectory) else 0.0
    judged = {  # every scalar the outcome was judged on (booleans as 0/1)
        k: float(v)
        for k, v in result.details.items()
        if isinstance(v, (bool, int, float, np.number))
    }
    release = np.concatenate(
        [result.details["release_pos"], result.trajectory[0, 4:8]]
        if len(result.trajectory)
        else [result.details["release_pos"], [1.0, 0.0, 0.0, 0.0]]
    )
    msg = TaskTrial(
        timestamp=stamp(t_end),
        trial_id=spec.trial_id,
        task=spec.task,
        kind=spec.kind,
        state=list(spec.state),
        action=list(spec.action),
        error=[float(v) for v in action_error(spec.state, spec.action)],
        seed=spec.seed,
        success=bool(result.success),
        source_session=spec.source_session,
        source_grasp=max(spec.source_grasp, 0),
        predicted=spec.predicted,
        belief_probability=spec.belief_probability,
        release_pose=[float(v) for v in release],
        final_pose=[float(v) for v in result.final_pose],
        judged=judged,
        warnings={str(k): int(v) for k, v in result.details["warnings"].items()},
    )
    out.append((t_end, topics.TASK_TRIAL, msg))
    return out


def run_and_write(spec: TrialSpec, directory: Path, params, versions: dict) -> bool:
    """Run one trial, write its file atomically; returns the outcome."""
    return bool(execute_and_write(spec, directory, params, versions).success)


def execute_and_write(spec: TrialSpec, directory: Path, params, versions: dict):
    """Run one trial, write its file atomically; returns its ``TrialResult``."""
    result = execute(spec, params)
    write_trial(spec, result, directory, params, versions)
    return result


def execute(spec: TrialSpec, params):
    """Run one trial (no I/O): its ``TrialResult`` with the marker sampled for recording."""
    from recorder.tasks import run_trial

    return run_trial(
        spec.task,
        np.asarray(spec.state),
        np.asarray(spec.action),
        spec.seed,
        params,
        sample_rate=SAMPLE_RATE,
    )


def write_trial(spec: TrialSpec, result, directory: Path, params, versions: dict) -> Path:
    """Write one executed trial to ``directory/trial_<id>.mcap`` atomically."""
    from recorder.writer import write_mcap_atomic

    return write_mcap_atomic(
        trial_path(directory, spec.trial_id),
        topics.TRIAL_TOPICS,
        trial_metadata(spec, params, versions),
        _messages(spec, result),
        library=f"grasplog {versions.get('grasplog', '')}",
    )


# -- workers --------------------------------------------------------------------------------
_worker: dict = {}


def _init_worker(directory: str, params, versions: dict) -> None:
    _worker.update(dir=Path(directory), params=params, versions=versions)


def _run_spec(spec: TrialSpec) -> tuple[int, bool]:
    return spec.trial_id, run_and_write(
        spec, _worker["dir"], _worker["params"], _worker["versions"]
    )


def _stored(path: Path) -> tuple[TrialSpec, str] | None:
    """The spec and task parameters (JSON) of a trial file; None if it is unreadable."""
    from grasplog.errors import RecordingError
    from replay.trials import read_trial  # the one reader: a damaged trial is recorded again

    try:
        trial = read_trial(path)
        return trial.spec, trial.metadata["task_params"]
    except (RecordingError, KeyError):
        return None


def pending_trials(directory: Path, specs: Sequence[TrialSpec], params) -> list[TrialSpec]:
    """The specs whose file is missing or unreadable in ``directory``.

    Raises
    ------
    DataError
        A file holds a different trial (another run's: other seed, eps, sizes...).
    """
    todo = []
    params_json = json.dumps(asdict(params), sort_keys=True)
    for spec in specs:
        path = trial_path(directory, spec.trial_id)
        if not path.is_file():
            todo.append(spec)
            continue
        stored = _stored(path)
        if stored is None:
            path.unlink()
            todo.append(spec)
        elif stored[0].to_json() != spec.to_json() or stored[1] != params_json:
            raise DataError(
                f"{path} holds a trial of another run (different seed, perturbation, "
                "models or task parameters); give another --out or delete "
                f"{Path(directory)} to start over"
            )
    return todo


def record_trials(
    directory: Path,
    specs: Sequence[TrialSpec],
    params=None,
    workers: int = 0,
    progress: Callable[[int, int], None] | None = None,
    backend=None,
) -> dict[int, bool]:
    """Run and record the trials of ``specs`` not yet in ``directory``.

    Parameters
    ----------
    directory : Path
        Where ``trial_*.mcap`` go (created).
    specs : sequence of TrialSpec
        Unique ``trial_id``s.
    params : recorder.tasks.TaskParams, optional
    workers : int
        Worker processes; 0 = one per core (small batches run in this process).
    progress : callable, optional
        ``progress(done, total)`` after every trial (re-used files count as done).
    backend : recorder.pool.Backend, optional
        Where the trials run (default: a local pool of ``workers``).

    Returns
    -------
    dict trial_id -> success of the trials run now (re-used ones are read back by
    :func:`replay.trials.read_trials`).
    """
    from recorder.pool import InProcessBackend, LocalBackend, WorkerJob
    from recorder.session import clear_partial_writes, package_versions
    from recorder.tasks import TASKS, TaskParams

    params = TaskParams() if params is None else params
    ids = [s.trial_id for s in specs]
    if len(set(ids)) != len(ids):
        raise ValueError("trial ids must be unique")
    for s in specs:
        if s.task not in TASKS or s.kind not in TRIAL_KINDS:
            raise ValueError(f"bad trial spec {s}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    clear_partial_writes(directory)
    todo = pending_trials(directory, specs, params)
    done = len(specs) - len(todo)
    if progress:
        progress(done, len(specs))
    versions = package_versions()
    results: dict[int, bool] = {}
    if backend is None:
        workers = workers or os.cpu_count() or 1
        small = workers == 1 or len(todo) <= 40  # a pool would only slow these down
        backend = InProcessBackend() if small else LocalBackend(workers)
    job = WorkerJob(_run_spec, _init_worker, (str(directory.resolve()), params, versions))
    for trial_id, ok in backend.run(job, todo, chunk=16 if backend.workers > 1 else 1):
        results[trial_id] = ok
        done += 1
        if progress:
            progress(done, len(specs))
    return results
