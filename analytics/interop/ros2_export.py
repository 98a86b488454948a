"""``grasplog export --format ros2``: sessions as one ROS 2 bag (MCAP storage), with rosbags.

Standard message types where ROS has them, so the bag plays in ``ros2 bag play``, in
Foxglove with ROS 2 schemas and in any rosbag2 reader:

``/joint_states``                 ``sensor_msgs/msg/JointState``: the encoder samples as
                                  recorded (names ``motor``, ``finger_0`` ..; position rad,
                                  effort N m; velocity left empty, a grasp file keeps none)
``/camera/palm/image/compressed`` ``sensor_msgs/msg/CompressedImage``: the palm-camera frame
``/camera/palm/camera_info``      ``sensor_msgs/msg/CameraInfo``: its intrinsics, per grasp
``/grasp/phase``                  ``grasplog_msgs/msg/GraspPhase``: phase changes (``descend``
                                  starts a grasp, ``done`` ends it)
``/grasp/outcome``                ``grasplog_msgs/msg/GraspOutcome``: objects held, success

grasplog's two messages are registered custom definitions (:data:`CUSTOM_MSGS`); the bag
carries their text, so readers decode them without grasplog.  Every grasp keeps its time
origin (a session's recorded start plus 10 s per grasp id; an imported grasp's source
time).  A map file for re-import (``grasplog-map.toml``) is written into the bag folder.
The bag is written under a temporary name and moved into place once closed.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from grasplog.schemas import topics
from grasplog.schemas.grasplog_pb2 import Phase
from grasplog.schemas.ground.errors import ConfigError, DataError, SessionError
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.layout import grasp_files, load_session
from grasplog.schemas.recording.reader import read_usable
from grasplog.schemas.timebase import origin_of

JOINT_TOPIC = "/joint_states"
IMAGE_TOPIC = "/camera/palm/image/compressed"
INFO_TOPIC = "/camera/palm/camera_info"
PHASE_TOPIC = "/grasp/phase"
OUTCOME_TOPIC = "/grasp/outcome"
MAP_FILE = "grasplog-map.toml"

#: grasplog's own ROS 2 messages (``.msg`` text, registered in the bag's type store)
CUSTOM_MSGS = {
    "grasplog_msgs/msg/GraspPhase": (
        "builtin_interfaces/Time stamp\nuint32 grasp_id\nuint8 phase\nstring name\n"
    ),
    "grasplog_msgs/msg/GraspOutcome": (
        "builtin_interfaces/Time stamp\nuint32 grasp_id\nint32 n_markers\nbool success\n"
    ),
}
_NS = 1_000_000_000
_PHASE_NAME = {v: n.removeprefix("PHASE_").lower() for n, v in Phase.items()}


@dataclass
class Ros2ExportSummary:
    bag: Path
    grasps: int
    messages: int
    skipped: list[tuple[str, str]]

    @property
    def what(self) -> str:
        return f"a ROS 2 bag ({self.messages} messages, MCAP storage; {MAP_FILE} inside)"


def typestore():
    """The Humble type store with grasplog's messages registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in CUSTOM_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


