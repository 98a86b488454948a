"""Run the vision system (abort paper, Sec. VI-B) over a recorded session and measure it.

The I/O edge of :mod:`grasplog.analytics.vision.pipeline`: read each grasp's MCAP file, decode the palm
frame and the calibration image, run :func:`grasplog.analytics.vision.pipeline.run_pipeline`, and

- write the derived table ``<session>/derived/vision/grasps.parquet`` (one row per
  grasp: vision count, marker poses in the palm frame, confidence, and the simulator's
  count next to it), which replay and analytics can use as labels instead of the
  simulator's ground truth (:func:`load_vision_labels`);
- measure the pipeline against the simulator's ground truth the way Sec. VI-B does:
  the confusion matrices for {0, 1, 2+} and, within multiple markers, {2, 3, 4+}, their
  accuracies with Wilson 95% intervals next to the paper's 265/266 and 126/133, the
  pose error of single-marker grasps, and the failing grasps by likely cause
  (:func:`failure_kind`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from grasplog.analytics.vision.diagnosis import failure_kind
from grasplog.analytics.vision.params import (
    VisionInputError,
    VisionParams,
    VisionResult,
)
from grasplog.analytics.vision.pipeline import run_pipeline
from grasplog.analytics.vision.results import GraspVision, SessionVision
from grasplog.analytics.vision.truth import frames_of, plane_errors_mm, truth_markers, wrong_class
from grasplog.schemas.ground.errors import GrasplogError, RecordingError, SessionError
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.layout import grasp_files, grasp_path, load_session
from grasplog.schemas.recording.reader import GraspRecord, read_usable


def evaluate_record(
    record: GraspRecord, params: VisionParams | None = None, keep_steps: bool = False
) -> tuple[GraspVision, VisionResult]:
    """Run the pipeline on one grasp record and pair the result with its ground truth."""
    import time

    frame, calibration = frames_of(record)
    t0 = time.perf_counter()
    try:
        result = run_pipeline(
            frame, calibration, record.camera_k, record.camera_pose, record.palm_pose, params
        )
    except VisionInputError as e:
        raise RecordingError(f"{record.path.name} (grasp {record.grasp_id}): {e}") from e
    seconds = time.perf_counter() - t0
    truth = truth_markers(record)
    row = GraspVision(
        session_id=str(record.metadata.get("session_id", "")),
        grasp_id=int(record.grasp_id),
        count=int(result.count),
        confidence=float(result.confidence),
        truth_count=int(record.n_markers if record.n_markers is not None else -1),
        marker_x=[float(m.position[0]) for m in result.markers],
        marker_y=[float(m.position[1]) for m in result.markers],
        marker_axis_angle=[float(m.axis_angle) for m in result.markers],
        marker_kind=[m.kind for m in result.markers],
        truth=truth,
        plane_error_mm=plane_errors_mm(record),
        seconds=seconds,
    )
    if row.truth_count >= 0 and wrong_class(row.count, row.truth_count):
        row.failure = failure_kind(record, frame, result)
    if not keep_steps:
        result.steps = {}
    return row, result


VISION_SECONDS = 0.04  # the four steps on one grasp's frames here (37 ms measured)


def _evaluate_path(_, path: str) -> tuple[str, GraspVision | None, str]:
    """Worker: one grasp file -> (path, row or None, problem)."""
    try:
        record, problem = read_usable(Path(path), images=True)
        if record is None:
            return path, None, problem
        row, _ = evaluate_record(record)
        return path, row, ""
    except GrasplogError as e:
        return path, None, str(e)


def run_session(
    session_dir: Path,
    workers: int = 1,
    progress: Progress | None = None,
    grasp_ids: Sequence[int] | None = None,
    backend=None,
) -> SessionVision:
    """Run the pipeline on every complete grasp of a session (optionally in parallel).

    Parameters
    ----------
    session_dir : a recorded session.
    workers : worker processes; 0 means one per core.
    progress : called with (done, total) after each grasp.
    grasp_ids : only these grasps (default: all).
    backend : a :class:`grasplog.schemas.ground.pool.Backend` (default: a local pool of ``workers``).
    """
    import time

    session_dir = Path(session_dir)
    session = load_session(session_dir)
    if grasp_ids is None:
        files = grasp_files(session_dir)
    else:
        files = [grasp_path(session_dir, g) for g in grasp_ids]
        absent = [f.name for f in files if not f.is_file()]
        if absent:
            raise SessionError(f"{session_dir}: no such grasp file(s): {', '.join(absent)}")
    if not files:
        raise SessionError(
            f"{session_dir}: no grasp recordings; record some with "
            f"'grasplog record --out {session_dir}'"
        )
    from grasplog.schemas.ground.pool import Backend, WorkerJob

    if backend is None:
        backend = Backend.for_items(len(files), max(1, workers) if workers else 0, VISION_SECONDS)
    t0 = time.perf_counter()
    rows, damaged = [], []
    paths = [str(f.resolve()) for f in files]
    results = backend.run(WorkerJob(_evaluate_path), paths, chunk=4, ordered=True)
    _collect(results, rows, damaged, progress, len(paths))
    if not rows:
        raise SessionError(
            f"{session_dir}: no grasp could be read by the vision system "
            f"({len(damaged)} damaged: {damaged[0][1] if damaged else ''})"
        )
    return SessionVision(
        session_dir=session_dir,
        session_id=str(session["session_id"]),
        rows=sorted(rows, key=lambda r: r.grasp_id),
        damaged=damaged,
        seconds=time.perf_counter() - t0,
    )


def _collect(results, rows, damaged, progress, total) -> None:
    for done, (path, row, problem) in enumerate(results, start=1):
        if row is None:
            damaged.append((Path(path).name, problem))
        else:
            rows.append(row)
        report(progress, done, total)
