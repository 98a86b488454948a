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

import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import polars as pl
from grasplog.analytics.stats import wilson_interval
from grasplog.analytics.vision import pipeline as vision
from grasplog.analytics.vision.files import STEPS_DIR, TABLE_SCHEMA, vision_dir
from grasplog.schemas.ground.errors import DataError, GrasplogError, RecordingError, SessionError
from grasplog.schemas.ground.files import atomic_bytes
from grasplog.schemas.ground.geometry import bin_geometry, quat_to_matrix
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.layout import grasp_files, grasp_path, load_session
from grasplog.schemas.recording.reader import GraspRecord, marker_array, read_usable

#: The paper's figures (Sec. VI-B): correct / images.
PAPER_012 = (265, 266)
PAPER_234 = (126, 133)
END_ON_TILT = np.deg2rad(50.0)  # a marker steeper than this is "seen end-on"


# -- one grasp ---------------------------------------------------------------------------


@dataclass
class TruthMarker:
    """The simulator's pose of one held marker, as the report needs it (palm frame)."""

    position: list[float]  # (3,) metres
    axis: list[float]  # (3,) unit vector of the marker axis
    axis_angle: float  # radians in [0, pi)
    tilt: float  # radians


@dataclass
class GraspVision:
    """The vision result of one grasp, with the ground truth it is judged against."""

    session_id: str
    grasp_id: int
    count: int
    confidence: float
    truth_count: int
    marker_x: list[float]
    marker_y: list[float]
    marker_axis_angle: list[float]
    marker_kind: list[str] = field(default_factory=list)
    truth: list[TruthMarker] = field(default_factory=list)
    plane_error_mm: list[float] = field(default_factory=list)  # per truth marker
    failure: str = ""  # likely cause when the count is wrong (see failure_kind)
    seconds: float = 0.0  # pipeline time


def frames_of(record: GraspRecord) -> tuple[np.ndarray, np.ndarray]:
    """Decode a grasp's palm frame and calibration image to RGB, with clear errors."""
    where = f"{record.path.name} (grasp {record.grasp_id})"
    if record.image_jpeg is None:
        raise RecordingError(f"{where}: no palm-camera frame recorded")
    if record.calibration_jpeg is None:
        raise RecordingError(
            f"{where}: no empty-hand calibration image recorded; the vision system "
            "subtracts it (Sec. VI-B step 1)"
        )
    try:
        frame = vision.decode_image(record.image_jpeg, "palm-camera frame")
        calibration = vision.decode_image(record.calibration_jpeg, "calibration image")
    except vision.VisionInputError as e:
        raise RecordingError(f"{where}: {e}") from e
    return frame, calibration


def truth_markers(record: GraspRecord) -> list[TruthMarker]:
    out = []
    for h in record.held:
        axis = quat_to_matrix(h.quaternion)[:, 2]
        out.append(
            TruthMarker(
                [float(v) for v in h.position],
                [float(v) for v in axis],
                float(h.axis_angle),
                float(h.tilt),
            )
        )
    return out


def plane_errors_mm(record: GraspRecord, height: float = vision.PLANE_HEIGHT) -> list[float]:
    """Error of the palm-plane assumption alone: project each true centre, back-project.

    The difference (mm, in the palm plane) between a marker's true centre and where the
    back-projection onto ``z = height`` puts its image, i.e. the error a perfect
    detector would still make.
    """
    if not record.held:
        return []
    centres = np.array([h.position for h in record.held])
    uv = vision.palm_to_pixels(centres, record.camera_k, record.camera_pose, record.palm_pose)
    xy = vision.pixels_to_palm(uv, record.camera_k, record.camera_pose, record.palm_pose, height)
    return [float(v) for v in 1e3 * np.linalg.norm(xy - centres[:, :2], axis=1)]


def evaluate_record(
    record: GraspRecord, params: vision.VisionParams | None = None, keep_steps: bool = False
) -> tuple[GraspVision, vision.VisionResult]:
    """Run the pipeline on one grasp record and pair the result with its ground truth."""
    import time

    frame, calibration = frames_of(record)
    t0 = time.perf_counter()
    try:
        result = vision.run_pipeline(
            frame, calibration, record.camera_k, record.camera_pose, record.palm_pose, params
        )
    except vision.VisionInputError as e:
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


