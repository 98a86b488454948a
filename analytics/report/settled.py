"""When is a grasp's outcome settled?  Markers held over time, from the recorded poses.

The simulator's held-marker test replayed on every recorded ``/bin/markers`` sample; a
grasp's *settled time* is the first sample from which the count equals the recorded
outcome ever after.  Pure reading; the reasoning is in docs/report.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from recorder.grasp import HOLD_BACK, HOLD_DEPTH, HOLD_RADIUS
from schemas import topics
from schemas.ground.geometry import bin_geometry, compose, quat_to_matrix
from schemas.timebase import reader_origin_ns


@dataclass(frozen=True)
class HeldTrace:
    """Markers held over one grasp."""

    grasp_id: int
    t: np.ndarray  # (F,) seconds within the grasp, the marker samples
    held: np.ndarray  # (F,) markers held at each sample
    outcome: int  # markers held in the recorded outcome
    aborted: bool = False  # a live attempt stopped by rule (1) before T (grasplog run)

    @property
    def settled_time(self) -> float:
        """First sample time from which ``held`` equals the outcome to the end."""
        differs = np.flatnonzero(self.held != self.outcome)
        if len(differs) == 0:
            return 0.0
        last = int(differs[-1])
        return float(self.t[last + 1]) if last + 1 < len(self.t) else float("inf")


def _pose(tr) -> np.ndarray:
    return np.array(
        [tr.translation.x, tr.translation.y, tr.translation.z]
        + [tr.rotation.w, tr.rotation.x, tr.rotation.y, tr.rotation.z]
    )


def held_count(marker_xyz: np.ndarray, palm_pose: np.ndarray) -> int:
    """Markers (M, 3 world positions) the simulator's test counts as held by the palm."""
    rot = quat_to_matrix(palm_pose[3:])
    p = (np.asarray(marker_xyz) - palm_pose[:3]) @ rot  # palm frame
    lifted = np.asarray(marker_xyz)[:, 2] >= bin_geometry().wall_top
    near = np.hypot(p[:, 0], p[:, 1]) <= HOLD_RADIUS
    along = (p[:, 2] > HOLD_BACK) & (p[:, 2] < HOLD_DEPTH)
    return int(np.count_nonzero(lifted & near & along))


# reader decoders: wired at merge
def read_held_trace(path: Path, grasp_id: int) -> HeldTrace | None:
    """The held-marker count at every marker sample of one grasp file; None if unusable."""
    wanted = [
        topics.WRIST_POSE.name,
        topics.MARKER_POSES.name,
        topics.STATIC_TRANSFORMS.name,
        topics.OUTCOME.name,
        topics.ABORT.name,
    ]
    wrist_t, wrist, mark_t, marks = [], [], [], []
    palm_in_wrist = None
    outcome = None
    aborted = False
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            origin = reader_origin_ns(reader)
            meta = next((m.metadata for m in reader.iter_metadata() if m.name == "grasplog"), {})
            T = meta.get("grasp_duration")
            T_ns = int(round(1e9 * float(T))) if T is not None else 2**62
            for _, channel, msg in reader.iter_messages(topics=wanted):
                topic = channel.topic
                if topic == topics.WRIST_POSE.name:
                    wrist_t.append(msg.log_time - origin)
                    wrist.append(_pose(topics.WRIST_POSE.message_type.FromString(msg.data)))
                elif topic == topics.MARKER_POSES.name:
                    poses = topics.MARKER_POSES.message_type.FromString(msg.data).poses
                    mark_t.append(msg.log_time - origin)
                    marks.append([[p.position.x, p.position.y, p.position.z] for p in poses])
                elif topic == topics.STATIC_TRANSFORMS.name:
                    tf = topics.STATIC_TRANSFORMS.message_type.FromString(msg.data)
                    if tf.child_frame_id == topics.PALM_FRAME:
                        palm_in_wrist = _pose(tf)
                elif topic == topics.ABORT.name:  # rule (1) fired before T: aborted
                    stop = bool(topics.ABORT.message_type.FromString(msg.data).abort)
                    aborted |= stop and msg.log_time - origin < T_ns - 1_000_000
                else:
                    outcome = int(topics.OUTCOME.message_type.FromString(msg.data).n_markers)
    except Exception:  # noqa: BLE001 - any damaged file is left out of the curve
        return None
    if outcome is None or palm_in_wrist is None or not wrist_t or not mark_t:
        return None
    wrist_t = np.asarray(wrist_t)
    held = []
    for t, xyz in zip(mark_t, marks, strict=True):
        k = max(0, int(np.searchsorted(wrist_t, t, side="right")) - 1)
        held.append(held_count(np.asarray(xyz), compose(wrist[k], palm_in_wrist)))
    times = np.asarray(mark_t, dtype=np.int64) * 1e-9  # simulation time from the grasp start
    return HeldTrace(grasp_id, times, np.asarray(held, dtype=int), outcome, aborted)


def settled_fraction(settled: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Fraction of grasps whose outcome is settled at each time of ``t``."""
    s = np.sort(np.asarray(settled, dtype=float))
    return np.searchsorted(s, np.asarray(t, dtype=float), side="right") / max(len(s), 1)
