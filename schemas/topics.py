"""The one registry of MCAP topics: name, message type and meaning.

Code refers to topics through these constants only; no topic string is spelled twice.
Sensor streams use Foxglove's well-known schemas so Foxglove and Rerun understand them;
grasplog's own messages are defined in ``schemas/grasplog.proto``.
"""

from __future__ import annotations

from dataclasses import dataclass

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from google.protobuf.message import Message
from grasplog.schemas.grasplog_pb2 import (
    AbortDecision,
    GraspOutcome,
    GraspPhase,
    TaskDecision,
    TaskTrial,
)


@dataclass(frozen=True)
class Topic:
    """One MCAP channel: its topic name, protobuf message class and what it means."""

    name: str
    message_type: type[Message]
    meaning: str

    @property
    def schema_name(self) -> str:
        return self.message_type.DESCRIPTOR.full_name


# Frame ids used in transforms and stamped messages.
WORLD_FRAME = "world"
WRIST_FRAME = "wrist"
PALM_FRAME = "palm"
CAMERA_FRAME = "palm_camera"
TASK_MARKER_FRAME = "task_marker"

ENCODERS = Topic(
    "/hand/encoders",
    JointStates,
    "absolute encoders of the motor and the four fingers (the grasp signature), "
    "position in rad, velocity in rad/s, effort = motor torque / coupling torque in N m",
)
WRIST_POSE = Topic(
    "/tf/wrist", FrameTransform, "pose of the wrist in the world along the preprogrammed path"
)
STATIC_TRANSFORMS = Topic(
    "/tf/static", FrameTransform, "fixed transforms: wrist -> palm, world -> palm camera"
)
MARKER_POSES = Topic(
    "/bin/markers", PosesInFrame, "ground-truth poses of every marker in the world, 10 Hz"
)
PALM_IMAGE = Topic(
    "/camera/palm/image", CompressedImage, "palm-camera frame of the hand after the lift (JPEG)"
)
CALIBRATION_IMAGE = Topic(
    "/camera/palm/calibration",
    CompressedImage,
    "empty-hand calibration image for background subtraction (Sec. VI-B), JPEG",
)
CAMERA_INFO = Topic(
    "/camera/palm/camera_info", CameraCalibration, "palm-camera intrinsics (pinhole K, P)"
)
PHASE = Topic("/grasp/phase", GraspPhase, "state-machine phase changes")
OUTCOME = Topic(
    "/grasp/outcome",
    GraspOutcome,
    "ground truth after the lift: markers held and their poses in the palm frame",
)
ABORT = Topic("/grasp/abort", AbortDecision, "rule (1) decisions at abort points")
TASK_DECISION = Topic(
    "/task/decision",
    TaskDecision,
    "live post-grasp stage: the Eq. 3 action, its probability, execute or abort, the outcome",
)

TASK_MARKER = Topic(
    "/task/marker",
    FrameTransform,
    "post-grasp trial: pose of the released marker in the world from the release on, 100 Hz",
)
TASK_TRIAL = Topic(
    "/task/trial",
    TaskTrial,
    "post-grasp trial: state, action, error and outcome of a_p (written at the end)",
)

#: channels of a grasp file (``grasp_*.mcap``)
GRASP_TOPICS: tuple[Topic, ...] = (
    ENCODERS,
    WRIST_POSE,
    STATIC_TRANSFORMS,
    MARKER_POSES,
    PALM_IMAGE,
    CALIBRATION_IMAGE,
    CAMERA_INFO,
    PHASE,
    OUTCOME,
    ABORT,
    TASK_DECISION,
)
#: channels of a grasp file that only live runs (``grasplog run``) write
LIVE_TOPICS: tuple[Topic, ...] = (ABORT, TASK_DECISION)
#: channels of a post-grasp task-trial file (``trial_*.mcap``)
TRIAL_TOPICS: tuple[Topic, ...] = (TASK_MARKER, TASK_TRIAL)
ALL_TOPICS: tuple[Topic, ...] = GRASP_TOPICS + TRIAL_TOPICS
BY_NAME = {t.name: t for t in ALL_TOPICS}

#: Name of the MCAP metadata record that makes each file stand alone.
METADATA_NAME = "grasplog"
