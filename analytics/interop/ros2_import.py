"""``grasplog import ros2``: a real robot's ROS 2 bag as a grasplog session.

The bag's joint stream is cut into grasps (phase events, fixed windows after a trigger,
or a CSV of start/end stamps), each grasp is labelled with the objects it held (a topic
or a CSV) and written as an ordinary grasp file (``grasps/grasp_NNNNNN.mcap``, the same
MCAP layout as a simulated grasp, :mod:`grasplog.schemas.topics`), so every reader
downstream works unchanged.  The grasp file keeps the source samples (and so the source
rate); the reader puts them on the signature grid by linear interpolation
(:mod:`grasplog.analytics.interop.resample` states the error bound).

``session.json`` says ``kind: imported`` and names the source: the bag's path, storage
id, topics, SHA-256 content hash and the map; there is no scene and no physics (the
grasp files' ``scene_version`` is 0, :data:`IMPORTED_SCENE_VERSION`).  Bad input costs
one line each (a grasp with a gap, no label, a window the stream does not cover...) and
the rest is imported; ``session.json`` is written last, so an interrupted import leaves
no directory that passes for a session.
"""

from __future__ import annotations

import csv
import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from grasplog.analytics.interop.bagmap import OPTION, BagMap
from grasplog.analytics.interop.bagread import BagStreams, bag_hash, read_bag
from grasplog.analytics.interop.resample import (
    interpolation_bound,
    largest_gap,
    ordered,
    window,
)
from grasplog.schemas import SCHEMA_VERSION, topics
from grasplog.schemas.grasplog_pb2 import GraspOutcome, GraspPhase, Phase
from grasplog.schemas.ground.errors import ConfigError, DataError, SessionError
from grasplog.schemas.ground.files import atomic_json
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.layout import (
    IMPORTED_KIND,
    IMPORTED_SCENE_VERSION,
    SESSION_FILE,
    clear_partials,
    create_session_dir,
    grasp_path,
)
from grasplog.schemas.recording.writer import (
    camera_calibration,
    compressed_image,
    remove_empty_partial,
    stamp,
    write_mcap_atomic,
)
from grasplog.schemas.timebase import TIME_ORIGIN_KEY

_NS = 1_000_000_000
#: grasplog's phase names (``descend`` .. ``done``), for phase events of the source
PHASE_NAMES = {
    name.removeprefix("PHASE_").lower(): value
    for name, value in Phase.items()
    if value != Phase.PHASE_UNSPECIFIED
}


@dataclass
class ImportSummary:
    """What an import did: grasps written and one line for each thing left out."""

    out: Path
    imported: int
    windows: int  # grasps the bag's windows name
    problems: list[str] = field(default_factory=list)
    source_rate: float = 0.0
    rate: float = 0.0
    bound: float = 0.0  # the largest interpolation error bound of a grasp, radians
    seconds: float = 0.0


def _windows(streams: BagStreams, bag_map: BagMap) -> list[tuple[int, int | None]]:
    """``(start ns, end ns or None)`` of every grasp the map's window source names."""
    T = int(round(bag_map.duration * _NS))
    if bag_map.trigger_topic:
        return [(t, t + T) for t in sorted(streams.triggers)]
    if bag_map.windows_csv is not None:
        return _csv_windows(bag_map.windows_csv)
    phases = sorted(streams.phases)
    starts = [t for t, name in phases if name == bag_map.start_phase]
    if not starts and phases:
        names = sorted({name for _, name in phases})
        raise ConfigError(
            OPTION,
            f"[grasps] start {bag_map.start_phase!r} is no phase of {bag_map.phase_topic} "
            f"(it has {', '.join(names)})",
        )
    out = []
    for i, start in enumerate(starts):
        nxt = starts[i + 1] if i + 1 < len(starts) else None
        end = None
        if bag_map.end_phase:
            end = next(
                (
                    t
                    for t, name in phases
                    if name == bag_map.end_phase and t > start and (nxt is None or t <= nxt)
                ),
                None,
            )
        out.append((start, end if end is not None else nxt))
    return out