class _Messages:
    """Builders of the bag's messages from a type store."""

    def __init__(self, store) -> None:
        self.store = store
        self.types = store.types

    def time(self, ns: int):
        return self.types["builtin_interfaces/msg/Time"](sec=ns // _NS, nanosec=ns % _NS)

    def header(self, ns: int, frame: str):
        return self.types["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=frame)

    def joint_state(self, ns, names, position, effort):
        return self.types["sensor_msgs/msg/JointState"](
            header=self.header(ns, topics.PALM_FRAME),
            name=list(names),
            position=np.asarray(position, dtype=np.float64),
            velocity=np.zeros(0, dtype=np.float64),
            effort=np.asarray(effort, dtype=np.float64),
        )

    def image(self, ns, jpeg: bytes):
        return self.types["sensor_msgs/msg/CompressedImage"](
            header=self.header(ns, topics.CAMERA_FRAME),
            format="jpeg",
            data=np.frombuffer(jpeg, dtype=np.uint8),
        )

    def camera_info(self, ns, K, width: int, height: int):
        P = np.hstack([K, np.zeros((3, 1))])
        roi = self.types["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return self.types["sensor_msgs/msg/CameraInfo"](
            header=self.header(ns, topics.CAMERA_FRAME),
            height=int(height),
            width=int(width),
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=np.asarray(K, dtype=np.float64).ravel(),
            r=np.eye(3).ravel(),
            p=P.ravel(),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )

    def phase(self, ns, grasp_id, phase: int):
        return self.types["grasplog_msgs/msg/GraspPhase"](
            stamp=self.time(ns), grasp_id=grasp_id, phase=phase, name=_PHASE_NAME[phase]
        )

    def outcome(self, ns, grasp_id, n_markers: int):
        return self.types["grasplog_msgs/msg/GraspOutcome"](
            stamp=self.time(ns), grasp_id=grasp_id, n_markers=n_markers, success=n_markers == 1
        )


def _image_size(jpeg: bytes) -> tuple[int, int]:
    import cv2

    img = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    return (0, 0) if img is None else (int(img.shape[1]), int(img.shape[0]))


def _grasp_messages(record, build: _Messages, origin: int, grasp_id: int):
    """(ns, topic, message) of one grasp record."""
    out = []
    ns = lambda t: origin + int(round(t * _NS))  # noqa: E731
    for t, pos, eff in zip(
        record.encoder_t, record.encoder_position, record.encoder_effort, strict=True
    ):
        out.append((ns(t), JOINT_TOPIC, build.joint_state(ns(t), record.channels, pos, eff)))
    phases = [
        (t, topics.PHASE.message_type.FromString(d).phase)
        for t, d in record.raw.get(topics.PHASE.name, [])
    ]
    outcome_t = [t for t, _ in record.raw.get(topics.OUTCOME.name, [])]
    end = outcome_t[-1] if outcome_t else float(record.encoder_t[-1])
    if not any(p == Phase.PHASE_DESCEND for _, p in phases):
        phases.insert(0, (0.0, Phase.PHASE_DESCEND))
    if not any(p == Phase.PHASE_DONE for _, p in phases):
        phases.append((max(end, record.grasp_duration), Phase.PHASE_DONE))
    for t, p in phases:
        out.append((ns(t), PHASE_TOPIC, build.phase(ns(t), grasp_id, p)))
    if record.camera_k is not None and record.image_jpeg is not None:
        w, h = _image_size(record.image_jpeg)
        out.append((origin, INFO_TOPIC, build.camera_info(origin, record.camera_k, w, h)))
    if record.image_jpeg is not None:
        t = ns(record.image_time if record.image_time is not None else end)
        out.append((t, IMAGE_TOPIC, build.image(t, record.image_jpeg)))
    out.append((ns(end), OUTCOME_TOPIC, build.outcome(ns(end), grasp_id, record.n_markers)))
    return out


def map_text(duration: float, rate: float, channels: Sequence[str]) -> str:
    """The map that imports a bag of this exporter back (``grasplog import ros2 --map``)."""
    fingers = ", ".join(f'"{c}"' for c in channels[1:])
    return (
        "# written by grasplog export --format ros2: import the bag back with\n"
        "# grasplog import ros2 BAG --map BAG/grasplog-map.toml -o SESSION\n"
        f'[joints]\ntopic = "{JOINT_TOPIC}"\nmotor = "{channels[0]}"\nfingers = [{fingers}]\n\n'
        f"[signature]\nduration = {duration!r}\nrate = {rate!r}\n\n"
        f'[grasps]\nphase_topic = "{PHASE_TOPIC}"\nstart = "descend"\nend = "done"\n\n'
        f'[outcome]\ntopic = "{OUTCOME_TOPIC}"\n\n'
        f'[camera]\nimage_topic = "{IMAGE_TOPIC}"\ninfo_topic = "{INFO_TOPIC}"\n'
    )


def export_ros2(
    sessions: Sequence[Path], bag: Path, progress: Progress | None = None
) -> Ros2ExportSummary:
    """Write the grasps of ``sessions`` as the ROS 2 bag ``bag`` (a new directory).

    Raises
    ------
    SessionError
        A path is not a session, or no grasp is readable.
    ConfigError
        ``bag`` exists already (a bag is never overwritten).
    DataError
        The sessions' signature layouts differ.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    bag = Path(bag)
    if bag.exists():
        raise ConfigError(
            "out", f"{bag} exists already; a bag is never overwritten, choose another"
        )
    for s in sessions:
        load_session(s)  # one line if not a session
    files = [p for s in sessions for p in grasp_files(s)]
    store = typestore()
    build = _Messages(store)
    partial = bag.with_name(f".{bag.name}.partial")  # the bag's files keep their names
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    tmp = partial / bag.name
    skipped, written, count, layout = [], 0, 0, None
    keep = (topics.PHASE.name, topics.OUTCOME.name)
    try:
        with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conns = {}
            types = {
                JOINT_TOPIC: "sensor_msgs/msg/JointState",
                IMAGE_TOPIC: "sensor_msgs/msg/CompressedImage",
                INFO_TOPIC: "sensor_msgs/msg/CameraInfo",
                PHASE_TOPIC: "grasplog_msgs/msg/GraspPhase",
                OUTCOME_TOPIC: "grasplog_msgs/msg/GraspOutcome",
            }
            for topic, msgtype in types.items():
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            for i, path in enumerate(files):
                record, problem = read_usable(path, images=True, keep=keep)
                report(progress, i + 1, len(files))
                if record is None or record.aborted_at is not None:
                    skipped.append((str(path), problem or "aborted live attempt"))
                    continue
                this = (record.grasp_duration, float(record.metadata["encoder_rate"]))
                this += (tuple(record.channels),)
                if layout is None:
                    layout = this
                elif this != layout:
                    raise DataError(
                        f"{path}: signature layout {this} differs from {layout}; export "
                        "sessions of one layout together"
                    )
                origin = origin_of(record.metadata) or (written + 1) * 10 * _NS
                msgs = sorted(_grasp_messages(record, build, origin, written), key=lambda m: m[0])
                for ns, topic, msg in msgs:
                    data = store.serialize_cdr(msg, types[topic])
                    writer.write(conns[topic], ns, data)
                count += len(msgs)
                written += 1
        if written == 0:
            raise SessionError("no readable grasp in " + ", ".join(map(str, sessions)))
        (tmp / MAP_FILE).write_text(map_text(layout[0], layout[1], layout[2]))
        tmp.rename(bag)
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    return Ros2ExportSummary(bag, written, count, skipped)
