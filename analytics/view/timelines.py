"""The view's three timelines and the time indexes of its rows (see docs/view.md)."""

from __future__ import annotations

import numpy as np
import rerun as rr
from grasplog.analytics.view.sources import GraspView

GRASP = "grasp"  # sequence timeline: grasp id
GRASP_TIME = "grasp_time"  # duration timeline: seconds within the grasp
SESSION_TIME = "session_time"  # duration timeline: grasps laid end to end


def indexes(
    grasp_ids: np.ndarray, grasp_t: np.ndarray | None, session_t: np.ndarray
) -> list[rr.TimeColumn]:
    """Time columns of rows sent with ``rr.send_columns`` (``grasp_t`` None: no grasp_time)."""
    cols = [
        rr.TimeColumn(GRASP, sequence=np.asarray(grasp_ids, dtype=np.int64)),
        rr.TimeColumn(SESSION_TIME, duration=np.asarray(session_t, dtype=float)),
    ]
    if grasp_t is not None:
        cols.append(rr.TimeColumn(GRASP_TIME, duration=np.asarray(grasp_t, dtype=float)))
    return cols


def at_event(view: GraspView, rec: rr.RecordingStream | None, single: bool = False) -> None:
    """Set the current time to the grasp's per-grasp event (for single ``rr.log`` rows).

    On ``session_time`` that is the start of the grasp's slot, so that the frame, the
    per-grasp plots and the annotations change together with the 3D hand at the slot
    boundary; on ``grasp_time`` (one grasp viewed) it is the moment the frame was taken.
    """
    rr.set_time(GRASP, sequence=view.grasp_id, recording=rec)
    rr.set_time(SESSION_TIME, duration=view.start, recording=rec)
    if single:
        rr.set_time(GRASP_TIME, duration=view.event_time, recording=rec)
    else:
        rr.disable_timeline(GRASP_TIME, recording=rec)


def event_indexes(views: list[GraspView], single: bool) -> list[rr.TimeColumn]:
    """Indexes of per-grasp rows sent as columns, the same times as :func:`at_event`."""
    return indexes(
        np.array([v.grasp_id for v in views]),
        np.array([v.event_time for v in views]) if single else None,
        np.array([v.start for v in views]),
    )


def trace_indexes(views: list[GraspView], times: list[np.ndarray]) -> list[rr.TimeColumn]:
    """Indexes of samples at ``times[k]`` seconds within grasp ``views[k]``, end to end."""
    return indexes(
        np.concatenate([np.full(len(t), v.grasp_id) for v, t in zip(views, times, strict=True)]),
        np.concatenate(times),
        np.concatenate([v.start + t for v, t in zip(views, times, strict=True)]),
    )
