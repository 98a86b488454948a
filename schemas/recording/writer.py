"""Write one self-contained MCAP file atomically, and the foxglove messages it holds.

A file is written under ``<dir>/.partial/`` and moved into place only once complete, so
a crash never leaves a half-written file where a complete one is expected.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp
from grasplog.schemas import topics
from grasplog.schemas.descriptors import file_descriptor_set
from grasplog.schemas.ground.files import atomic_write
from grasplog.schemas.recording.layout import PARTIAL_DIR
from grasplog.schemas.timebase import shift_timestamps
from mcap.writer import CompressionType, Writer


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def stamp(t: float) -> Timestamp:
    """Protobuf timestamp of ``t`` seconds (integer nanoseconds)."""
    ns = _ns(t)
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def pose_message(p: np.ndarray) -> Pose:
    """Pose from (x, y, z, qw, qx, qy, qz)."""
    return Pose(
        position=Vector3(x=p[0], y=p[1], z=p[2]),
        orientation=Quaternion(w=p[3], x=p[4], y=p[5], z=p[6]),
    )


def frame_transform(t: float, parent: str, child: str, p: np.ndarray) -> FrameTransform:
    """``foxglove.FrameTransform`` of pose ``p = (x, y, z, qw, qx, qy, qz)`` at ``t`` seconds."""
    return FrameTransform(
        timestamp=stamp(t),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=Vector3(x=p[0], y=p[1], z=p[2]),
        rotation=Quaternion(w=p[3], x=p[4], y=p[5], z=p[6]),
    )


def encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


def compressed_image(t: float, jpeg: bytes) -> CompressedImage:
    return CompressedImage(
        timestamp=stamp(t), frame_id=topics.CAMERA_FRAME, data=jpeg, format="jpeg"
    )


def camera_calibration(K: np.ndarray, width: int, height: int) -> CameraCalibration:
    P = np.hstack([K, np.zeros((3, 1))])
    return CameraCalibration(
        timestamp=stamp(0.0),
        frame_id=topics.CAMERA_FRAME,
        width=width,
        height=height,
        distortion_model="plumb_bob",
        D=[0.0] * 5,
        K=K.ravel().tolist(),
        R=np.eye(3).ravel().tolist(),
        P=P.ravel().tolist(),
    )


def write_mcap_atomic(
    path: Path,
    channel_topics: Sequence[topics.Topic],
    metadata: dict[str, str],
    messages: Iterable[tuple[float, topics.Topic, Message]],
    library: str,
    time_origin_ns: int = 0,
) -> Path:
    """Write one self-contained MCAP file (zstd chunks) atomically and return ``path``.

    The file is written under ``<dir>/.partial/`` and moved into place only when
    complete. ``messages`` are ``(time s, topic, message)`` in time order; log and
    publish times are ``time_origin_ns`` plus those seconds in integer nanoseconds, and
    the messages' own timestamps are moved by the same origin.
    """
    path = Path(path)
    partial = path.parent / PARTIAL_DIR / f"{path.name}.{os.getpid()}"
    # a failed write (full disk...) leaves nothing behind
    return atomic_write(
        path,
        lambda tmp: _write_mcap(tmp, channel_topics, metadata, messages, library, time_origin_ns),
        tmp=partial,
    )


def remove_empty_partial(directory: Path) -> None:
    """Remove ``directory/.partial/`` once no write is in flight there (it is empty)."""
    try:
        (Path(directory) / PARTIAL_DIR).rmdir()
    except OSError:
        pass  # absent, or a write in flight


def _write_mcap(
    partial: Path, channel_topics, metadata, messages, library: str, time_origin_ns: int
) -> None:
    with open(partial, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD, enable_data_crcs=True)
        writer.start(profile="", library=library)
        channels = {}
        for topic in channel_topics:
            schema_id = writer.register_schema(
                name=topic.schema_name,
                encoding="protobuf",
                data=file_descriptor_set(topic.message_type),
            )
            channels[topic.name] = writer.register_channel(
                topic=topic.name, message_encoding="protobuf", schema_id=schema_id
            )
        writer.add_metadata(topics.METADATA_NAME, metadata)
        sequence: dict[str, int] = {}
        for t, topic, msg in messages:
            seq = sequence.get(topic.name, 0)
            sequence[topic.name] = seq + 1
            ns = time_origin_ns + _ns(t)
            if time_origin_ns:
                shift_timestamps(msg, time_origin_ns)
            writer.add_message(
                channels[topic.name],
                log_time=ns,
                data=msg.SerializeToString(),
                publish_time=ns,
                sequence=seq,
            )
        writer.finish()
        f.flush()
        os.fsync(f.fileno())
