"""Read the topics a map names out of a ROS 2 bag (MCAP or sqlite3 storage) with rosbags.

The bag's own message definitions are used where it carries them (every MCAP bag, and
sqlite3 bags from Iron on); a Humble sqlite3 bag, which carries none, is read with the
Humble type store.  What comes out is plain Python: stamps in integer nanoseconds of ROS
time (the message's ``header.stamp`` where it has one, else the bag's receive time) and
the fields grasplog needs.  Nothing of rosbags escapes: every failure is a one-line
:class:`~grasplog.schemas.ground.errors.RecordingError` or a problem line for the summary.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from grasplog.analytics.interop.bagmap import BagMap
from grasplog.schemas.ground.errors import RecordingError

JOINT_STATE = "sensor_msgs/msg/JointState"
IMAGE_TYPES = ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image")
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"


@dataclass
class BagStreams:
    """What a bag holds of the mapped topics, in bag order."""

    storage: str
    topics: dict[str, str]  # every topic of the bag -> its message type
    joint_t: list[int] = field(default_factory=list)  # ns
    position: list[list[float]] = field(default_factory=list)  # (N, C) in map order
    velocity: list[list[float]] = field(default_factory=list)
    effort: list[list[float]] = field(default_factory=list)
    missing_joint: dict[str, int] = field(default_factory=dict)  # joint -> messages without it
    seen_joints: set[str] = field(default_factory=set)
    phases: list[tuple[int, str]] = field(default_factory=list)  # (ns, phase name, lower case)
    triggers: list[int] = field(default_factory=list)
    outcomes: list[tuple[int, int]] = field(default_factory=list)  # (ns, objects held)
    images: list[tuple[int, object]] = field(default_factory=list)  # (ns, image message)
    camera_k: np.ndarray | None = None
    camera_size: tuple[int, int] | None = None
    problems: list[str] = field(default_factory=list)  # one line each


def bag_hash(path: Path) -> str:
    """SHA-256 of the bag's files (names and bytes, in name order)."""
    path = Path(path)
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    h = hashlib.sha256()
    for p in files:
        h.update(p.relative_to(path if path.is_dir() else path.parent).as_posix().encode())
        with open(p, "rb") as f:
            while chunk := f.read(1 << 20):
                h.update(chunk)
    return h.hexdigest()


