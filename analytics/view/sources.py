"""What ``grasplog view`` shows, gathered from recordings and derived results (no Rerun).

:func:`plan_view` finds a session's grasps and the derived results present
(``derived/replay/probabilities.parquet``, ``derived/replay/table.json``,
``derived/vision/grasps.parquet``, the post-grasp results ``derived/postgrasp/``, and the
vision pipeline ``analytics.vision.pipeline``);
:func:`read_views` reads the grasps in batches; the rest is the geometry that turns
recorded poses into drawable things (markers projected into the palm-camera frame, the
fingers at their encoder angles).  :mod:`analytics.view.log` logs all of it.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import polars as pl
from google.protobuf.message import DecodeError

from analytics.postgrasp.files import PostgraspResults, load_postgrasp
from analytics.vision.files import load_vision_table
from recorder.scene import HAND_XML, SCENE_XML
from replay.artifacts import load_probabilities, load_tau_table
from schemas import topics
from schemas.ground.errors import SessionError
from schemas.ground.geometry import quat_to_matrix
from schemas.recording.layout import grasp_files, grasp_id_of, load_session
from schemas.recording.reader import GraspRecord, marker_array, read_usable

BATCH = 32  # grasps read (and logged) together
STEP_KEYS = ("background", "colour", "edges", "markers")  # vision steps, Fig. 8 (b)-(e)
STEP_JPEG_QUALITY = 70  # JPEG quality of the vision step images
STEP_MAX_WIDTH = 640  # pixels; wider step images are downscaled
WORLD_RATE = 10.0  # Hz, hand pose in 3D (recorded at 100 Hz)
MARKER_RATE = 2.0  # Hz, marker poses in 3D (recorded at 10 Hz)
SLOT_MARGIN = 0.25  # seconds, at least this gap between grasps on session_time

VisionPipeline = Callable[..., object]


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


def session_slot(session: dict) -> float:
    """Seconds per grasp on ``session_time``: the recorded length, rounded up, plus a gap."""
    scene = session.get("scene", {})
    phases = ("t_descend", "t_close", "t_lift", "t_present", "t_still")
    length = sum(float(scene.get(k, 0.0)) for k in phases) or 3.5
    return float(math.ceil(length + SLOT_MARGIN))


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


def load_vision_pipeline() -> tuple[VisionPipeline | None, str]:
    """``analytics.vision.pipeline.run_pipeline`` if it can be imported, else None with the reason."""
    try:
        module = importlib.import_module("analytics.vision.pipeline")
        return module.run_pipeline, ""
    except Exception as e:  # the pipeline is optional: any failure just hides its panels
        return (
            None,
            f"vision steps not shown: analytics.vision.pipeline unusable ({type(e).__name__}: {e})",
        )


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


# --------------------------------------------------------------------------- geometry


def xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Quaternion(s) from (w, x, y, z), as recorded, to Rerun's (x, y, z, w)."""
    q = np.asarray(q_wxyz, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def project(points_world: np.ndarray, camera_k: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) of world points for a pinhole camera (optical convention)."""
    r = quat_to_matrix(camera_pose[3:])
    cam = (np.asarray(points_world, dtype=float) - camera_pose[:3]) @ r  # R^T (p - t)
    uvw = cam @ np.asarray(camera_k).T
    return uvw[:, :2] / uvw[:, 2:3]


def palm_to_world(points_palm: np.ndarray, palm_pose: np.ndarray) -> np.ndarray:
    """World coordinates (N, 3) of points given in the palm frame."""
    return np.asarray(points_palm, dtype=float) @ quat_to_matrix(palm_pose[3:]).T + palm_pose[:3]


@dataclass(frozen=True)
class MarkerShape:
    """A marker as a capsule: radius and half-length of its cylinder (metres)."""

    radius: float = 0.009
    half_length: float = 0.051


@functools.cache
def marker_shape() -> MarkerShape:
    """The marker capsule of the scene model (``recorder/assets/scene.xml``)."""
    try:
        geom = ET.parse(SCENE_XML).find(".//default[@class='marker']/geom")
        radius, half = (float(v) for v in geom.attrib["size"].split())
        return MarkerShape(radius, half)
    except (ET.ParseError, AttributeError, KeyError, ValueError):
        return MarkerShape()


@dataclass(frozen=True)
class HandShape:
    """The P2 hand's drawable geometry in the wrist (hand body) frame."""

    palm: tuple[float, float, float]  # radius, half-height, z of the centre
    wrist: tuple[float, float, float]
    finger_base: np.ndarray  # (4, 3) hinge positions
    finger_axis: np.ndarray  # (4, 3) hinge axes
    finger_radius: float
    finger_length: float


def hand_shape() -> HandShape:
    """Read the hand geometry from ``recorder/assets/p2_hand.xml`` with MuJoCo."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(HAND_XML))

    def cyl(name: str) -> tuple[float, float, float]:
        g = m.geom(name)
        return float(g.size[0]), float(g.size[1]), float(g.pos[2])

    fingers = [f"finger_{i}" for i in range(4)]
    g0 = m.geom(fingers[0])
    return HandShape(
        palm=cyl("palm"),
        wrist=cyl("wrist"),
        finger_base=np.array([m.body(f).pos for f in fingers]),
        finger_axis=np.array([m.joint(f).axis for f in fingers]),
        finger_radius=float(g0.size[0]),
        finger_length=2.0 * float(g0.size[1]),
    )


def _axis_angle_quaternions(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w) of rotations by ``angles`` about one ``axis``."""
    half = np.asarray(angles, dtype=float)[:, None] / 2.0
    return np.hstack([np.sin(half) * np.asarray(axis)[None, :], np.cos(half)])


def finger_capsules(shape: HandShape, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Finger capsules in the hand frame for finger angles (W, 4).

    Returns the tip positions (W, 4, 3), where each capsule starts, and the rotations
    (W, 4, 4) as (x, y, z, w): a finger hangs along -z from its hinge at angle 0 and turns
    about the hinge axis, so the capsule's +z runs from the tip back to the hinge.
    """
    angles = np.asarray(angles, dtype=float)
    tips = np.empty(angles.shape + (3,))
    quats = np.empty(angles.shape + (4,))
    for i, (base, axis) in enumerate(zip(shape.finger_base, shape.finger_axis, strict=True)):
        q = _axis_angle_quaternions(axis, angles[:, i])
        down = np.stack([quat_to_matrix(np.roll(qi, 1))[:, 2] for qi in q])  # R e_z
        tips[:, i] = base - shape.finger_length * down
        quats[:, i] = q
    return tips, quats


def marker_segments_palm(
    centres: np.ndarray, directions: np.ndarray, shape: MarkerShape
) -> np.ndarray:
    """(N, 2, 3) end points of marker axes in the palm frame."""
    half = shape.half_length + shape.radius
    return np.stack([centres - half * directions, centres + half * directions], axis=1)


NO_DATA_RGB = (128, 128, 128)  # cells without data (NaN) in colour-mapped images


def colormap(values: np.ndarray, vmin: float = 0.0, vmax: float | None = None) -> np.ndarray:
    """RGB uint8 image (viridis) of a 2-D array; ``vmax`` None scales to its maximum.

    NaN cells (no data) are grey, :data:`NO_DATA_RGB`."""
    raw = np.asarray(values, dtype=float)
    v = np.nan_to_num(raw)
    top = float(v.max()) if vmax is None else float(vmax)
    scaled = np.clip((v - vmin) / (top - vmin if top > vmin else 1.0), 0.0, 1.0)
    bgr = cv2.applyColorMap(np.round(255 * scaled).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    rgb = bgr[:, :, ::-1].copy()
    rgb[np.isnan(raw)] = NO_DATA_RGB
    return rgb


def grid_image(values: np.ndarray) -> np.ndarray:
    """A map ``values[i_column_axis, i_row_axis]`` as image rows, the row axis pointing up."""
    return np.flipud(np.asarray(values).T)


def grid_pixel(point: np.ndarray, lower: np.ndarray, upper: np.ndarray, shape) -> np.ndarray:
    """Pixel position ``(u, v)`` of a point of a :func:`grid_image` spanning lower..upper."""
    h = (np.asarray(upper, dtype=float) - lower) / np.asarray(shape)
    return np.array([(point[0] - lower[0]) / h[0], (upper[1] - point[1]) / h[1]])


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


def _pose7(tr) -> list[float]:
    return [tr.translation.x, tr.translation.y, tr.translation.z] + [
        tr.rotation.w,
        tr.rotation.x,
        tr.rotation.y,
        tr.rotation.z,
    ]


#: topics :func:`read_world` needs kept raw by the reader
WORLD_TOPICS = (topics.WRIST_POSE.name, topics.MARKER_POSES.name)


def read_world(record: GraspRecord) -> WorldTrace | None:
    """Wrist and marker poses of one grasp (``/tf/wrist``, ``/bin/markers``), or None.

    ``record`` was read with ``keep=WORLD_TOPICS``, so its file is read once."""
    wrist_t, wrist, mark_t, marks = [], [], [], []
    try:
        for t, data in record.raw.get(topics.WRIST_POSE.name, []):
            wrist_t.append(t)
            wrist.append(_pose7(topics.WRIST_POSE.message_type.FromString(data)))
        for t, data in record.raw.get(topics.MARKER_POSES.name, []):
            mark_t.append(t)
            marks.append(marker_array(data).tolist())
    except DecodeError:
        return None  # the 3D view is optional, the rest of the grasp is shown
    if not wrist_t or not mark_t:
        return None
    wt, mt = np.asarray(wrist_t), np.asarray(mark_t)
    wi, mi = _every(wt, WORLD_RATE), _every(mt, MARKER_RATE)
    return WorldTrace(wt[wi], np.asarray(wrist)[wi], mt[mi], np.asarray(marks)[mi])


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
            keep=WORLD_TOPICS if plan.world else (),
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


def truth_segments(view: GraspView, shape: MarkerShape) -> list[np.ndarray]:
    """Held markers (ground truth, palm frame) as pixel segments in the frame."""
    r = view.record
    if not r.held or r.palm_pose is None or r.camera_k is None or r.camera_pose is None:
        return []
    centres = np.array([h.position for h in r.held])
    axes = np.array([quat_to_matrix(h.quaternion)[:, 2] for h in r.held])
    seg = marker_segments_palm(centres, axes, shape).reshape(-1, 3)
    px = project(palm_to_world(seg, r.palm_pose), r.camera_k, r.camera_pose)
    return list(px.reshape(-1, 2, 2))


def vision_poses(row: dict) -> Iterator[tuple[float, float, float]]:
    """(x, y, axis angle) of each marker in a vision-results row (lists may be null)."""
    xs, ys, angles = (row.get(k) or [] for k in ("marker_x", "marker_y", "marker_axis_angle"))
    yield from zip(xs, ys, angles, strict=False)


def vision_segments(view: GraspView, row: dict | None, shape: MarkerShape) -> list[np.ndarray]:
    """Markers from the vision results (palm-plane poses) as pixel segments in the frame."""
    r = view.record
    if row is None or r.palm_pose is None or r.camera_k is None or r.camera_pose is None:
        return []
    poses = np.array(list(vision_poses(row)), dtype=float).reshape(-1, 3)
    if not len(poses):
        return []
    xs, ys, angles = poses.T
    centres = np.column_stack([xs, ys, np.full(len(xs), shape.radius)])
    dirs = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(len(xs))])
    seg = marker_segments_palm(centres, dirs, shape).reshape(-1, 3)
    px = project(palm_to_world(seg, r.palm_pose), r.camera_k, r.camera_pose)
    return list(px.reshape(-1, 2, 2))


def decode_rgb(jpeg: bytes) -> np.ndarray | None:
    """RGB uint8 array of JPEG (or PNG) bytes; None if they do not decode."""
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    return None if img is None else img[:, :, ::-1].copy()


def encode_step(image: np.ndarray, quality: int = STEP_JPEG_QUALITY) -> bytes:
    """A vision step image as JPEG bytes, downscaled to :data:`STEP_MAX_WIDTH` if wider."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.shape[1] > STEP_MAX_WIDTH:
        h = int(round(img.shape[0] * STEP_MAX_WIDTH / img.shape[1]))
        img = cv2.resize(img, (STEP_MAX_WIDTH, h), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding of a vision step failed")
    return buf.tobytes()


@dataclass
class VisionRun:
    """The pipeline's output for one grasp, reduced to what is logged."""

    count: int
    confidence: float
    markers: list[tuple[float, float, float]]  # x, y (palm, m), axis angle (rad)
    lines_px: list[np.ndarray]  # (2, 2) per marker
    steps: dict[str, bytes]  # step key -> JPEG


def run_vision(pipeline: VisionPipeline, record: GraspRecord, calib_rgb: np.ndarray) -> VisionRun:
    """Run the vision pipeline on one recorded frame and compress its step images."""
    frame = decode_rgb(record.image_jpeg or b"")
    if frame is None:
        raise ValueError("frame is not a decodable JPEG")
    result = pipeline(frame, calib_rgb, record.camera_k, record.camera_pose, record.palm_pose)
    markers = list(getattr(result, "markers", []) or [])
    steps = getattr(result, "steps", {}) or {}
    return VisionRun(
        count=int(result.count),
        confidence=float(getattr(result, "confidence", float("nan"))),
        markers=[
            (float(m.position[0]), float(m.position[1]), float(m.axis_angle)) for m in markers
        ],
        lines_px=[np.asarray(m.line_px, dtype=float).reshape(2, 2) for m in markers],
        steps={k: encode_step(steps[k]) for k in STEP_KEYS if k in steps},
    )


class VisionRunner:
    """The live vision pipeline across batches: calibration cache and failure count."""

    def __init__(self, pipeline: VisionPipeline | None):
        self.pipeline = pipeline
        self.failures: list[tuple[int, str]] = []
        self._calib: tuple[bytes, np.ndarray] | None = None

    def calibration(self, record: GraspRecord) -> np.ndarray | None:
        """The grasp's calibration image as RGB, decoded once per distinct image."""
        jpeg = record.calibration_jpeg or b""
        key = hashlib.sha1(jpeg).digest()
        if self._calib is None or self._calib[0] != key:
            rgb = decode_rgb(jpeg) if jpeg else None
            if rgb is None:
                return None
            self._calib = (key, rgb)
        return self._calib[1]

    def run(self, views: list[GraspView]) -> dict[int, VisionRun]:
        """Run the pipeline on a batch; failures are counted, not raised."""
        if self.pipeline is None:
            return {}
        runs = {}
        for v in views:
            if v.record.aborted_at is not None:
                continue  # an aborted live attempt never reached the camera
            try:
                calib = self.calibration(v.record)
                if calib is None:
                    raise ValueError("no decodable calibration image")
                runs[v.grasp_id] = run_vision(self.pipeline, v.record, calib)
            except Exception as e:  # a pipeline bug must not stop the viewer
                self.failures.append((v.grasp_id, f"{type(e).__name__}: {e}"))
        return runs


def finger_angles(view: GraspView) -> np.ndarray:
    """(W, 4) finger encoder angles at the decimated wrist-pose times."""
    r = view.record
    cols = [r.channels.index(f"finger_{i}") for i in range(4)]
    return np.stack(
        [np.interp(view.world.wrist_t, r.encoder_t, r.encoder_position[:, c]) for c in cols],
        axis=1,
    )
