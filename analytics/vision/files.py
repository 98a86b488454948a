"""``derived/vision/``: the per-grasp table (grasps.parquet), report.json, step images."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
from grasplog.analytics.vision.results import SessionVision, VisionReport
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.files import (
    atomic_json,
    atomic_write,
    missing_columns,
    of_session,
    read_json,
    read_parquet,
)
from grasplog.schemas.recording.layout import DERIVED, load_session

VISION_DIR = Path(DERIVED, "vision")
TABLE_FILE = "grasps.parquet"
REPORT_FILE = "report.json"
STEPS_DIR = "steps"
VISION_GRASPS = VISION_DIR / TABLE_FILE
VISION_COLUMNS = ("grasp_id", "count", "confidence", "marker_x", "marker_y", "marker_axis_angle")


def load_vision_table(
    session_dir: Path, session_id: str, grasp_ids: list[int]
) -> tuple[pl.DataFrame | None, str]:
    """The vision system's per-grasp results (``derived/vision/grasps.parquet``)."""
    path = Path(session_dir) / VISION_GRASPS
    if not path.exists():
        return None, f"no vision results ({VISION_GRASPS} not found)"
    frame, why = read_parquet(path)
    if frame is None:
        return None, f"{why}: vision counts not shown"
    missing = missing_columns(frame, VISION_COLUMNS)
    if missing:
        return None, f"{VISION_GRASPS} lacks columns {missing}: vision counts not shown"
    return of_session(frame, session_id, grasp_ids).sort("grasp_id"), ""


def vision_dir(session_dir: Path) -> Path:
    return Path(session_dir) / VISION_DIR


def save_results(result: SessionVision, report: VisionReport, out_dir: Path | None = None) -> Path:
    """Write ``grasps.parquet`` and ``report.json`` atomically; returns the table path."""
    out = Path(out_dir) if out_dir is not None else vision_dir(result.session_dir)
    table = out / TABLE_FILE
    atomic_write(table, result.table().write_parquet)
    atomic_json(out / REPORT_FILE, report.to_dict(), sort_keys=False)
    return table


POSE_COLUMNS = ("marker_x", "marker_y", "marker_axis_angle")


def load_vision_labels(
    session_dir: Path, table: Path | None = None, poses: bool = False
) -> pl.DataFrame:
    """The vision system's count per grasp, to use as labels instead of the simulator's.

    Returns
    -------
    polars.DataFrame with columns session_id, grasp_id, count, confidence, and with
    ``poses`` also :data:`POSE_COLUMNS` (one list per grasp: each found marker's palm-frame
    x, y and axis angle).

    Raises
    ------
    DataError
        The table is missing, unreadable, or from another recording of the session.
    """
    session_dir = Path(session_dir)
    path = Path(table) if table is not None else vision_dir(session_dir) / TABLE_FILE
    hint = f"run 'grasplog vision {session_dir}'"
    if not path.is_file():
        raise DataError(f"{session_dir}: no vision labels ({path} not found); {hint} first")
    frame, why = read_parquet(path)
    if frame is None:
        raise DataError(f"{path}: unreadable vision table ({why}); {hint} again")
    wanted = ("session_id", "grasp_id", "count") + (POSE_COLUMNS if poses else ())
    missing = missing_columns(frame, wanted)
    if missing:
        raise DataError(f"{path}: not a vision table (no {', '.join(missing)}); {hint} again")
    session = load_session(session_dir)
    ids = set(frame["session_id"].unique().to_list())
    if ids != {session["session_id"]}:
        raise DataError(
            f"{path}: vision labels are for session {sorted(ids)} but {session_dir} is "
            f"session {session['session_id']} (re-recorded?); {hint} again"
        )
    columns = ["session_id", "grasp_id", "count", "confidence", *(POSE_COLUMNS if poses else ())]
    return frame.select(columns).sort("grasp_id")


def vision_success(sessions, session_ids, grasp_ids) -> np.ndarray:
    """Success of every grasp as the vision system sees it: exactly one marker counted.

    ``session_ids`` and ``grasp_ids`` name the grasps (one entry each, in the caller's
    order) of the recorded ``sessions``, whose vision tables are read with
    :func:`load_vision_labels`.  Raises :class:`DataError` when a grasp has no vision label.
    """
    counts = {}
    for s in sessions:
        table = load_vision_labels(s)
        rows = table.select("session_id", "grasp_id", "count").iter_rows()
        counts.update({(sid, int(g)): int(c) for sid, g, c in rows})
    keys = [(str(s), int(g)) for s, g in zip(session_ids, grasp_ids, strict=True)]
    missing = [k for k in keys if k not in counts]
    if missing:
        raise DataError(
            f"{len(missing)} grasps have no vision label; re-run 'grasplog vision SESSION'"
        )
    return np.array([counts[k] == 1 for k in keys])


def read_vision_report(session_dir: Path) -> dict:
    """``report.json`` of the vision run of a session (FileNotFoundError if absent)."""
    return read_json(vision_dir(session_dir) / REPORT_FILE)