def wrong_class(count: int, truth: int) -> bool:
    """Is ``count`` wrong in {0, 1, 2+} or, for two or more true markers, in {2, 3, 4+}?"""
    return _class012(count) != _class012(truth) or (
        truth >= 2 and _class234(count) != _class234(truth)
    )


def _evaluate_path(path: str) -> tuple[str, GraspVision | None, str]:
    """Worker: one grasp file -> (path, row or None, problem)."""
    try:
        record, problem = read_usable(Path(path), images=True)
        if record is None:
            return path, None, problem
        row, _ = evaluate_record(record)
        return path, row, ""
    except GrasplogError as e:
        return path, None, str(e)


# -- why a count is wrong ------------------------------------------------------------------


def capsule_silhouettes(
    record: GraspRecord, poses: Sequence[tuple[np.ndarray, np.ndarray]], shape: tuple[int, int]
) -> tuple[list[np.ndarray], list[float]]:
    """Image silhouette and mean depth of capsules given as (centre, axis) in the palm frame.

    Each capsule is drawn as discs along its axis, each disc's radius from its depth.
    """
    rot, origin = vision.camera_in_palm(record.camera_pose, record.palm_pose)
    k = record.camera_k
    f = 0.5 * (k[0, 0] + k[1, 1])
    half = 0.5 * (vision.MARKER_LENGTH - vision.MARKER_DIAMETER)
    s = np.linspace(-half, half, 25)
    sil, depth = [], []
    for centre, axis in poses:
        pts = np.asarray(centre)[None, :] + s[:, None] * np.asarray(axis)[None, :]
        cam = (rot.T @ (pts.T - origin[:, None])).T
        m = np.zeros(shape, np.uint8)
        for p in cam:
            if p[2] <= 1e-3:
                continue
            u, v = (k @ p)[:2] / p[2]
            r = f * 0.5 * vision.MARKER_DIAMETER / p[2]
            if -r < u < shape[1] + r and -r < v < shape[0] + r:
                cv2.circle(m, (int(round(u)), int(round(v))), max(1, int(round(r))), 1, -1)
        sil.append(m > 0)
        depth.append(float(cam[:, 2].mean()))
    return sil, depth


