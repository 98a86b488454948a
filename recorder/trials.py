"""Record post-grasp task trials as MCAP, one self-contained file per trial.

A trial executes the state-parameterised action ``a_p`` on a marker truly at in-hand
state ``x`` (:func:`grasplog.recorder.tasks.run_trial`; post-grasp paper Sec. II-B and III). Each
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

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from grasplog.schemas import topics
from grasplog.schemas.grasplog_pb2 import TaskTrial
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.inhand import action_error
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.trials import (
    TRIAL_KINDS,
    TrialSpec,
    task_params_json,
    trial_metadata,
    trial_path,
)

SAMPLE_RATE = 100.0  # Hz, marker pose samples in a trial file


def _messages(spec: TrialSpec, result) -> list:
    from grasplog.schemas.recording.writer import frame_transform, stamp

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


def execute(spec: TrialSpec, params):
    """Run one trial (no I/O): its ``TrialResult`` with the marker sampled for recording."""
    from grasplog.recorder.tasks import run_trial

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
    from grasplog.schemas.recording.writer import write_mcap_atomic

    return write_mcap_atomic(
        trial_path(directory, spec.trial_id),
        topics.TRIAL_TOPICS,
        trial_metadata(spec, params, versions),
        _messages(spec, result),
        library=f"grasplog {versions.get('grasplog', '')}",
    )


# -- workers --------------------------------------------------------------------------------
TRIAL_SECONDS = 0.1  # one task trial here (simulate and write)


def _init_worker(directory: str, params, versions: dict) -> tuple:
    return Path(directory), params, versions


def _run_spec(ctx: tuple, spec: TrialSpec) -> tuple[int, bool]:
    """Run one trial and write its file atomically; returns ``(trial_id, success)``."""
    directory, params, versions = ctx
    result = execute(spec, params)
    write_trial(spec, result, directory, params, versions)
    return spec.trial_id, bool(result.success)


def _stored(path: Path) -> tuple[TrialSpec, str] | None:
    """The spec and task parameters (JSON) of a trial file; None if it is unreadable."""
    from grasplog.schemas.ground.errors import RecordingError
    from grasplog.schemas.recording.trials import read_trial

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
    params_json = task_params_json(params)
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
                "models or task parameters); write into another directory, or delete "
                f"{Path(directory)} to start over"
            )
    return todo


def record_trials(
    directory: Path,
    specs: Sequence[TrialSpec],
    params=None,
    workers: int = 0,
    progress: Progress | None = None,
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
    backend : schemas.ground.pool.Backend, optional
        Where the trials run (default: a local pool of ``workers``).

    Returns
    -------
    dict trial_id -> success of the trials run now (re-used ones are read back by
    :func:`grasplog.schemas.recording.trials.read_trials`).
    """
    from grasplog.recorder.config import TASKS
    from grasplog.recorder.tasks import TaskParams
    from grasplog.schemas.ground.pool import Backend, WorkerJob
    from grasplog.schemas.provenance import package_versions
    from grasplog.schemas.recording.layout import clear_partial_writes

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
    report(progress, done, len(specs))
    versions = package_versions()
    results: dict[int, bool] = {}
    if backend is None:
        backend = Backend.for_items(len(todo), workers, TRIAL_SECONDS)
    job = WorkerJob(_run_spec, _init_worker, (str(directory.resolve()), params, versions))
    for trial_id, ok in backend.run(job, todo, chunk=16 if backend.workers > 1 else 1):
        results[trial_id] = ok
        done += 1
        report(progress, done, len(specs))
    return results
