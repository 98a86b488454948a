"""One motion as a session: recorded in chunks (resumable), then judged by the replay
protocol (Section V of the abort paper) -- the two steps every trial and every arm of
the confirmation take.

The same steps as ``grasplog record`` and ``grasplog replay`` (:func:`grasplog.api.record`,
:func:`grasplog.api.replay_sessions`), taken from the layers beneath, so that a trial's
directory is a session like any other: ``info``, ``replay``, ``view`` and ``report``
work on it, and its ``derived/replay`` is what ``replay`` writes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from grasplog.recorder.config import RecordConfig, SceneParams
from grasplog.replay.config import ReplayConfig
from grasplog.schemas.ground.pool import Backend
from grasplog.schemas.recording.layout import SESSION_FILE


@dataclass
class Judged:
    """What the replay protocol says of a motion's session, in seconds."""

    grasps: int
    successes: int
    T: float  # seconds per grasp (the motion's signature span)
    seconds: float  # expected seconds to a success, recommended policy, held-out grasps
    seconds_ci: tuple[float, float]  # its bootstrap 95% CI
    never_seconds: float  # the same without abort, on the same held-out grasps
    holdout: int  # held-out grasps
    n: int  # abort points of the recommended policy
    policy: str  # "never" | "stopping" | "exact"

    @property
    def f(self) -> float:
        return self.successes / self.grasps if self.grasps else math.nan

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["seconds_ci"] = list(self.seconds_ci)
        return d


def recorded_counts(session_dir: Path) -> tuple[int, int]:
    """(grasps, successes) already on disk in ``session_dir`` ((0, 0) for a new one)."""
    if not (Path(session_dir) / SESSION_FILE).exists():
        return 0, 0
    from grasplog.schemas.recording.layout import grasp_files

    if not grasp_files(session_dir):
        return 0, 0
    from grasplog.schemas.recording.reader import read_session

    data = read_session(session_dir)
    return len(data.success), int(data.success.sum())


def record_until(
    session_dir: Path,
    grasps: int,
    seed: int,
    scene: SceneParams,
    workers: int,
    backend: Backend | None,
    on_grasp: Callable[[int, int], None] | None = None,
) -> None:
    """Record (or extend, or resume) the session ``session_dir`` up to ``grasps`` grasps
    of seed ``seed`` and scene ``scene``, as ``grasplog record [--resume]`` does."""
    from grasplog.recorder.session import prepare_session, record_session
    from grasplog.schemas.recording.lock import writer_lock

    session_dir = Path(session_dir)
    resume = (session_dir / SESSION_FILE).exists()
    cfg = RecordConfig(out=session_dir, grasps=grasps, seed=seed, workers=workers, scene=scene)
    with writer_lock(session_dir, "study"):
        meta = prepare_session(cfg, resume)
        record_session(cfg, resume=resume, session=meta, backend=backend, on_grasp=on_grasp)


def judge(session_dir: Path, replay: ReplayConfig) -> Judged:
    """Run the replay protocol on ``session_dir`` (artefacts to its ``derived/replay``, as
    ``grasplog replay`` writes them) and read its recommended policy in seconds.

    Raises :class:`grasplog.schemas.ground.errors.DataError` when the grasps cannot
    support the protocol (too few successes or failures).
    """
    from grasplog.replay.artifacts import derived_dir, replay_and_save
    from grasplog.schemas.recording.reader import read_session

    data = read_session(session_dir, workers=max(1, replay.workers))
    success = data.success
    result = replay_and_save(data, success, replay, derived_dir(session_dir))
    T = float(data.grasp_duration)
    row = result.recommended_row
    held = row.holdout
    lo, hi = held.tau_ci
    return Judged(
        grasps=len(success),
        successes=int(success.sum()),
        T=T,
        seconds=held.tau * T,
        seconds_ci=(lo * T, hi * T),
        never_seconds=result.baseline_tau_holdout * T,
        holdout=held.grasps,
        n=row.n,
        policy=row.policy,
    )
