"""What ``grasplog view`` shows: the plan (grasps, derived results found) and the grasps read.

:func:`plan_view` finds the grasps and the derived results present; :func:`read_views`
reads the grasps in batches.  No Rerun here; see docs/view.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl
from grasplog.analytics.postgrasp.files import PostgraspResults, load_postgrasp
from grasplog.analytics.view.vision_steps import VisionPipeline, load_vision_pipeline
from grasplog.analytics.vision.files import load_vision_table
from grasplog.replay.artifacts import load_probabilities, load_tau_table
from grasplog.schemas.ground.errors import RecordingError, SessionError
from grasplog.schemas.recording.layout import grasp_files, grasp_id_of, load_session
from grasplog.schemas.recording.reader import (
    POSE_TOPICS,
    GraspRecord,
    marker_poses,
    read_usable,
    wrist_poses,
)

BATCH = 32  # grasps read (and logged) together
WORLD_RATE = 10.0  # Hz, hand pose in 3D (recorded at 100 Hz)
MARKER_RATE = 2.0  # Hz, marker poses in 3D (recorded at 10 Hz)
SLOT_MARGIN = 0.25  # seconds, at least this gap between grasps on session_time
PHASES = ("t_descend", "t_close", "t_lift", "t_present", "t_still")  # of a recorded grasp


# --------------------------------------------------------------------------- the plan


@dataclass
class ViewPlan:
    """What will be shown: the grasps, the derived results found, and why others are not."""

    session_dir: Path
    session: dict  # session.json
    files: list[tuple[int, Path]]  # (grasp id, file) to view, in id order
    slot: float  # seconds per grasp on session_time
    probabilities: pl.DataFrame | None = None  # rows of the chosen n, viewed grasps
    abort_points: int | None = None  # the chosen n
    tau_table: dict | None = None
    vision_table: pl.DataFrame | None = None  # derived/vision/grasps.parquet rows
    postgrasp: PostgraspResults | None = None  # derived/postgrasp/, when both files are there
    pipeline: VisionPipeline | None = None  # analytics.vision.pipeline.run_pipeline, if usable
    world: bool = True  # log the 3D world
    notes: list[str] = field(default_factory=list)

    @property
    def single(self) -> bool:
        """One grasp viewed: ``grasp_time`` is its own clock and the default timeline."""
        return len(self.files) == 1

    @property
    def has_probability(self) -> bool:
        """Replay's p_i exist, or this is a live run (its attempts carry their decisions)."""
        return self.probabilities is not None or bool(self.session.get("live"))

    @property
    def plot_seconds(self) -> float:
        """Seconds on the x axis of the per-grasp plots: the recorded grasp length."""
        return grasp_length(self.session) or 3.4


def grasp_length(session: dict) -> float:
    """Seconds of a recorded grasp by the session's scene (its phases); 0 when unknown."""
    scene = session.get("scene", {})
    return sum(float(scene.get(k, 0.0)) for k in PHASES)


def session_slot(session: dict) -> float:
    """Seconds per grasp on ``session_time``: the recorded length, rounded up, plus a gap."""
    return float(math.ceil((grasp_length(session) or 3.5) + SLOT_MARGIN))


def select_grasp_files(session_dir: Path, grasps: Iterable[int] | None) -> list[tuple[int, Path]]:
    """The (id, file) pairs of the requested grasps; all complete files when ``grasps`` is None.

    Raises
    ------
    SessionError
        A requested grasp id has no file in the session, or the session has no grasps.
    """
    by_id = {gid: p for p in grasp_files(session_dir) if (gid := grasp_id_of(p)) is not None}
    if not by_id:
        raise SessionError(
            f"{session_dir}: no grasp recordings; record some with "
            f"'grasplog record --out {session_dir}'"
        )
    if grasps is None:
        return sorted(by_id.items())
    wanted = sorted(set(int(g) for g in grasps))
    missing = [g for g in wanted if g not in by_id]
    if missing:
        shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
        raise SessionError(
            f"{session_dir}: no recording of grasp(s) {shown}; "
            f"this session has grasps {min(by_id)}..{max(by_id)} ({len(by_id)} files)"
        )
    return [(g, by_id[g]) for g in wanted]