def _stamp_ns(msg, fallback: int) -> int:
    """``header.stamp`` (or ``stamp``) of ``msg`` in ns; the bag time when it has none."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None) or getattr(msg, "stamp", None)
    if stamp is None:
        return int(fallback)
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns if ns > 0 else int(fallback)


def _outcome_of(msg) -> int | None:
    """Objects held from an outcome message: ``n_markers`` (grasplog's), ``data`` (std_msgs
    integers; a ``Bool`` is 1 held or 0)."""
    for name in ("n_markers", "objects", "data"):
        value = getattr(msg, name, None)
        if isinstance(value, (bool, np.bool_)):
            return int(bool(value))
        if isinstance(value, (int, np.integer)):
            return int(value)
    return None


def _phase_of(msg) -> str | None:
    for name in ("name", "data", "phase"):
        value = getattr(msg, name, None)
        if isinstance(value, str):
            return value.strip().lower()
    return None


def _open(bag: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not Path(bag).exists():
        raise RecordingError(f"{bag}: no such bag")
    try:
        reader = AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as e:  # rosbags raises its own errors and plain ones (KeyError, YAML)
        is_dir = Path(bag).is_dir()
        still = is_dir and not (Path(bag) / "metadata.yaml").exists()
        hint = ""
        if is_dir and Path(bag).suffix == ".bag":
            hint = "; rosbags reads a path ending in .bag as a ROS 1 bag: rename the directory"
        elif still:
            hint = "; it has no metadata.yaml: still being written? stop the recorder first"
        raise RecordingError(
            f"{bag}: not a readable ROS 2 bag ({str(e) or type(e).__name__}){hint}"
        ) from None
    return reader


def read_bag(bag: Path, bag_map: BagMap) -> BagStreams:
    """The mapped topics of ``bag`` (a rosbag2 directory).

    Raises
    ------
    RecordingError
        The bag cannot be opened (missing, not a bag, still being written), a mapped topic
        is absent, or a topic has a message type the map cannot use.
    """
    reader = _open(bag)
    try:
        return _read(reader, bag, bag_map)
    finally:
        try:
            reader.close()
        except Exception:  # a reader that failed part-way may not close cleanly
            pass


def _check_types(bag: Path, bag_map: BagMap, types: dict[str, str]) -> None:
    for topic in bag_map.topics():
        if topic not in types:
            raise RecordingError(
                f"{bag}: no topic {topic} (the map names it); the bag has "
                + (", ".join(sorted(types)) or "no topics")
            )
    expect = {bag_map.joint_topic: (JOINT_STATE,)}
    if bag_map.image_topic:
        expect[bag_map.image_topic] = IMAGE_TYPES
    if bag_map.info_topic:
        expect[bag_map.info_topic] = (CAMERA_INFO,)
    for topic, allowed in expect.items():
        if types[topic] not in allowed:
            raise RecordingError(
                f"{bag}: {topic} is {types[topic]}, a message type grasplog cannot use there "
                f"(it reads {' or '.join(allowed)})"
            )


def _read(reader, bag: Path, bag_map: BagMap) -> BagStreams:
    types = {c.topic: c.msgtype for c in reader.connections}
    storage = _storage(bag)
    _check_types(bag, bag_map, types)
    out = BagStreams(storage=storage, topics=types)
    wanted = [c for c in reader.connections if c.topic in set(bag_map.topics())]
    index = {j: i for i, j in enumerate(bag_map.joints)}
    n_read = 0
    try:
        for connection, timestamp, raw in reader.messages(connections=wanted):
            try:
                msg = reader.deserialize(raw, connection.msgtype)
            except Exception as e:
                out.problems.append(
                    f"{connection.topic}: a message at {timestamp} ns does not decode as "
                    f"{connection.msgtype} ({e}); left out"
                )
                continue
            n_read += 1
            topic = connection.topic
            if topic == bag_map.joint_topic:
                _joint_message(out, msg, timestamp, index)
            if topic == bag_map.phase_topic:
                phase = _phase_of(msg)
                if phase is None:
                    raise RecordingError(
                        f"{bag}: {topic} is {connection.msgtype}, which holds no phase name "
                        "(a string field 'data' or 'name')"
                    )
                out.phases.append((_stamp_ns(msg, timestamp), phase))
            if topic == bag_map.trigger_topic:
                out.triggers.append(_stamp_ns(msg, timestamp))
            if topic == bag_map.outcome_topic:
                held = _outcome_of(msg)
                if held is None:
                    raise RecordingError(
                        f"{bag}: {topic} is {connection.msgtype}, which holds no count of "
                        "objects held (an integer or bool field 'data', or 'n_markers')"
                    )
                out.outcomes.append((_stamp_ns(msg, timestamp), held))
            if topic == bag_map.image_topic:
                out.images.append((_stamp_ns(msg, timestamp), msg))
            if topic == bag_map.info_topic and out.camera_k is None:
                out.camera_k = np.asarray(msg.k, dtype=float).reshape(3, 3)
                out.camera_size = (int(msg.width), int(msg.height))
    except RecordingError:
        raise
    except Exception as e:  # a truncated or damaged storage file part-way through
        out.problems.append(
            f"{bag}: damaged or truncated after {n_read} messages ({str(e) or type(e).__name__}); "
            "what came before is imported"
        )
    absent = [j for j in bag_map.joints if j not in out.seen_joints]
    if absent and out.joint_t == [] and out.seen_joints:
        raise RecordingError(
            f"{bag}: joint {absent[0]!r} is in no message of {bag_map.joint_topic} (it has "
            f"{', '.join(sorted(out.seen_joints))}); fix [joints] of the map"
        )
    for joint, n in out.missing_joint.items():
        out.problems.append(
            f"{bag_map.joint_topic}: {n} message(s) without joint {joint!r} left out"
        )
    return out


def _joint_message(out: BagStreams, msg, timestamp: int, index: dict[str, int]) -> None:
    names = list(msg.name)
    out.seen_joints.update(names)
    where = {n: i for i, n in enumerate(names)}
    lacking = [j for j in index if j not in where]
    if lacking:
        for j in lacking:
            out.missing_joint[j] = out.missing_joint.get(j, 0) + 1
        return
    cols = [where[j] for j in index]

    def pick(values) -> list[float]:
        values = np.asarray(values, dtype=float)
        if len(values) != len(names):  # velocity / effort may be left empty
            return [float("nan")] * len(cols)
        return values[cols].tolist()

    out.joint_t.append(_stamp_ns(msg, timestamp))
    out.position.append(pick(msg.position))
    out.velocity.append(pick(msg.velocity))
    out.effort.append(pick(msg.effort))


def _storage(bag: Path) -> str:
    """The storage id of a rosbag2 directory (or of one storage file), from its files:
    ``mcap`` or ``sqlite3``."""
    bag = Path(bag)
    suffixes = {p.suffix for p in bag.iterdir()} if bag.is_dir() else {bag.suffix}
    return "mcap" if ".mcap" in suffixes else "sqlite3" if ".db3" in suffixes else "unknown"
