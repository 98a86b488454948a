"""Read grasp recordings back as arrays: the facade the replay and analytics code uses.

:func:`read_grasp` turns one MCAP file into a :class:`GraspRecord` (signature on the
common time grid, outcome, held-marker poses, camera data); :func:`read_session` stacks
a session's grasps into a :class:`SessionData` with a (K, S, C) signature array.

Damaged files never crash a read: a truncated file yields whatever it holds completely
(``complete=False`` with the reason), and :func:`read_session` lists such files apart
from the usable grasps.  Files of an unknown schema version are refused with
:class:`~grasplog.schemas.ground.errors.SchemaVersionError`.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from grasplog.schemas import topics
from grasplog.schemas.grasplog_pb2 import GraspOutcome
from grasplog.schemas.ground.errors import RecordingError, SchemaVersionError, SessionError
from grasplog.schemas.ground.geometry import compose
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.damage import READ_ERRORS, describe, stream_records
from grasplog.schemas.recording.decisions import LiveDecision, LiveTaskDecision
from grasplog.schemas.recording.layout import (
    grasp_files,
    grasp_id_of,
    load_session,
)
from grasplog.schemas.recording.records import Skipped
from grasplog.schemas.timebase import origin_of


@dataclass
class HeldPose:
    """Ground-truth pose of a held marker in the palm frame (see ``GraspOutcome``)."""

    position: np.ndarray  # (3,) metres
    quaternion: np.ndarray  # (4,) w x y z
    r: float
    theta: float
    axis_angle: float
    tilt: float


@dataclass
class GraspRecord:
    """One grasp read back from its MCAP file."""

    path: Path
    grasp_id: int
    metadata: dict
    t: np.ndarray  # (S,) seconds, the common signature time grid over [0, T]
    signature: np.ndarray  # (S, C) encoder positions on that grid, radians
    channels: list[str]
    encoder_t: np.ndarray  # (S_raw,) seconds, raw encoder sample times (whole grasp)
    encoder_position: np.ndarray  # (S_raw, C)
    encoder_effort: np.ndarray  # (S_raw, C)
    n_markers: int | None  # None when the outcome is missing (truncated file)
    held: list[HeldPose] = field(default_factory=list)
    image_jpeg: bytes | None = None
    calibration_jpeg: bytes | None = None
    camera_k: np.ndarray | None = None  # (3, 3)
    camera_pose: np.ndarray | None = None  # (7,) world, optical convention
    palm_pose: np.ndarray | None = None  # (7,) palm frame in world when the image was taken
    palm_in_wrist: np.ndarray | None = None  # (7,) the palm frame in the wrist frame (/tf/static)
    image_time: float | None = None  # seconds
    complete: bool = True
    problem: str = ""
    #: live attempts (``grasplog run``): rule (1)'s decisions (t, i, n, p_i, pi_i, abort)
    decisions: list[LiveDecision] = field(default_factory=list)
    aborted_at: float | None = None  # seconds: a live attempt aborted at this t_i < T
    #: (n_markers, 7) world poses (x y z qw qx qy qz) in the last ``/bin/markers`` message
    final_marker_poses: np.ndarray | None = None
    #: live attempts with a post-grasp task (``grasplog run --task``): its decision
    task: LiveTaskDecision | None = None
    #: the last two ``/bin/markers`` messages as (t seconds, bytes)
    marker_snapshots: list[tuple[float, bytes]] = field(default_factory=list)
    #: (topic, schema name, message count) of an intact file, in channel order
    topic_counts: list[tuple[str, str, int]] = field(default_factory=list)
    #: raw messages of the topics asked for with ``keep``: topic -> [(t seconds, bytes)]
    raw: dict[str, list[tuple[float, bytes]]] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.n_markers == 1 and self.aborted_at is None

    @property
    def seed(self) -> int:
        return int(self.metadata["seed"])

    @property
    def grasp_duration(self) -> float:
        return float(self.metadata["grasp_duration"])

    @property
    def scene_version(self) -> int:
        """The recording's scene version (absent in files of version 1)."""
        return int(self.metadata.get("scene_version", 1))