def _seconds_ns(text: str) -> int:
    return int(round(float(text) * _NS))


def _csv_rows(path: Path, columns: tuple[str, ...]) -> list[dict]:
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except FileNotFoundError:
        raise ConfigError(OPTION, f"names {path}, which does not exist") from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise ConfigError(OPTION, f"names {path}, which cannot be read ({e})") from None
    have = set(rows[0]) if rows else set()
    if not rows or not set(columns) <= have:
        raise ConfigError(
            OPTION, f"names {path}, which needs a header with columns {', '.join(columns)}"
        )
    return rows


def _csv_windows(path: Path) -> list[tuple[int, int | None]]:
    """Grasp windows from a CSV with ``start,end`` columns (seconds of ROS time)."""
    out = []
    for i, row in enumerate(_csv_rows(path, ("start", "end")), start=2):
        try:
            out.append((_seconds_ns(row["start"]), _seconds_ns(row["end"])))
        except (TypeError, ValueError):
            raise ConfigError(OPTION, f"names {path}, whose line {i} is not two numbers") from None
    return out


def _csv_labels(path: Path) -> dict[int, int]:
    """Objects held per grasp from a CSV with ``grasp_id,objects`` columns (grasp ids
    count the windows from 0, in time order)."""
    out = {}
    for i, row in enumerate(_csv_rows(path, ("grasp_id", "objects")), start=2):
        try:
            out[int(row["grasp_id"])] = int(row["objects"])
        except (TypeError, ValueError):
            raise ConfigError(OPTION, f"names {path}, whose line {i} is not two integers") from None
    return out


def _label(streams: BagStreams, bag_map: BagMap, windows, labels_csv) -> list[int | None]:
    """The objects held of each window: the first outcome message from its start to the
    next window's start (topic), or the CSV's row of its grasp id."""
    if labels_csv is not None:
        return [labels_csv.get(i) for i in range(len(windows))]
    outcomes = sorted(streams.outcomes)
    stamps = np.array([t for t, _ in outcomes], dtype=np.int64)
    out = []
    for i, (start, _) in enumerate(windows):
        nxt = windows[i + 1][0] if i + 1 < len(windows) else None
        j = int(np.searchsorted(stamps, start, side="left"))
        ok = j < len(outcomes) and (nxt is None or outcomes[j][0] < nxt)
        out.append(outcomes[j][1] if ok else None)
    return out


def _image_jpeg(msg) -> bytes | None:
    """JPEG bytes of a ``CompressedImage`` (as it is when JPEG, re-encoded otherwise) or an
    ``Image`` (rgb8, bgr8, mono8); None when it cannot be decoded."""
    import cv2

    data = np.asarray(msg.data, dtype=np.uint8)
    fmt = getattr(msg, "format", None)
    if fmt is not None:
        if "jpeg" in fmt.lower() or "jpg" in fmt.lower():
            return data.tobytes()
        img = cv2.imdecode(data, cv2.IMREAD_COLOR)
    else:
        channels = {"rgb8": 3, "bgr8": 3, "mono8": 1}.get(msg.encoding)
        if channels is None or len(data) < msg.height * msg.step:
            return None
        rows = data[: msg.height * msg.step].reshape(msg.height, msg.step)
        img = rows[:, : msg.width * channels].reshape(msg.height, msg.width, channels)
        if msg.encoding == "rgb8":
            img = img[:, :, ::-1]
    if img is None:
        return None
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    return buf.tobytes() if ok else None