def plan_view(
    session_dir: Path,
    grasps: Iterable[int] | None = None,
    abort_points: int | None = None,
    vision_steps: bool = True,
    world: bool = True,
) -> ViewPlan:
    """Find the grasps and the derived results to show (reads no grasp file yet)."""
    session_dir = Path(session_dir)
    session = load_session(session_dir)
    files = select_grasp_files(session_dir, grasps)
    ids = [g for g, _ in files]
    plan = ViewPlan(session_dir, session, files, session_slot(session), world=world)
    sid = session.get("session_id", "")
    plan.probabilities, plan.abort_points, note = load_probabilities(
        session_dir, sid, ids, abort_points
    )
    live = (session.get("live") or {}).get("policy") or {}
    if plan.probabilities is None and live.get("n"):
        plan.abort_points, note = int(live["n"]), ""  # the decisions are in the attempt files
    plan.notes += [note] if note else []
    plan.tau_table, note = load_tau_table(session_dir)
    plan.notes += [note] if note else []
    plan.vision_table, note = load_vision_table(session_dir, sid, ids)
    plan.notes += [note] if note else []
    plan.postgrasp, note = load_postgrasp(session_dir)
    plan.notes += [note] if note else []
    if vision_steps:
        plan.pipeline, note = load_vision_pipeline()
        plan.notes += [note] if note else []
    return plan


# --------------------------------------------------------------------------- reading


@dataclass
class WorldTrace:
    """What the 3D view needs from one grasp file, decimated."""

    wrist_t: np.ndarray  # (W,) seconds
    wrist_pose: np.ndarray  # (W, 7) world, (x y z qw qx qy qz)
    marker_t: np.ndarray  # (F,) seconds
    marker_pose: np.ndarray  # (F, M, 7) world


def _every(t: np.ndarray, rate: float) -> np.ndarray:
    """Indices that decimate samples at times ``t`` to about ``rate`` Hz, keeping the last."""
    if len(t) < 2:
        return np.arange(len(t))
    step = max(1, int(round(1.0 / (rate * float(np.median(np.diff(t)))))))
    idx = np.arange(0, len(t), step)
    return idx if idx[-1] == len(t) - 1 else np.append(idx, len(t) - 1)


def read_world(record: GraspRecord) -> WorldTrace | None:
    """Wrist and marker poses of one grasp (``/tf/wrist``, ``/bin/markers``), or None.

    ``record`` was read with ``keep=POSE_TOPICS`` (the topics it needs kept raw), so its
    file is read once."""
    try:
        wrist_t, wrist = wrist_poses(record)
        mark_t, marks = marker_poses(record)
    except RecordingError:
        return None  # the 3D view is optional, the rest of the grasp is shown
    if not len(wrist_t) or not len(mark_t):
        return None
    wi, mi = _every(wrist_t, WORLD_RATE), _every(mark_t, MARKER_RATE)
    return WorldTrace(wrist_t[wi], wrist[wi], mark_t[mi], marks[mi])


@dataclass
class GraspView:
    """One grasp as the logger needs it."""

    record: GraspRecord
    start: float  # seconds: start of its slot on session_time
    world: WorldTrace | None

    @property
    def grasp_id(self) -> int:
        return self.record.grasp_id

    @property
    def event_time(self) -> float:
        """Seconds within the grasp at which per-grasp rows are logged: the frame's time."""
        r = self.record
        if r.image_time is not None:
            return float(r.image_time)
        return float(r.encoder_t[-1]) if len(r.encoder_t) else r.grasp_duration


def read_views(plan: ViewPlan, skipped: list[tuple[int, str]]) -> Iterator[list[GraspView]]:
    """Batches of readable grasps; unreadable or incomplete ones go to ``skipped``."""
    batch: list[GraspView] = []
    for gid, path in plan.files:
        record, problem = read_usable(
            path,
            images=True,
            keep=POSE_TOPICS if plan.world else (),
            session_id=plan.session.get("session_id"),
        )
        if record is None:
            skipped.append((gid, problem))
            continue
        world = read_world(record) if plan.world else None
        record.raw = {}  # decimated into ``world``
        batch.append(GraspView(record, gid * plan.slot, world))
        if len(batch) == BATCH:
            yield batch
            batch = []
    if batch:
        yield batch


def vision_poses(row: dict) -> Iterator[tuple[float, float, float]]:
    """(x, y, axis angle) of each marker in a vision-results row (lists may be null)."""
    xs, ys, angles = (row.get(k) or [] for k in ("marker_x", "marker_y", "marker_axis_angle"))
    yield from zip(xs, ys, angles, strict=False)