def _pose7(transform) -> np.ndarray:
    tr, q = transform.translation, transform.rotation
    return np.array([tr.x, tr.y, tr.z, q.w, q.x, q.y, q.z])


def signature_grid(grasp_duration: float, encoder_rate: float) -> np.ndarray:
    """The common time grid of signatures: one sample per encoder period over (0, T]."""
    n = int(round(grasp_duration * encoder_rate))
    return np.arange(1, n + 1) / encoder_rate


def _on_grid(grid: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (S_raw, C) sampled at ``t`` resampled onto ``grid``: the samples themselves
    when they were taken on the grid (every grasplog recording), else linear interpolation."""
    m = len(grid)
    if len(t) >= m and np.allclose(t[:m], grid, rtol=0.0, atol=1e-9):
        return values[:m].copy()
    return np.stack([np.interp(grid, t, values[:, c]) for c in range(values.shape[1])], axis=1)


def joint_states(
    raw: list[bytes], names: list[str]
) -> tuple[np.ndarray, np.ndarray, Exception | None]:
    """Positions and efforts, ``(N, len(names))``, of ``N`` serialized ``foxglove.JointStates``
    messages that each list the joints ``names`` in that order; and the error of the first
    message that does not decode (None: all did), the arrays holding the messages before it.

    Concatenated protobuf messages parse as one message whose repeated fields are
    concatenated (protobuf encoding guide, "Concatenated messages"), so a grasp's encoder
    messages are decoded in one call; one by one only if that fails or a message lists
    other joints.
    """
    c = len(names)
    if raw:
        try:
            joints = topics.ENCODERS.message_type.FromString(b"".join(raw)).joints
        except READ_ERRORS:
            joints = None
        if joints is not None and [j.name for j in joints] == list(names) * len(raw):
            return (
                np.fromiter((j.position for j in joints), float, len(joints)).reshape(-1, c),
                np.fromiter((j.effort for j in joints), float, len(joints)).reshape(-1, c),
                None,
            )
    position: list[list[float]] = []
    effort: list[list[float]] = []
    for data in raw:
        try:
            msg = topics.ENCODERS.message_type.FromString(data)
        except READ_ERRORS as e:
            return _rows(position, c), _rows(effort, c), e
        position.append([j.position for j in msg.joints])
        effort.append([j.effort for j in msg.joints])
    return _rows(position, c), _rows(effort, c), None


def _rows(values: list[list[float]], c: int) -> np.ndarray:
    return np.asarray(values, dtype=float).reshape(-1, c)


def read_grasp(path: Path, images: bool = True, keep: tuple[str, ...] = ()) -> GraspRecord:
    """Read one grasp file: the one place that decides whether a grasp file is usable.

    A file damaged part-way (truncated, a corrupt chunk, a checksum mismatch) yields what
    precedes the damage with ``complete=False`` and ``problem`` saying what is wrong;
    a file that yields nothing usable raises :class:`RecordingError`.  No exception of
    the MCAP library or its codecs escapes (:data:`grasplog.schemas.recording.damage.READ_ERRORS`).

    Parameters
    ----------
    path : path of a ``grasp_*.mcap`` file.
    images : keep the JPEG bytes of the palm-camera frames (skip to save memory).
    keep : topics whose raw messages are kept as ``(t seconds, bytes)`` in ``record.raw``.

    Raises
    ------
    RecordingError
        The file is missing, not MCAP, damaged before its metadata, or not a grasplog
        recording.
    SchemaVersionError
        The file's schema version is unknown to this grasplog.
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    try:
        return _read_grasp(path, images, keep)
    except (SchemaVersionError, RecordingError):
        raise
    except READ_ERRORS as e:  # metadata or a message that decodes to nonsense
        raise RecordingError(f"{path}: {describe(e)}") from e


@dataclass
class _Found:
    """What one pass over a grasp file gathers; the topic handlers below fill it in."""

    outcome: GraspOutcome | None = None
    image: bytes | None = None
    image_time: float | None = None
    calibration: bytes | None = None
    camera_k: np.ndarray | None = None
    camera_pose: np.ndarray | None = None
    palm_in_wrist: np.ndarray | None = None
    decisions: list[LiveDecision] = field(default_factory=list)
    task: LiveTaskDecision | None = None
    marker_snapshots: list[tuple[float, bytes]] = field(default_factory=list)


def _on_outcome(found: _Found, t: float, msg) -> None:
    found.outcome = msg


def _on_abort(found: _Found, t: float, msg) -> None:
    found.decisions.append(
        LiveDecision(t, msg.abort_point, msg.n_abort_points, msg.probability, msg.cutoff, msg.abort)
    )


def _on_task_decision(found: _Found, t: float, msg) -> None:
    found.task = LiveTaskDecision(
        task=msg.task,
        action=tuple(msg.action),
        probability=msg.probability,
        threshold=msg.threshold,
        execute=msg.execute,
        success=msg.success,
        trial_seed=int(msg.trial_seed),
        duration=msg.duration,
    )


def _on_palm_image(found: _Found, t: float, msg) -> None:
    found.image, found.image_time = bytes(msg.data), t


def _on_calibration_image(found: _Found, t: float, msg) -> None:
    found.calibration = bytes(msg.data)


def _on_camera_info(found: _Found, t: float, msg) -> None:
    found.camera_k = np.array(msg.K, dtype=float).reshape(3, 3)


def _on_static_transform(found: _Found, t: float, msg) -> None:
    if msg.child_frame_id == topics.CAMERA_FRAME:
        found.camera_pose = _pose7(msg)
    elif msg.child_frame_id == topics.PALM_FRAME:
        found.palm_in_wrist = _pose7(msg)


def _on_marker_poses(found: _Found, t: float, data: bytes) -> None:
    """Only the last two messages are kept, undecoded (:func:`marker_array` decodes)."""
    found.marker_snapshots = [*found.marker_snapshots[-1:], (t, data)]


#: topic -> (message type to decode it with, or None for the raw bytes; its handler)
_HANDLERS = {
    topics.OUTCOME.name: (topics.OUTCOME.message_type, _on_outcome),
    topics.CAMERA_INFO.name: (topics.CAMERA_INFO.message_type, _on_camera_info),
    topics.STATIC_TRANSFORMS.name: (topics.STATIC_TRANSFORMS.message_type, _on_static_transform),
    topics.ABORT.name: (topics.ABORT.message_type, _on_abort),
    topics.TASK_DECISION.name: (topics.TASK_DECISION.message_type, _on_task_decision),
    topics.MARKER_POSES.name: (None, _on_marker_poses),
}
_IMAGE_HANDLERS = {  # only with images=True
    topics.PALM_IMAGE.name: (topics.PALM_IMAGE.message_type, _on_palm_image),
    topics.CALIBRATION_IMAGE.name: (topics.CALIBRATION_IMAGE.message_type, _on_calibration_image),
}


@dataclass
class _Scan:
    """One pass over a grasp file: its metadata, what the handlers found, the gathered
    encoder messages, the raw messages kept, and the damage met (``problem``)."""

    meta: dict | None
    origin: int  # ns: the recorded start, times are sim time after it
    found: _Found
    skipped: Skipped
    raw: dict[str, list[tuple[float, bytes]]]
    counts: dict | None  # per-topic counts of an intact data section, else None
    problem: str


def _scan(path: Path, images: bool, keep: tuple[str, ...]) -> _Scan:
    handlers = {**_HANDLERS, **(_IMAGE_HANDLERS if images else {})}
    # not yielded one by one: the encoder messages are gathered (decoded together by
    # joint_states), the wrist pose is only needed last (the palm pose)
    encoders = topics.ENCODERS.name
    skipped = Skipped(gather=frozenset({encoders}))
    wanted = {*handlers, *keep} - {encoders}
    scan = _Scan(None, 0, _Found(), skipped, {name: [] for name in keep}, None, "")
    with open(path, "rb") as f:
        try:
            for meta_record, topic, record in stream_records(f, path, wanted, skipped):
                if meta_record is not None:
                    scan.meta, scan.origin = meta_record, origin_of(meta_record)
                    continue
                if topic is None:
                    scan.counts = record  # the data section ended intact
                    continue
                t = (record.log_time - scan.origin) * 1e-9
                if topic in scan.raw:
                    scan.raw[topic].append((t, record.data))
                if topic in handlers:
                    msg_type, handle = handlers[topic]
                    data = record.data
                    handle(scan.found, t, data if msg_type is None else msg_type.FromString(data))
            if scan.counts is None:
                scan.problem = "damaged: the data section has no end record (truncated)"
        except SchemaVersionError:
            raise
        except READ_ERRORS as e:
            scan.problem = describe(e, f.tell())
    return scan


def _signature(grid, enc_t: np.ndarray, enc_pos: np.ndarray, aborted_at, c: int):
    """The signature on ``grid`` and whether the encoder stream covers it: an aborted
    attempt's ends at the abort (NaN after it) by design; a stream that stops early
    gives NaN and False."""
    if aborted_at is not None and len(enc_t) >= 2:
        signature = np.full((len(grid), c), np.nan)
        upto = grid <= aborted_at + 1e-9
        signature[upto] = _on_grid(grid[upto], enc_t, enc_pos)
        return signature, True
    if len(enc_t) >= 2 and enc_t[-1] >= grid[-1] - 1e-9:
        return _on_grid(grid, enc_t, enc_pos), True
    return np.full((len(grid), c), np.nan), False


def _held(outcome: GraspOutcome | None) -> list[HeldPose]:
    if outcome is None:
        return []
    return [
        HeldPose(
            position=np.array([m.x, m.y, m.z]),
            quaternion=np.array([m.qw, m.qx, m.qy, m.qz]),
            r=m.r,
            theta=m.theta,
            axis_angle=m.axis_angle,
            tilt=m.tilt,
        )
        for m in outcome.markers
    ]


def _read_grasp(path: Path, images: bool, keep: tuple[str, ...]) -> GraspRecord:
    scan = _scan(path, images, keep)
    meta, found, raw, problem = scan.meta, scan.found, scan.raw, scan.problem
    if meta is None:
        raise RecordingError(
            f"{path}: not a readable grasplog recording"
            + (f" ({problem})" if problem else " (no grasplog metadata)")
        )
    channel_names, duration, rate = check_metadata(path, meta)
    encoders = topics.ENCODERS.name
    gathered = scan.skipped.all(encoders)
    enc_t = [(log_time - scan.origin) * 1e-9 for log_time, _ in gathered]
    if encoders in raw:
        raw[encoders] = [(t, data) for t, (_, data) in zip(enc_t, gathered, strict=True)]
    enc_pos, enc_eff, bad = joint_states([data for _, data in gathered], channel_names)
    if bad is not None:  # an encoder message that does not decode: the signature ends there
        del enc_t[len(enc_pos) :]
        problem = problem or describe(bad)
    wrist = topics.WRIST_POSE.name  # skipped, unless the caller keeps its messages
    last_wrist = (
        raw[wrist][-1][1] if raw.get(wrist) else getattr(scan.skipped.last(wrist), "data", None)
    )
    palm_pose = None
    if last_wrist is not None and found.palm_in_wrist is not None and found.outcome is not None:
        wrist_pose = _pose7(topics.WRIST_POSE.message_type.FromString(last_wrist))
        palm_pose = compose(wrist_pose, found.palm_in_wrist)
    complete = not problem and found.outcome is not None
    if not problem and found.outcome is None:
        problem = "no outcome message (grasp did not finish)"
    enc_t_arr = np.asarray(enc_t)
    grid = signature_grid(duration, rate)
    aborted_at = next((d.t for d in found.decisions if d.abort and d.t < grid[-1] - 1e-9), None)
    signature, covered = _signature(grid, enc_t_arr, enc_pos, aborted_at, len(channel_names))
    if not covered:
        complete = False
        problem = problem or "encoder stream ends before the end of the grasp"
    snapshots = found.marker_snapshots
    return GraspRecord(
        path=path,
        grasp_id=int(meta["grasp_id"]),
        metadata=meta,
        t=grid,
        signature=signature,
        channels=channel_names,
        encoder_t=enc_t_arr,
        encoder_position=enc_pos,
        encoder_effort=enc_eff,
        n_markers=None if found.outcome is None else int(found.outcome.n_markers),
        held=_held(found.outcome),
        image_jpeg=found.image,
        calibration_jpeg=found.calibration,
        camera_k=found.camera_k,
        camera_pose=found.camera_pose,
        palm_pose=palm_pose,
        image_time=found.image_time,
        complete=complete,
        problem=problem,
        decisions=found.decisions,
        aborted_at=aborted_at,
        palm_in_wrist=found.palm_in_wrist,
        final_marker_poses=marker_array(snapshots[-1][1]) if snapshots else None,
        task=found.task,
        marker_snapshots=snapshots,
        topic_counts=[]
        if scan.counts is None
        else [(t, s, n) for t, (s, n) in scan.counts.items()],
        raw=raw,
    )


def marker_array(data: bytes) -> np.ndarray:
    """(n_markers, 7) world poses (x y z qw qx qy qz) of one ``/bin/markers`` message."""
    poses = topics.MARKER_POSES.message_type.FromString(data).poses
    return np.array(
        [
            [p.position.x, p.position.y, p.position.z]
            + [p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z]
            for p in poses
        ]
    ).reshape(-1, 7)


#: the topics :func:`wrist_poses` and :func:`marker_poses` decode: read them with
#: ``read_grasp(path, keep=POSE_TOPICS)``
POSE_TOPICS = (topics.WRIST_POSE.name, topics.MARKER_POSES.name)


def wrist_poses(record: GraspRecord) -> tuple[np.ndarray, np.ndarray]:
    """``(t, poses)``: the wrist's world poses, (N,) seconds and (N, 7) x y z qw qx qy qz.

    From the ``/tf/wrist`` messages kept in ``record.raw`` (read with
    ``keep=POSE_TOPICS``); empty arrays if none were kept.

    Raises
    ------
    RecordingError
        A message does not decode.
    """
    messages = record.raw.get(topics.WRIST_POSE.name, [])
    try:
        poses = [_pose7(topics.WRIST_POSE.message_type.FromString(data)) for _, data in messages]
    except READ_ERRORS as e:
        raise RecordingError(f"{record.path}: {topics.WRIST_POSE.name}: {describe(e)}") from e
    t = np.array([t for t, _ in messages], dtype=float)
    return t, np.asarray(poses, dtype=float).reshape(-1, 7)


def marker_poses(record: GraspRecord) -> tuple[np.ndarray, np.ndarray]:
    """``(t, poses)``: every marker's world poses, (N,) seconds and (N, K, 7).

    From the ``/bin/markers`` messages kept in ``record.raw`` (read with
    ``keep=POSE_TOPICS``), one row per message of :func:`marker_array`; empty arrays if
    none were kept.

    Raises
    ------
    RecordingError
        A message does not decode, or the messages hold different numbers of markers.
    """
    messages = record.raw.get(topics.MARKER_POSES.name, [])
    try:
        poses = [marker_array(data) for _, data in messages]
    except READ_ERRORS as e:
        raise RecordingError(f"{record.path}: {topics.MARKER_POSES.name}: {describe(e)}") from e
    if len({len(p) for p in poses}) > 1:
        raise RecordingError(f"{record.path}: {topics.MARKER_POSES.name}: marker count varies")
    if not poses:
        return np.zeros(0), np.zeros((0, 0, 7))
    return np.array([t for t, _ in messages], dtype=float), np.stack(poses)


def check_metadata(path: Path, meta: dict) -> tuple[list[str], float, float]:
    """Refuse metadata that cannot describe a grasp (a damaged or foreign file).

    Returns what it parsed: ``(signature channels, grasp duration s, encoder rate Hz)``.
    """
    try:
        channels = json.loads(meta["signature_channels"])
        duration, rate = float(meta["grasp_duration"]), float(meta["encoder_rate"])
        int(meta["grasp_id"])
    except (KeyError, ValueError, TypeError) as e:
        raise RecordingError(f"{path}: damaged metadata ({type(e).__name__}: {e})") from e
    if not (
        isinstance(channels, list)
        and channels
        and 0 < duration < 1e3
        and 0 < rate < 1e5
        and duration * rate < 1e6
    ):
        raise RecordingError(
            f"{path}: damaged metadata (grasp_duration {duration}, encoder_rate {rate}, "
            f"{channels!r:.40} channels)"
        )
    name_id = grasp_id_of(path)
    if name_id is not None and name_id != int(meta["grasp_id"]):
        raise RecordingError(
            f"{path}: damaged metadata (grasp_id {meta['grasp_id']} in a file named for "
            f"grasp {name_id})"
        )
    return channels, duration, rate


def read_usable(
    path: Path, images: bool = True, keep: tuple[str, ...] = (), session_id: str | None = None
) -> tuple[GraspRecord | None, str]:
    """``(record, "")`` for a complete grasp file, ``(None, why)`` for a damaged one.

    Every command that uses grasps reads them through this (or :func:`read_session`).
    With ``session_id``, a file of another session (copied in) counts as damaged too.

    Unknown schema versions still raise :class:`SchemaVersionError`: they are not damage
    but a grasplog that is too old or too new, and every file of the session is affected.
    """
    try:
        rec = read_grasp(path, images=images, keep=keep)
    except SchemaVersionError:
        raise
    except RecordingError as e:
        return None, str(e).removeprefix(f"{path}: ")
    if not rec.complete:
        return None, rec.problem
    if session_id is not None and rec.metadata.get("session_id") != session_id:
        return None, (
            f"belongs to session {rec.metadata.get('session_id')}, not to this one "
            f"({session_id}); copied from another session?"
        )
    return rec, ""


@dataclass
class SessionData:
    """The usable grasps of one or more sessions, stacked as arrays."""

    grasp_ids: np.ndarray  # (K,) int
    session_ids: np.ndarray  # (K,) str
    t: np.ndarray  # (S,) seconds
    signature: np.ndarray  # (K, S, C) radians
    channels: list[str]
    n_markers: np.ndarray  # (K,) int
    grasp_duration: float  # T, seconds
    records: list[GraspRecord]
    damaged: list[tuple[Path, str]]  # files that could not be used, with the reason
    scene_version: int = 1
    #: live attempts aborted before T (``grasplog run``): their signature stops at the
    #: abort, so they are not in the arrays (no model can be fitted on what never happened)
    aborted: list[GraspRecord] = field(default_factory=list)

    @property
    def rate(self) -> float:
        """Samples per second of the signature grid (the encoder rate)."""
        return float(self.records[0].metadata["encoder_rate"])

    @property
    def success(self) -> np.ndarray:
        """(K,) bool: singulation, exactly one marker held."""
        return self.n_markers == 1

    def __len__(self) -> int:
        return len(self.grasp_ids)


#: files per worker task when a session is read in parallel, and the seconds one file
#: takes to read here (so a pool of two pays from about 400 files: Backend.for_items)
READ_CHUNK = 50
READ_SECONDS = 0.01


def _read_task(_, item: tuple[Path, bool, str | None]) -> tuple[GraspRecord | None, str]:
    path, images, session_id = item
    return read_usable(path, images=images, session_id=session_id)


def _read_files(items: list, workers: int) -> Iterator[tuple[GraspRecord | None, str]]:
    """:func:`read_usable` of each ``(path, images, session_id)``, in order; on a pool of
    ``workers`` processes when there are enough files to pay for starting them."""
    from grasplog.schemas.ground.pool import Backend, WorkerJob

    backend = Backend.for_items(len(items), workers, READ_SECONDS)
    chunk = READ_CHUNK if backend.workers > 1 else 1
    return backend.run(WorkerJob(task=_read_task), items, chunk=chunk, ordered=True)


def read_session(
    session_dirs: Path | list[Path],
    images: bool = False,
    progress: Progress | None = None,
    workers: int = 1,
) -> SessionData:
    """Read every grasp of one or more sessions; ``progress(done, total)`` after each file.

    Damaged or incomplete files are left out of the arrays and listed in
    ``SessionData.damaged``.  Sessions must share the signature layout (T, rate, channels).
    With ``workers`` > 1 (0: one per core), a large session is read by that many worker
    processes (:mod:`grasplog.schemas.ground.pool`); the result is the same.

    Raises
    ------
    SessionError
        A directory is not a session, or sessions have different signature layouts, or
        no usable grasp was found.
    """
    dirs = [Path(session_dirs)] if isinstance(session_dirs, (str, Path)) else list(session_dirs)
    records: list[GraspRecord] = []
    damaged: list[tuple[Path, str]] = []
    aborted: list[GraspRecord] = []
    files = []
    owner: dict[Path, str] = {}
    seen: dict[str, Path] = {}
    for d in dirs:
        session_id = load_session(d).get("session_id")  # clear error if not a session
        if session_id in seen:
            same = seen[session_id].resolve() == d.resolve()
            what = (
                f"{d} is given twice"
                if same
                else f"{seen[session_id]} and {d} hold the same session (id {session_id}, a copy?)"
            )
            raise SessionError(what + "; its grasps would count twice: name each session once")
        seen[session_id] = d
        found = grasp_files(d)
        files += found
        owner.update({p: session_id for p in found})
    items = [(path, images, owner[path]) for path in files]
    for i, (path, (rec, problem)) in enumerate(
        zip(files, _read_files(items, workers), strict=True)
    ):
        if rec is None:
            damaged.append((path, problem))
        elif rec.aborted_at is not None:
            aborted.append(rec)
        else:
            records.append(rec)
        report(progress, i + 1, len(files))
    if not records:
        where = ", ".join(str(d) for d in dirs)
        raise SessionError(
            f"{where}: no usable grasp recordings"
            + (f" ({len(damaged)} damaged)" if damaged else "")
            + f"; record some with 'grasplog record --out {dirs[0]}'"
        )
    layout = {(r.scene_version, r.grasp_duration, len(r.t), tuple(r.channels)) for r in records}
    if len(layout) > 1:
        raise SessionError(
            "sessions have different signature layouts (scene version, grasp duration, "
            f"encoder rate or channels): {sorted(layout)}; replay them separately"
        )
    first = records[0]
    return SessionData(
        grasp_ids=np.array([r.grasp_id for r in records]),
        session_ids=np.array([r.metadata["session_id"] for r in records]),
        t=first.t,
        signature=np.stack([r.signature for r in records]),
        channels=first.channels,
        n_markers=np.array([r.n_markers for r in records]),
        grasp_duration=first.grasp_duration,
        records=records,
        damaged=damaged,
        scene_version=first.scene_version,
        aborted=aborted,
    )


__all__ = [
    "GraspRecord",
    "HeldPose",
    "SessionData",
    "POSE_TOPICS",
    "marker_array",
    "marker_poses",
    "read_grasp",
    "read_usable",
    "read_session",
    "signature_grid",
    "wrist_poses",
]
