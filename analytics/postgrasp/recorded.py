"""Eq. 3 on recorded grasps (Paolini et al.): the saved models of a post-grasp run decide,
grasp by grasp, the action of each task (``grasplog postgrasp decide``)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from grasplog.analytics.postgrasp.config import (
    THRESHOLD,
    check_probability,
    session_directories,
)
from grasplog.analytics.postgrasp.decision import GraspDecision, decide_grasp
from grasplog.analytics.postgrasp.files import POSTGRASP_DIR, load_models


@dataclass
class RecordedDecision:
    """What :func:`decide_session` says for one recorded grasp."""

    grasp_id: int
    path: Path
    record: object | None  # the grasp's GraspRecord (no images); None: left out
    problem: str | None  # why the file was left out
    decisions: dict[str, GraspDecision]  # per task (empty when left out)


def decide_session(
    session_dir: Path, grasp_ids: Sequence[int], models_dir: Path | None = None, threshold=THRESHOLD
) -> Iterator[RecordedDecision]:
    """Eq. 3 (:func:`decide_grasp`) for recorded grasps of a session, one after the other.

    ``models_dir``: where ``models.pkl`` is (default ``SESSION/derived/postgrasp``).  The
    threshold, the session and the models are checked before the first grasp is read; a
    grasp file that cannot be read is yielded with its ``problem`` and no decisions.
    """

    check_probability("threshold", threshold)
    (session_dir,) = session_directories(session_dir)
    models = load_models(models_dir or session_dir / POSTGRASP_DIR)
    return (_decide_recorded(session_dir, gid, models, threshold) for gid in grasp_ids)


def _decide_recorded(session_dir: Path, gid: int, models: dict, threshold) -> RecordedDecision:
    from grasplog.schemas.recording.layout import grasp_path
    from grasplog.schemas.recording.reader import read_usable

    path = grasp_path(session_dir, gid)
    rec, problem = read_usable(path, images=False)
    if rec is None:
        return RecordedDecision(gid, path, None, problem, {})
    decisions = decide_grasp(models, rec.encoder_position[-1], threshold)
    return RecordedDecision(gid, path, rec, None, decisions)
