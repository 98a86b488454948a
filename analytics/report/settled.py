"""When is a grasp's outcome settled?  Markers held over time, from the recorded poses.

The simulator's held-marker test replayed on every recorded ``/bin/markers`` sample; a
grasp's *settled time* is the first sample from which the count equals the recorded
outcome ever after.  Pure reading; the reasoning is in docs/report.md.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from grasplog.schemas.ground.errors import GrasplogError
from grasplog.schemas.ground.geometry import bin_geometry, compose, quat_to_matrix
from grasplog.schemas.ground.inhand import in_hold
from grasplog.schemas.recording.damage import READ_ERRORS
from grasplog.schemas.recording.reader import POSE_TOPICS, marker_poses, read_grasp, wrist_poses


@dataclass(frozen=True)
class HeldTrace:
    """Markers held over one grasp."""

    grasp_id: int
    t: np.ndarray  # (F,) seconds within the grasp, the marker samples
    held: np.ndarray  # (F,) markers held at each sample
    outcome: int  # markers held in the recorded outcome
    aborted: bool = False  # a live attempt stopped by rule (1) before T (grasplog run)
    bin: dict | None = None  # a sequential bin's state at the start (recorder/bin.py)

    @property
    def settled_time(self) -> float:
        """First sample time from which ``held`` equals the outcome to the end; NaN
        when the grasp has no marker poses (an imported session: a real robot's)."""
        if len(self.t) == 0:
            return float("nan")
        differs = np.flatnonzero(self.held != self.outcome)
        if len(differs) == 0:
            return 0.0
        last = int(differs[-1])
        return float(self.t[last + 1]) if last + 1 < len(self.t) else float("inf")


def held_count(marker_xyz: np.ndarray, palm_pose: np.ndarray) -> int:
    """Markers (M, 3 world positions) the simulator's test counts as held by the palm."""
    rot = quat_to_matrix(palm_pose[3:])
    p = (np.asarray(marker_xyz) - palm_pose[:3]) @ rot  # palm frame
    lifted = np.asarray(marker_xyz)[:, 2] >= bin_geometry().wall_top
    return sum(bool(up) and in_hold(q) for up, q in zip(lifted, p, strict=True))


def read_held_trace(path: Path, grasp_id: int) -> HeldTrace | None:
    """The held-marker count at every marker sample of one grasp file; None if unusable."""
    try:
        record = read_grasp(path, images=False, keep=POSE_TOPICS)
        wrist_t, wrist = wrist_poses(record)
        mark_t, marks = marker_poses(record)
    except (GrasplogError, *READ_ERRORS):  # any damaged file is left out of the curve
        return None
    palm_in_wrist = record.palm_in_wrist
    if record.n_markers is None:
        return None
    aborted = record.aborted_at is not None  # rule (1) fired before T
    if not len(mark_t) and record.metadata.get("kind") == "imported":  # no poses to replay
        return HeldTrace(grasp_id, np.zeros(0), np.zeros(0, dtype=int), record.n_markers, aborted)
    if palm_in_wrist is None or not len(wrist_t) or not len(mark_t):
        return None
    held = []
    for t, poses in zip(mark_t, marks, strict=True):
        k = max(0, int(np.searchsorted(wrist_t, t, side="right")) - 1)
        held.append(held_count(poses[:, :3], compose(wrist[k], palm_in_wrist)))
    state = json.loads(record.metadata["bin"]) if "bin" in record.metadata else None
    held = np.asarray(held, dtype=int)
    return HeldTrace(grasp_id, mark_t, held, record.n_markers, aborted, state)


def settled_fraction(settled: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Fraction of grasps whose outcome is settled at each time of ``t`` (of the grasps
    with a settled time: NaN ones, without marker poses, are not counted)."""
    s = np.sort(np.asarray(settled, dtype=float))
    s = s[~np.isnan(s)]
    return np.searchsorted(s, np.asarray(t, dtype=float), side="right") / max(len(s), 1)
