"""Read post-grasp task-trial files (``trial_*.mcap``, :mod:`recorder.trials`) back.

:func:`read_trial` gives one :class:`TrialRecord`; :func:`read_trials` reads a directory
and :func:`trial_arrays` stacks states, actions, errors and outcomes for fitting
``phi`` (post-grasp paper Sec. II-B) or scoring validation trials (Sec. III).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from grasplog.errors import RecordingError, SchemaVersionError
from recorder.trials import FILE_KIND, TRIAL_GLOB, TrialSpec
from replay.damage import READ_ERRORS, describe
from replay.reader import stream_records
from schemas import topics


@dataclass
class TrialRecord:
    """One task trial read back from its file."""

    path: Path
    spec: TrialSpec
    metadata: dict
    success: bool
    error: np.ndarray  # (3,) axial m, lateral m, tilt rad
    trajectory: np.ndarray  # (K, 8) t, x, y, z, qw, qx, qy, qz (world)
    judged: dict = field(default_factory=dict)
    warnings: dict = field(default_factory=dict)


def read_trial(path: Path) -> TrialRecord:
    """Read one trial file.

    Raises
    ------
    RecordingError
        Missing, unreadable or truncated file (no ``TaskTrial`` message), or not a trial.
    SchemaVersionError
        Unknown schema version.
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    meta = trial = None
    poses = []
    problem = ""
    with open(path, "rb") as f:
        try:
            for meta_record, topic, record in stream_records(f, path):
                if meta_record is not None:
                    meta = meta_record
                elif topic == topics.TASK_TRIAL.name:
                    trial = topics.TASK_TRIAL.message_type.FromString(record.data)
                elif topic == topics.TASK_MARKER.name:
                    m = topics.TASK_MARKER.message_type.FromString(record.data)
                    tr, q = m.translation, m.rotation
                    poses.append([record.log_time * 1e-9, tr.x, tr.y, tr.z, q.w, q.x, q.y, q.z])
        except SchemaVersionError:
            raise
        except READ_ERRORS as e:
            problem = describe(e, f.tell())
    if meta is None or meta.get("file_kind") != FILE_KIND:
        raise RecordingError(
            f"{path}: not a grasplog task-trial file" + (f" ({problem})" if problem else "")
        )
    if trial is None:
        raise RecordingError(
            f"{path}: trial file has no outcome ({problem or 'truncated'}); delete it and "
            "run the command again to re-record it"
        )
    try:
        spec = TrialSpec.from_json(meta["spec"])
    except READ_ERRORS + (TypeError,) as e:
        raise RecordingError(f"{path}: damaged trial specification ({describe(e)})") from e
    return TrialRecord(
        path=path,
        spec=spec,
        metadata=meta,
        success=bool(trial.success),
        error=np.array(trial.error, dtype=float),
        trajectory=np.array(poses, dtype=float).reshape(-1, 8),
        judged=dict(trial.judged),
        warnings=dict(trial.warnings),
    )


def trial_files(directory: Path) -> list[Path]:
    """The trial files of a directory, in id order."""
    return sorted(Path(directory).glob(TRIAL_GLOB))


def read_trials(directory: Path, ids: set[int] | None = None) -> list[TrialRecord]:
    """Read the trials of ``directory`` (only ``ids`` if given), in id order."""
    out = []
    for path in trial_files(directory):
        if ids is not None and int(path.stem.split("_")[1]) not in ids:
            continue
        out.append(read_trial(path))
    return out


def trial_arrays(records: list[TrialRecord]) -> dict[str, np.ndarray]:
    """Stack trials: ``states``, ``actions``, ``errors`` (n, 3), ``outcomes`` (n,) bool,
    ``seeds``, ``trial_ids``, ``predicted`` and ``belief_probability`` (n,)."""
    return {
        "states": np.array([r.spec.state for r in records], dtype=float).reshape(-1, 3),
        "actions": np.array([r.spec.action for r in records], dtype=float).reshape(-1, 3),
        "errors": np.array([r.error for r in records], dtype=float).reshape(-1, 3),
        "outcomes": np.array([r.success for r in records], dtype=bool),
        "seeds": np.array([r.spec.seed for r in records], dtype=np.int64),
        "trial_ids": np.array([r.spec.trial_id for r in records], dtype=np.int64),
        "predicted": np.array([r.spec.predicted for r in records], dtype=float),
        "belief_probability": np.array([r.spec.belief_probability for r in records], dtype=float),
    }