def _grasp_messages(part, channels, phases, held, image, K, size, T):
    """(t, topic, message) of one imported grasp, in time order."""
    msgs = []
    if K is not None and size is not None:
        msgs.append((0.0, topics.CAMERA_INFO, camera_calibration(K, *size)))
    for t, name in phases:
        msgs.append((t, topics.PHASE, GraspPhase(timestamp=stamp(t), phase=PHASE_NAMES[name])))
    for k, t in enumerate(part.t):
        t = float(t)
        joints = [
            JointState(
                name=name,
                position=part.position[k, c],
                velocity=part.velocity[k, c],
                effort=part.effort[k, c],
            )
            for c, name in enumerate(channels)
        ]
        msgs.append((t, topics.ENCODERS, JointStates(timestamp=stamp(t), joints=joints)))
    end = max(T, float(part.t[-1]))
    if image is not None:
        msgs.append((end, topics.PALM_IMAGE, compressed_image(end, image)))
    msgs.append(
        (end, topics.OUTCOME, GraspOutcome(timestamp=stamp(end), n_markers=held, success=held == 1))
    )
    return sorted(msgs, key=lambda m: m[0])


def import_ros2(
    bag: Path, bag_map: BagMap, out: Path, progress: Progress | None = None
) -> ImportSummary:
    """Import the grasps of ``bag`` (a rosbag2 directory) as the session ``out``.

    Raises
    ------
    RecordingError
        The bag cannot be read, a mapped topic is absent or of an unusable type, a mapped
        joint is in no message.
    ConfigError
        The map does not fit the bag (a start phase it never publishes, a CSV that cannot
        be read).
    SessionError
        ``out`` already holds a session.
    DataError
        No grasp could be imported.
    """
    started = time.perf_counter()
    bag, out = Path(bag), Path(out)
    if (out / SESSION_FILE).exists():
        raise SessionError(f"{out} already holds a session; choose another output directory")
    streams = read_bag(bag, bag_map)
    problems = list(streams.problems)
    # seconds from the first joint stamp: absolute ROS time in float seconds would keep
    # only about 0.2 us, this keeps the nanoseconds of the stamps
    stamps = np.asarray(streams.joint_t, dtype=np.int64)
    base = int(stamps.min()) if len(stamps) else 0
    stream = ordered(
        (stamps - base) * 1e-9,
        np.asarray(streams.position).reshape(-1, len(bag_map.joints)),
        np.asarray(streams.velocity).reshape(-1, len(bag_map.joints)),
        np.asarray(streams.effort).reshape(-1, len(bag_map.joints)),
    )
    if len(stream.t) < 2:
        raise DataError(f"{bag}: {bag_map.joint_topic} holds no usable joint samples")
    if stream.out_of_order:
        problems.append(
            f"{bag_map.joint_topic}: {stream.out_of_order} sample(s) stamped before an earlier "
            "one: sorted by stamp"
        )
    if stream.duplicates:
        problems.append(
            f"{bag_map.joint_topic}: {stream.duplicates} sample(s) repeat a stamp: the first kept"
        )
    source_rate = stream.rate
    rate = bag_map.rate or float(round(source_rate))
    T = bag_map.duration
    n_samples = int(round(T * rate))
    if n_samples < 2:
        raise ConfigError(OPTION, f"[signature] duration x rate gives {n_samples} samples")
    max_gap = bag_map.max_gap or 3.0 / source_rate
    windows = _windows(streams, bag_map)
    if not windows:
        raise DataError(f"{bag}: the map's grasp windows name no grasp in this bag")
    labels_csv = None if bag_map.outcome_csv is None else _csv_labels(bag_map.outcome_csv)
    labels = _label(streams, bag_map, windows, labels_csv)
    bag_sha = bag_hash(bag)
    map_text = json.dumps(bag_map.source, sort_keys=True)
    session_id = hashlib.sha256((bag_sha + map_text).encode()).hexdigest()[:16]
    create_session_dir(out)
    clear_partials(out)
    source = {
        "path": str(bag.resolve()),
        "storage": streams.storage,
        "topics": streams.topics,
        "sha256": bag_sha,
        "map": bag_map.source,
        "joints": list(bag_map.joints),
        "source_rate": source_rate,
    }
    versions = _versions()
    session = {
        "schema_version": SCHEMA_VERSION,
        "kind": IMPORTED_KIND,
        "session_id": session_id,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.gmtime(windows[0][0] / _NS)),
        "seed": 0,
        "source": source,
        "signature": {
            "grasp_duration": T,
            "encoder_rate": rate,
            "channels": bag_map.channels,
        },
        "scene_version": IMPORTED_SCENE_VERSION,
        "versions": versions,
    }
    images = sorted(streams.images, key=lambda m: m[0])
    image_t = np.array([t for t, _ in images], dtype=np.int64)
    phases = sorted((t, n) for t, n in streams.phases if n in PHASE_NAMES)
    grasp_id, worst = 0, 0.0
    for i, ((start, end), held) in enumerate(zip(windows, labels, strict=True)):
        report(progress, i + 1, len(windows))
        where = f"grasp {i} (from {start / _NS:.3f} s)"
        if held is None:
            problems.append(f"{where}: no outcome label; left out")
            continue
        if end is not None and end - start < T * _NS - 1:
            problems.append(
                f"{where}: lasts {(end - start) / _NS:.3f} s, less than T = {T:g} s; left out"
            )
            continue
        part = window(stream, (start - base) / _NS, T, lead=1.0 / rate)
        if part is None:
            problems.append(f"{where}: the joint stream does not cover (0, T = {T:g} s]; left out")
            continue
        gap, at = largest_gap(part.t)
        if gap > max_gap:
            problems.append(
                f"{where}: {gap * 1e3:.1f} ms without joint samples at {max(at, 0.0):.3f} s "
                f"(more than {max_gap * 1e3:.1f} ms); left out"
            )
            continue
        worst = max(worst, interpolation_bound(part.t, part.position))
        stop = end if end is not None else start + int(round(T * _NS))
        image = None
        if images:
            j = int(np.searchsorted(image_t, stop, side="right")) - 1
            if j >= 0 and image_t[j] >= start:
                image = _image_jpeg(images[j][1])
        own = [((t - start) / _NS, n) for t, n in phases if start <= t <= stop]
        meta = {
            "schema_version": str(SCHEMA_VERSION),
            "session_id": session_id,
            "grasp_id": str(grasp_id),
            "seed": "0",
            "kind": IMPORTED_KIND,
            "scene_version": str(IMPORTED_SCENE_VERSION),
            "grasp_duration": repr(float(T)),
            "encoder_rate": repr(float(rate)),
            "signature_channels": json.dumps(bag_map.channels),
            "source_joints": json.dumps(list(bag_map.joints)),
            "source_grasp": str(i),
            "source_rate": repr(source_rate),
            "source_sha256": bag_sha,
            "versions": json.dumps(versions, sort_keys=True),
            TIME_ORIGIN_KEY: str(start),
        }
        msgs = _grasp_messages(
            part, bag_map.channels, own, held, image, streams.camera_k, streams.camera_size, T
        )
        channels = sorted({m[1] for m in msgs}, key=topics.GRASP_TOPICS.index)
        write_mcap_atomic(
            grasp_path(out, grasp_id),
            channels,
            meta,
            msgs,
            f"grasplog {versions['grasplog']}",
            start,
        )
        grasp_id += 1
    remove_empty_partial(out / "grasps")
    if grasp_id == 0:
        raise DataError(
            f"{bag}: no grasp could be imported ({len(problems)} problem(s), first: "
            f"{problems[0] if problems else '-'})"
        )
    session["grasps"] = grasp_id
    atomic_json(out / SESSION_FILE, session)
    return ImportSummary(
        out, grasp_id, len(windows), problems, source_rate, rate, worst,
        time.perf_counter() - started,
    )  # fmt: skip


def _versions() -> dict[str, str]:
    """The versions that made an imported session (no engine: nothing was simulated)."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in ("grasplog", "rosbags", "mcap"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "unknown"
    return out
