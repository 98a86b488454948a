"""Write one grasp as a self-contained MCAP file, atomically.

Layout (see ``schemas/topics.py``): encoders as ``foxglove.JointStates``, wrist pose as
``foxglove.FrameTransform``, palm-camera frames as ``foxglove.CompressedImage`` with a
``foxglove.CameraCalibration``, marker ground truth as ``foxglove.PosesInFrame``, and
grasplog's own ``GraspPhase`` / ``GraspOutcome``.  Times (``log_time``, ``publish_time``
and the messages' timestamps) are integer nanoseconds of the recorded session start plus
simulation time from the start of the grasp (:mod:`grasplog.schemas.timebase`; the origin is the
metadata's ``time_origin_ns``).

A file is written under ``<dir>/.partial/`` and moved into place only once complete, so
a crash never leaves a half-written file where a complete one is expected.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from google.protobuf.message import Message
from grasplog.recorder.config import SceneParams, session_scene_version
from grasplog.recorder.grasp import GraspTrace
from grasplog.recorder.scene import SIGNATURE_JOINTS
from grasplog.schemas import SCHEMA_VERSION, topics
from grasplog.schemas.grasplog_pb2 import (
    AbortDecision,
    GraspOutcome,
    GraspPhase,
    HeldMarker,
    TaskDecision,
)
from grasplog.schemas.provenance import machine
from grasplog.schemas.recording.writer import (
    camera_calibration,
    compressed_image,
    encode_jpeg,
    frame_transform,
    pose_message,
    stamp,
    write_mcap_atomic,
)
from grasplog.schemas.timebase import TIME_ORIGIN_KEY, grasp_origin_ns


def _decision(message_type: type[Message], t: float, grasp_id: int, decision) -> Message:
    """A decision message (``AbortDecision``, ``TaskDecision``) stamped at ``t``: every
    field but ``timestamp`` and ``grasp_id`` is the same-named field of ``decision``
    (:class:`~grasplog.schemas.recording.decisions.LiveDecision`,
    :class:`~grasplog.schemas.recording.decisions.LiveTaskDecision`)."""
    names = [f.name for f in message_type.DESCRIPTOR.fields]
    fields = {n: getattr(decision, n) for n in names if n not in ("timestamp", "grasp_id")}
    return message_type(timestamp=stamp(t), grasp_id=grasp_id, **fields)


def _messages(
    trace: GraspTrace, calibration_jpeg: bytes, image_jpeg: bytes, K: np.ndarray, size
) -> Iterator[tuple[float, topics.Topic, Message]]:
    """Every message of the grasp as (time, topic, message), unsorted."""
    yield 0.0, topics.CAMERA_INFO, camera_calibration(K, *size)
    yield 0.0, topics.CALIBRATION_IMAGE, compressed_image(0.0, calibration_jpeg)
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
                poses=[pose_message(p) for p in poses],
            ),
        )
    for dec in trace.decisions:
        yield dec.t, topics.ABORT, _decision(AbortDecision, dec.t, trace.grasp_id, dec)
    if image_jpeg is not None:  # an aborted attempt never reaches the camera
        yield trace.image_time, topics.PALM_IMAGE, compressed_image(trace.image_time, image_jpeg)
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
        t = trace.image_time
        yield t, topics.TASK_DECISION, _decision(TaskDecision, t, trace.grasp_id, trace.task)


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
        "machine": json.dumps(machine(), sort_keys=True),  # the process that simulated it
        "approach": json.dumps(trace.approach, sort_keys=True),
        TIME_ORIGIN_KEY: str(grasp_origin_ns(session, trace.grasp_id)),
        **({"live": json.dumps(session["live"], sort_keys=True)} if "live" in session else {}),
        **({"bin": json.dumps(trace.bin, sort_keys=True)} if trace.bin is not None else {}),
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
    # the live-only channels (decisions of grasplog run) get a channel only when written
    has_live = {topics.ABORT: bool(trace.decisions), topics.TASK_DECISION: trace.task is not None}
    channel_topics = [t for t in topics.GRASP_TOPICS if t not in topics.LIVE_TOPICS or has_live[t]]
    metadata = grasp_metadata(trace, session)
    return write_mcap_atomic(
        path, channel_topics, metadata, messages, library, int(metadata[TIME_ORIGIN_KEY])
    )
