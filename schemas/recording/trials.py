"""Read post-grasp task-trial files (``trial_*.mcap``, :mod:`grasplog.recorder.trials`) back.

:func:`read_trial` gives one :class:`TrialRecord`; :func:`read_trials` reads a directory
and :func:`trial_arrays` stacks states, actions, errors and outcomes for fitting
``phi`` (post-grasp paper Sec. II-B) or scoring validation trials (Sec. III).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from grasplog.schemas import SCHEMA_VERSION, topics
from grasplog.schemas.ground.errors import RecordingError, SchemaVersionError
from grasplog.schemas.provenance import machine
from grasplog.schemas.recording.damage import READ_ERRORS, describe, stream_records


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


TRIAL_GLOB = "trial_*.mcap"
TRIAL_KINDS = ("perturbed", "belief", "most-likely")
FILE_KIND = "task_trial"


@dataclass(frozen=True)
class TrialSpec:
    """Everything that determines one trial (with :class:`~grasplog.recorder.tasks.TaskParams`).

    Attributes
    ----------
    trial_id : int
    task : {"place", "drop", "insert"}
    kind : {"perturbed", "belief", "most-likely"}
        A Sec. II-B trial with ``p = x + eps``, or a validation trial whose action was
        chosen by the belief rule (post-grasp paper, Eq. 3) or by the most-likely pose.
    state, action : tuple of 3 float
        True ``x`` and believed ``p`` (``x_palm`` m, ``y_palm`` m, ``theta`` rad).
    seed : int
        Release-noise seed of :func:`~grasplog.recorder.tasks.run_trial`.
    source_session : str
        Session id of the grasp that gave ``x`` ("" if none).
    source_grasp : int
        Its grasp id (-1 if none).
    predicted, belief_probability : float
        Success probability the deciding rule claimed, and that of Eq. 3 (post-grasp paper)
        for the action (NaN for perturbed trials).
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


def task_params_json(params) -> str:
    """The task parameters as a trial file's ``task_params`` metadata holds them."""
    return json.dumps(asdict(params), sort_keys=True)


def trial_metadata(spec: TrialSpec, params, versions: dict) -> dict[str, str]:
    """The metadata record of a trial file (all values are strings)."""
    return {
        "schema_version": str(SCHEMA_VERSION),
        "file_kind": FILE_KIND,
        "trial_id": str(spec.trial_id),
        "task": spec.task,
        "spec": spec.to_json(),
        "task_params": task_params_json(params),
        "versions": json.dumps(versions, sort_keys=True),
        "machine": json.dumps(machine(), sort_keys=True),
    }
