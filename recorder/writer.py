"""Write one grasp as a self-contained MCAP file, atomically.

Layout (see ``schemas/topics.py``): encoders as ``foxglove.JointStates``, wrist pose as
``foxglove.FrameTransform``, palm-camera frames as ``foxglove.CompressedImage`` with a
``foxglove.CameraCalibration``, marker ground truth as ``foxglove.PosesInFrame``, and
grasplog's own ``GraspPhase`` / ``GraspOutcome``.  Times (``log_time``, ``publish_time``
and the messages' timestamps) are integer nanoseconds of the recorded session start plus
simulation time from the start of the grasp (:mod:`schemas.timebase`; the origin is the
metadata's ``time_origin_ns``).

A file is written under ``<dir>/.partial/`` and moved into place only once complete, so
a crash never leaves a half-written file where a complete one is expected.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import CompressionType, Writer

from recorder.grasp import GraspTrace
from recorder.scene import SIGNATURE_JOINTS, SceneParams, session_scene_version
from schemas import SCHEMA_VERSION, topics
from schemas.descriptors import file_descriptor_set
from schemas.grasplog_pb2 import (
    AbortDecision,
    GraspOutcome,
    GraspPhase,
    HeldMarker,
    TaskDecision,
)
from schemas.timebase import TIME_ORIGIN_KEY, grasp_origin_ns, shift_timestamps

PARTIAL_DIR = ".partial"


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def stamp(t: float) -> Timestamp:
    """Protobuf timestamp of ``t`` seconds (integer nanoseconds)."""
    ns = _ns(t)
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _pose(p: np.ndarray) -> Pose:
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


def _image(t: float, jpeg: bytes) -> CompressedImage:
    return CompressedImage(
        timestamp=stamp(t), frame_id=topics.CAMERA_FRAME, data=jpeg, format="jpeg"
    )


def _camera_info(K: np.ndarray, width: int, height: int) -> CameraCalibration:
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


def _messages(
    trace: GraspTrace, calibration_jpeg: bytes, image_jpeg: bytes, K: np.ndarray, size
) -> Iterator[tuple[float, topics.Topic, Message]]:
    """Every message of the grasp as (time, topic, message), unsorted."""
    yield 0.0, topics.CAMERA_INFO, _camera_info(K, *size)
    yield 0.0, topics.CALIBRATION_IMAGE, _image(0.0, calibration_jpeg)
    yield (
        0.0,
        topics.STATIC_TRANSFORMS,
        frame_transform(0.0, topics.WORLD_FRAME, topics.CAMERA_FRAME, trace.camera_pose),
    )
    yield (
        0.0,
        topics.STATIC_TRANSFORMS,
        frame_transform(0.0, topics.WRIST_FRAME, topics.PALM_FRAME, trace.palm_in_wrist),
    )
    for start, phase in trace.phases:
        yield (
            start,
            topics.PHASE,
            GraspPhase(timestamp=stamp(start), grasp_id=trace.grasp_id, phase=int(phase)),
        )
    for k, t in enumerate(trace.t):
        t = float(t)
        yield (
            t,
            topics.ENCODERS,
            JointStates(
                timestamp=stamp(t),
                joints=[
                    JointState(
                        name=name,
                        position=trace.position[k, j],
                        velocity=trace.velocity[k, j],
                        effort=trace.effort[k, j],
                    )
                    for j, name in enumerate(SIGNATURE_JOINTS)
                ],
            ),
        )
        yield (
            t,
            topics.WRIST_POSE,
            frame_transform(t, topics.WORLD_FRAME, topics.WRIST_FRAME, trace.hand_pose[k]),
        )
    for t, poses in zip(trace.marker_t, trace.marker_poses, strict=True):
        yield (
            float(t),
            topics.MARKER_POSES,
            PosesInFrame(
                timestamp=stamp(float(t)),
                frame_id=topics.WORLD_FRAME,
                poses=[_pose(p) for p in poses],
            ),
        )
    for dec in trace.decisions:
        yield (
            dec.t,
            topics.ABORT,
            AbortDecision(
                timestamp=stamp(dec.t),
                grasp_id=trace.grasp_id,
                abort_point=dec.abort_point,
                n_abort_points=dec.n_abort_points,
                probability=dec.probability,
                cutoff=dec.cutoff,
                abort=dec.abort,
            ),
        )
    if image_jpeg is not None:  # an aborted attempt never reaches the camera
        yield trace.image_time, topics.PALM_IMAGE, _image(trace.image_time, image_jpeg)
    yield (
        trace.image_time,
        topics.OUTCOME,
        GraspOutcome(
            timestamp=stamp(trace.image_time),
            grasp_id=trace.grasp_id,
            n_markers=trace.n_held,
            success=trace.success,
            markers=[
                HeldMarker(
                    marker=h.marker,
                    x=h.position[0],
                    y=h.position[1],
                    z=h.position[2],
                    qw=h.quaternion[0],
                    qx=h.quaternion[1],
                    qy=h.quaternion[2],
                    qz=h.quaternion[3],
                    r=h.r,
                    theta=h.theta,
                    axis_angle=h.axis_angle,
                    tilt=h.tilt,
                )
                for h in trace.held
            ],
        ),
    )
    if trace.task is not None:  # live runs with a post-grasp task (grasplog run --task)
        d = trace.task
        yield (
            trace.image_time,
            topics.TASK_DECISION,
            TaskDecision(
                timestamp=stamp(trace.image_time),
                grasp_id=trace.grasp_id,
                task=d.task,
                action=list(d.action),
                probability=d.probability,
                threshold=d.threshold,
                execute=d.execute,
                success=d.success,
                trial_seed=d.trial_seed,
                duration=d.duration,
            ),
        )


def grasp_metadata(trace: GraspTrace, session: dict) -> dict[str, str]:
    """The metadata record that lets a grasp file stand alone (all values are strings)."""
    version = session_scene_version(session)
    return {
        "schema_version": str(SCHEMA_VERSION),
        "session_id": session["session_id"],
        "grasp_id": str(trace.grasp_id),
        "seed": str(session["seed"]),
        "scene_version": str(version),
        "grasp_duration": repr(SceneParams.from_dict(session["scene"]).signature_duration(version)),
        "encoder_rate": repr(session["scene"]["encoder_rate"]),
        "signature_channels": json.dumps(list(SIGNATURE_JOINTS)),
        "scene": json.dumps(session["scene"], sort_keys=True),
        "versions": json.dumps(session["versions"], sort_keys=True),
        "approach": json.dumps(trace.approach, sort_keys=True),
        TIME_ORIGIN_KEY: str(grasp_origin_ns(session, trace.grasp_id)),
        **({"live": json.dumps(session["live"], sort_keys=True)} if "live" in session else {}),
    }


def write_grasp(
    path: Path,
    trace: GraspTrace,
    session: dict,
    calibration_jpeg: bytes,
    K: np.ndarray,
) -> Path:
    """Write ``trace`` to ``path`` atomically (via ``.partial/``) and return ``path``."""
    scene = session["scene"]
    image_jpeg = None if trace.image is None else encode_jpeg(trace.image, scene["jpeg_quality"])
    messages = sorted(
        _messages(
            trace, calibration_jpeg, image_jpeg, K, (scene["image_width"], scene["image_height"])
        ),
        key=lambda m: m[0],
    )
    library = f"grasplog {session['versions']['grasplog']}"
    # decisions are written by live abort runs (grasplog run), not by plain recording
    absent = {topics.ABORT.name: not trace.decisions, topics.TASK_DECISION.name: trace.task is None}
    channel_topics = [t for t in topics.GRASP_TOPICS if not absent.get(t.name, False)]
    metadata = grasp_metadata(trace, session)
    return write_mcap_atomic(
        path, channel_topics, metadata, messages, library, int(metadata[TIME_ORIGIN_KEY])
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
    partial.parent.mkdir(parents=True, exist_ok=True)
    try:
        _write_mcap(partial, channel_topics, metadata, messages, library, time_origin_ns)
    except BaseException:
        partial.unlink(missing_ok=True)  # a failed write (full disk...) leaves nothing behind
        raise
    os.replace(partial, path)
    return path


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