def held_masks(
    record: GraspRecord, shape: tuple[int, int]
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Silhouette of each held marker, and the part of it no other held marker hides.

    Markers are painted far to near, so ``exclusive[i]`` is where held marker ``i`` is
    the nearest held marker to the camera.
    """
    poses = [(h.position, quat_to_matrix(h.quaternion)[:, 2]) for h in record.held]
    sil, depth = capsule_silhouettes(record, poses, shape)
    owner = np.full(shape, -1)
    for i in np.argsort(depth)[::-1]:  # far to near
        owner[sil[i]] = i
    return sil, [owner == i for i in range(len(sil))]


def marker_poses_at_image(record: GraspRecord) -> tuple[np.ndarray, np.ndarray]:
    """World poses (N, 7) of every marker near the image time, from the 10 Hz snapshots.

    The last ``/bin/markers`` snapshot can be up to 0.1 s older than the image; a
    marker falling or sliding off the hand moves centimetres in that time.  Returns the
    last snapshot and its linear extrapolation to the image time from the last two
    snapshots (orientations: the last); the truth is near one or the other.
    """
    snaps = record.marker_snapshots  # read with the grasp, the last two
    if not snaps:
        return np.zeros((0, 7)), np.zeros((0, 7))
    decode = marker_array

    t1, last = snaps[-1][0], decode(snaps[-1][1])
    ahead = last.copy()
    if len(snaps) == 2 and record.image_time is not None and t1 > snaps[0][0]:
        t0, before = snaps[0][0], decode(snaps[0][1])
        ahead[:, :3] += (last[:, :3] - before[:, :3]) * (record.image_time - t1) / (t1 - t0)
    return last, ahead


def unheld_in_view(record: GraspRecord, yellow: np.ndarray, held_sil: list[np.ndarray]) -> int:
    """How many lifted markers the simulator does not count as held show in the image.

    From the marker snapshots (:func:`marker_poses_at_image`): markers out of the bin
    and not among the held ones (e.g. carried on the back of the palm beyond
    its rim, or falling) whose silhouette, widened by a marker width, covers marker
    colour that no held marker explains.
    """
    try:
        snapshots = marker_poses_at_image(record)
    except Exception:  # the report's diagnosis is best effort; the count stands
        return 0
    w, length = vision.marker_image_size(record.camera_k, record.camera_pose, record.palm_pose)
    grow = np.ones((int(2 * w) | 1, int(2 * w) | 1), np.uint8)
    explained = np.zeros(yellow.shape, bool)
    for s in held_sil:
        explained |= s
    unexplained = yellow & ~(cv2.dilate(explained.astype(np.uint8), grow) > 0)
    r_p = quat_to_matrix(record.palm_pose[3:])
    held = np.array([h.position for h in record.held]).reshape(-1, 3)
    seen: set[int] = set()
    for poses in snapshots:
        in_palm = (poses[:, :3] - record.palm_pose[:3]) @ r_p
        lifted = poses[:, 2] > bin_geometry().wall_top  # above the bin's walls
        if len(held):
            dist = np.linalg.norm(held[None] - in_palm[:, None], axis=2)
            lifted &= np.min(dist, axis=1) > 0.03
        ids = [i for i in np.flatnonzero(lifted) if i not in seen]
        others = [(in_palm[i], r_p.T @ quat_to_matrix(poses[i, 3:])[:, 2]) for i in ids]
        sil, _ = capsule_silhouettes(record, others, yellow.shape)
        for i, s in zip(ids, sil, strict=True):
            if ((cv2.dilate(s.astype(np.uint8), grow) > 0) & unexplained).sum() > 0.1 * w * length:
                seen.add(int(i))
    return len(seen)


def failure_kind(record: GraspRecord, frame: np.ndarray, result: vision.VisionResult) -> str:
    """The likely cause of a wrong count, from the ground truth (for the report).

    Checked in order; the first that applies is returned:

    - ``unheld``: (overcounts) as many lifted markers as were counted too many are in
      view but not held by the simulator's definition, e.g. lying on the back of the
      palm beyond its rim, or falling (:func:`unheld_in_view`): the camera sees them,
      the ground truth does not count them;
    - ``end-on``: a held marker points at the camera (tilt over 50 deg), so it has no
      long straight edge (the paper's one {0, 1, 2+} failure);
    - ``hidden``: (undercounts) a held marker shows less than a quarter of its
      silhouette as colour of its own (under other markers, or out of the image);
    - ``finger``: a held marker is more than 40% covered by the hand's dark fingers;
    - ``parallel``: two held markers lie within 15 deg and about one width of each other
      in the image, so their outlines merge (undercount) or fragment (overcount);
    - ``overcount`` / ``undercount``: none of these (fragmented or merged regions).
    """
    shape = frame.shape[:2]
    hsv = cv2.cvtColor(frame, cv2.COLOR_RGB2HSV)
    p = vision.VisionParams()
    yellow = cv2.inRange(
        hsv, np.array([p.hue_min, p.sat_min, p.val_min]), np.array([p.hue_max, 255, 255])
    )
    yellow = yellow > 0
    dark = hsv[..., 2] <= p.occluder_val_max
    sil, excl = held_masks(record, shape)
    excess = result.count - len(record.held)
    if excess > 0 and unheld_in_view(record, yellow, sil) >= excess:
        return "unheld"
    if any(h.tilt > END_ON_TILT for h in record.held):
        return "end-on"
    full = [vision_silhouette_area(record, h) for h in record.held]
    for e, a in zip(excl, full, strict=True):
        if excess < 0 and (e & yellow).sum() < 0.25 * a:
            return "hidden"
    for s in sil:
        if s.sum() and (s & dark).sum() > 0.4 * s.sum():
            return "finger"
    if _parallel_pair(record):
        return "parallel"
    return "overcount" if result.count > len(record.held) else "undercount"


def vision_silhouette_area(record: GraspRecord, held) -> float:
    """Image area (pixels) of a marker lying flat at ``held``'s depth, for the ratios."""
    w, length = vision.marker_image_size(
        record.camera_k, record.camera_pose, record.palm_pose, float(held.position[2])
    )
    return w * length


def _parallel_pair(record: GraspRecord) -> bool:
    held = record.held
    for i in range(len(held)):
        for j in range(i + 1, len(held)):
            a, b = held[i], held[j]
            d_angle = abs(a.axis_angle - b.axis_angle)
            d_angle = min(d_angle, np.pi - d_angle)
            if d_angle > np.deg2rad(15):
                continue
            # distance between the two axes in the palm plane, perpendicular to them
            u = np.array([np.cos(a.axis_angle), np.sin(a.axis_angle)])
            off = (b.position - a.position)[:2]
            if abs(off[0] * u[1] - off[1] * u[0]) < 1.5 * vision.MARKER_DIAMETER:
                return True
    return False


# -- a whole session -------------------------------------------------------------------------


@dataclass
class SessionVision:
    """The vision results of every usable grasp of a session, and the files left out."""

    session_dir: Path
    session_id: str
    rows: list[GraspVision]
    damaged: list[tuple[str, str]]  # (file name, why)
    seconds: float = 0.0  # wall time

    def table(self) -> pl.DataFrame:
        return rows_table(self.rows)


def rows_table(rows: Sequence[GraspVision]) -> pl.DataFrame:
    """The derived table: one row per grasp, columns :data:`TABLE_SCHEMA`."""
    data = {k: [getattr(r, k) for r in rows] for k in TABLE_SCHEMA}
    return pl.DataFrame(data, schema=TABLE_SCHEMA).sort("grasp_id")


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
    from grasplog.schemas.ground.pool import InProcessBackend, LocalBackend, WorkerJob

    if backend is None:
        n_workers = (os.cpu_count() or 1) if workers == 0 else max(1, workers)
        backend = InProcessBackend() if n_workers == 1 else LocalBackend(n_workers)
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


# -- the report ---------------------------------------------------------------------------------


def _class012(n: int) -> int:
    return min(n, 2)


def _class234(n: int) -> int:
    """0: fewer than 2, 1: two, 2: three, 3: four or more."""
    return 0 if n < 2 else min(n, 4) - 1


@dataclass
class Accuracy:
    correct: int
    n: int
    ci: tuple[float, float]

    @property
    def value(self) -> float:
        return self.correct / self.n if self.n else float("nan")

    @classmethod
    def of(cls, correct: int, n: int) -> Accuracy:
        return cls(int(correct), int(n), wilson_interval(int(correct), int(n)))


@dataclass
class VisionReport:
    """What ``grasplog vision SESSION`` prints (and saves as ``report.json``)."""

    session_id: str
    grasps: int
    damaged: int
    confusion_012: list[list[int]]  # rows truth 0, 1, 2+; columns vision 0, 1, 2+
    confusion_234: list[list[int]]  # rows truth 2, 3, 4+; columns vision 0-1, 2, 3, 4+
    accuracy_012: Accuracy
    accuracy_234: Accuracy
    paper_012: Accuracy
    paper_234: Accuracy
    pose_n: int  # grasps where truth and vision both say one marker
    position_mm: tuple[float, float]  # median, 95th percentile
    axis_deg: tuple[float, float]
    plane_mm: tuple[float, float]  # error of the plane assumption alone (single markers)
    plane_all_mm: tuple[float, float]  # the same over every held marker
    confident_share: float  # grasps with confidence >= 0.5
    accuracy_012_confident: Accuracy
    accuracy_012_unsure: Accuracy
    failures: dict[str, list[int]]  # kind -> grasp ids (wrong {0, 1, 2+} class first)
    failures_012: list[int]
    frames_per_second: float

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("accuracy_012", "accuracy_234", "paper_012", "paper_234"):
            d[k]["value"] = getattr(self, k).value
        return d


def _pct(values: list[float]) -> tuple[float, float]:
    if not values:
        return float("nan"), float("nan")
    return float(np.median(values)), float(np.percentile(values, 95))


def pose_errors(rows: Sequence[GraspVision]) -> tuple[list[float], list[float]]:
    """Position (mm) and axis-angle (deg) errors where truth and vision both say one."""
    pos, ang = [], []
    for r in rows:
        if r.truth_count == 1 and r.count == 1 and r.truth:
            t = r.truth[0]
            pos.append(
                1e3 * float(np.hypot(r.marker_x[0] - t.position[0], r.marker_y[0] - t.position[1]))
            )
            d = abs(r.marker_axis_angle[0] - t.axis_angle) % np.pi
            ang.append(float(np.degrees(min(d, np.pi - d))))
    return pos, ang


def build_report(result: SessionVision) -> VisionReport:
    """Confusion matrices, accuracies with Wilson 95% CIs, pose errors, failures."""
    rows = [r for r in result.rows if r.truth_count >= 0]
    c012 = np.zeros((3, 3), int)
    c234 = np.zeros((3, 4), int)
    for r in rows:
        c012[_class012(r.truth_count), _class012(r.count)] += 1
        if r.truth_count >= 2:
            c234[_class234(r.truth_count) - 1, _class234(r.count)] += 1
    pos, ang = pose_errors(rows)
    plane = [e for r in rows if r.truth_count == 1 for e in r.plane_error_mm]
    plane_all = [e for r in rows for e in r.plane_error_mm]
    sure = [r for r in rows if r.confidence >= 0.5]
    unsure = [r for r in rows if r.confidence < 0.5]

    def acc012(rs):
        return Accuracy.of(sum(_class012(r.count) == _class012(r.truth_count) for r in rs), len(rs))

    failures: dict[str, list[int]] = {}
    for r in rows:
        if r.failure:
            failures.setdefault(r.failure, []).append(r.grasp_id)
    secs = sum(r.seconds for r in result.rows)
    return VisionReport(
        session_id=result.session_id,
        grasps=len(rows),
        damaged=len(result.damaged),
        confusion_012=c012.tolist(),
        confusion_234=c234.tolist(),
        accuracy_012=Accuracy.of(np.trace(c012), c012.sum()),
        accuracy_234=Accuracy.of(c234[0, 1] + c234[1, 2] + c234[2, 3], c234.sum()),
        paper_012=Accuracy.of(*PAPER_012),
        paper_234=Accuracy.of(*PAPER_234),
        pose_n=len(pos),
        position_mm=_pct(pos),
        axis_deg=_pct(ang),
        plane_mm=_pct(plane),
        plane_all_mm=_pct(plane_all),
        confident_share=len(sure) / len(rows) if rows else float("nan"),
        accuracy_012_confident=acc012(sure),
        accuracy_012_unsure=acc012(unsure),
        failures=failures,
        failures_012=[r.grasp_id for r in rows if _class012(r.count) != _class012(r.truth_count)],
        frames_per_second=len(result.rows) / secs if secs > 0 else float("nan"),
    )


def _matrix(title: str, rows: list[str], cols: list[str], m: list[list[int]]) -> list[str]:
    width = max(6, *(len(c) for c in cols)) + 1
    head = f"  {title:<12}" + "".join(f"{c:>{width}}" for c in cols)
    out = [head]
    for name, row in zip(rows, m, strict=True):
        out.append(f"  {'truth ' + name:<12}" + "".join(f"{v:>{width}}" for v in row))
    return out


def _acc(a: Accuracy) -> str:
    return f"{100 * a.value:6.2f}% ({a.correct}/{a.n}, 95% CI {100 * a.ci[0]:.1f}-{100 * a.ci[1]:.1f}%)"


def _ids(ids: list[int], limit: int = 12) -> str:
    shown = ", ".join(str(i) for i in ids[:limit])
    return shown + (f", ... ({len(ids)} in all)" if len(ids) > limit else "")


def render_report(report: VisionReport) -> str:
    """The report as text (what ``grasplog vision SESSION`` prints)."""
    r = report
    lines = [
        f"vision system (Sec. VI-B) on session {r.session_id}: {r.grasps} grasps"
        + (f", {r.damaged} damaged file(s) left out" if r.damaged else ""),
        "",
        "count {0, 1, 2+} (rows: simulator, columns: vision)",
        *_matrix("", ["0", "1", "2+"], ["0", "1", "2+"], r.confusion_012),
        f"  accuracy   {_acc(r.accuracy_012)}",
        f"  paper      {_acc(r.paper_012)}",
        "",
        "within multiple markers {2, 3, 4+}",
        *_matrix("", ["2", "3", "4+"], ["0-1", "2", "3", "4+"], r.confusion_234),
        f"  accuracy   {_acc(r.accuracy_234)}",
        f"  paper      {_acc(r.paper_234)}",
        "",
        f"pose of single markers ({r.pose_n} grasps where simulator and vision both say 1)",
        f"  position error   median {r.position_mm[0]:.1f} mm, 95th pct {r.position_mm[1]:.1f} mm",
        f"  axis angle error median {r.axis_deg[0]:.1f} deg, 95th pct {r.axis_deg[1]:.1f} deg",
        f"  error of the palm-plane assumption alone (z = {1e3 * vision.PLANE_HEIGHT:.0f} mm): "
        f"single markers median {r.plane_mm[0]:.1f} mm, 95th pct {r.plane_mm[1]:.1f} mm; "
        f"all held markers median {r.plane_all_mm[0]:.1f} mm, 95th pct {r.plane_all_mm[1]:.1f} mm",
        "",
        f"confidence >= 0.5 on {100 * r.confident_share:.0f}% of grasps: {{0, 1, 2+}} accuracy "
        f"{_acc(r.accuracy_012_confident)}; below: {_acc(r.accuracy_012_unsure)}",
        f"pipeline speed: {r.frames_per_second:.1f} frames/s (one process)",
    ]
    if r.failures:
        lines += ["", "wrong class ({0, 1, 2+} or {2, 3, 4+}) by likely cause (grasp ids)"]
        for kind, ids in sorted(r.failures.items(), key=lambda kv: -len(kv[1])):
            lines.append(f"  {kind:<11} {len(ids):4d}: {_ids(ids)}")
        if r.failures_012:
            lines.append(f"  wrong {{0, 1, 2+}} class: {_ids(r.failures_012, 20)}")
    return "\n".join(lines)


# -- step images ------------------------------------------------------------------------------


LABEL_HEIGHT = 18  # pixels of the label strip above each montage tile
MARKER_LEGEND = (  # the step-4 drawing of analytics.vision.pipeline (RGB)
    ((255, 0, 255), "outline: marker from an edge"),
    ((255, 80, 0), "outline: end-on cluster"),
    ((255, 0, 0), "axis"),
    ((0, 255, 0), "chosen edge"),
)


def _label(width: int, text: str) -> np.ndarray:
    strip = np.zeros((LABEL_HEIGHT, width, 3), np.uint8)
    cv2.putText(
        strip, text, (3, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA
    )
    return strip


def _legend(width: int) -> np.ndarray:
    """A strip with the colours of the step-4 overlay and what each means."""
    strip = np.zeros((LABEL_HEIGHT, width, 3), np.uint8)
    x = 4
    for colour, text in MARKER_LEGEND:
        cv2.rectangle(strip, (x, 5), (x + 10, 13), colour, -1)
        cv2.putText(
            strip,
            text,
            (x + 14, 13),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.38,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
        x += 24 + 7 * len(text)
    return strip


def step_montage(
    frame: np.ndarray, calibration: np.ndarray, result: vision.VisionResult, title: str = ""
) -> np.ndarray:
    """A 2x3 RGB montage: input, calibration, then the four steps (Fig. 8).

    Each tile's label sits in a strip above it (so it never covers what the step drew,
    e.g. the step-4 "count N"), and a strip below names the overlay colours."""
    tiles = [("input " + title, frame), ("calibration", calibration)]
    notes = {"edges": " (cyan: Hough lines)"}
    tiles += [
        (f"{i + 1}. {k}{notes.get(k, '')}", result.steps[k]) for i, k in enumerate(vision.STEP_KEYS)
    ]
    out = [np.vstack([_label(img.shape[1], name), img]) for name, img in tiles]
    grid = np.vstack([np.hstack(out[:3]), np.hstack(out[3:])])
    return np.vstack([grid, _legend(grid.shape[1])])


def save_step_images(
    session_dir: Path, grasp_ids: Sequence[int], out_dir: Path | None = None
) -> list[tuple[Path, GraspVision]]:
    """Save the step montage of each grasp as PNG; returns (path, result) pairs."""
    session_dir = Path(session_dir)
    load_session(session_dir)
    out_dir = Path(out_dir) if out_dir is not None else vision_dir(session_dir) / STEPS_DIR
    saved = []
    for gid in grasp_ids:
        path = grasp_path(session_dir, gid)
        if not path.is_file():
            raise SessionError(f"{session_dir}: no grasp {gid} ({path.name} not found)")
        record, problem = read_usable(path, images=True)
        if record is None:
            raise RecordingError(f"{path}: {problem}; 'grasplog recover' salvages what is left")
        row, result = evaluate_record(record, keep_steps=True)
        frame, calibration = frames_of(record)
        title = f"grasp {gid}: vision {row.count}, simulator {row.truth_count}"
        img = step_montage(frame, calibration, result, title)
        png = out_dir / f"grasp_{gid:06d}_vision.png"
        out_dir.mkdir(parents=True, exist_ok=True)
        ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        if not ok:
            raise DataError(f"could not encode {png.name}")
        atomic_bytes(png, buf.tobytes())
        saved.append((png, row))
    return saved
