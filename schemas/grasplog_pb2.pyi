import datetime

from google.protobuf import timestamp_pb2 as _timestamp_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Phase(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    PHASE_UNSPECIFIED: _ClassVar[Phase]
    PHASE_DESCEND: _ClassVar[Phase]
    PHASE_CLOSE: _ClassVar[Phase]
    PHASE_LIFT: _ClassVar[Phase]
    PHASE_PRESENT: _ClassVar[Phase]
    PHASE_STILL: _ClassVar[Phase]
    PHASE_DONE: _ClassVar[Phase]
PHASE_UNSPECIFIED: Phase
PHASE_DESCEND: Phase
PHASE_CLOSE: Phase
PHASE_LIFT: Phase
PHASE_PRESENT: Phase
PHASE_STILL: Phase
PHASE_DONE: Phase

class GraspPhase(_message.Message):
    __slots__ = ("timestamp", "grasp_id", "phase")
    TIMESTAMP_FIELD_NUMBER: _ClassVar[int]
    GRASP_ID_FIELD_NUMBER: _ClassVar[int]
    PHASE_FIELD_NUMBER: _ClassVar[int]
    timestamp: _timestamp_pb2.Timestamp
    grasp_id: int
    phase: Phase
    def __init__(self, timestamp: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., grasp_id: _Optional[int] = ..., phase: _Optional[_Union[Phase, str]] = ...) -> None: ...

class HeldMarker(_message.Message):
    __slots__ = ("marker", "x", "y", "z", "qw", "qx", "qy", "qz", "r", "theta", "axis_angle", "tilt")
    MARKER_FIELD_NUMBER: _ClassVar[int]
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    QW_FIELD_NUMBER: _ClassVar[int]
    QX_FIELD_NUMBER: _ClassVar[int]
    QY_FIELD_NUMBER: _ClassVar[int]
    QZ_FIELD_NUMBER: _ClassVar[int]
    R_FIELD_NUMBER: _ClassVar[int]
    THETA_FIELD_NUMBER: _ClassVar[int]
    AXIS_ANGLE_FIELD_NUMBER: _ClassVar[int]
    TILT_FIELD_NUMBER: _ClassVar[int]
    marker: int
    x: float
    y: float
    z: float
    qw: float
    qx: float
    qy: float
    qz: float
    r: float
    theta: float
    axis_angle: float
    tilt: float
    def __init__(self, marker: _Optional[int] = ..., x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ..., qw: _Optional[float] = ..., qx: _Optional[float] = ..., qy: _Optional[float] = ..., qz: _Optional[float] = ..., r: _Optional[float] = ..., theta: _Optional[float] = ..., axis_angle: _Optional[float] = ..., tilt: _Optional[float] = ...) -> None: ...

class GraspOutcome(_message.Message):
    __slots__ = ("timestamp", "grasp_id", "n_markers", "success", "markers")
    TIMESTAMP_FIELD_NUMBER: _ClassVar[int]
    GRASP_ID_FIELD_NUMBER: _ClassVar[int]
    N_MARKERS_FIELD_NUMBER: _ClassVar[int]
    SUCCESS_FIELD_NUMBER: _ClassVar[int]
    MARKERS_FIELD_NUMBER: _ClassVar[int]
    timestamp: _timestamp_pb2.Timestamp
    grasp_id: int
    n_markers: int
    success: bool
    markers: _containers.RepeatedCompositeFieldContainer[HeldMarker]
    def __init__(self, timestamp: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., grasp_id: _Optional[int] = ..., n_markers: _Optional[int] = ..., success: _Optional[bool] = ..., markers: _Optional[_Iterable[_Union[HeldMarker, _Mapping]]] = ...) -> None: ...

class AbortDecision(_message.Message):
    __slots__ = ("timestamp", "grasp_id", "abort_point", "n_abort_points", "probability", "cutoff", "abort")
    TIMESTAMP_FIELD_NUMBER: _ClassVar[int]
    GRASP_ID_FIELD_NUMBER: _ClassVar[int]
    ABORT_POINT_FIELD_NUMBER: _ClassVar[int]
    N_ABORT_POINTS_FIELD_NUMBER: _ClassVar[int]
    PROBABILITY_FIELD_NUMBER: _ClassVar[int]
    CUTOFF_FIELD_NUMBER: _ClassVar[int]
    ABORT_FIELD_NUMBER: _ClassVar[int]
    timestamp: _timestamp_pb2.Timestamp
    grasp_id: int
    abort_point: int
    n_abort_points: int
    probability: float
    cutoff: float
    abort: bool
    def __init__(self, timestamp: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., grasp_id: _Optional[int] = ..., abort_point: _Optional[int] = ..., n_abort_points: _Optional[int] = ..., probability: _Optional[float] = ..., cutoff: _Optional[float] = ..., abort: _Optional[bool] = ...) -> None: ...

class TaskDecision(_message.Message):
    __slots__ = ("timestamp", "grasp_id", "task", "action", "probability", "threshold", "execute", "success", "trial_seed", "duration")
    TIMESTAMP_FIELD_NUMBER: _ClassVar[int]
    GRASP_ID_FIELD_NUMBER: _ClassVar[int]
    TASK_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    PROBABILITY_FIELD_NUMBER: _ClassVar[int]
    THRESHOLD_FIELD_NUMBER: _ClassVar[int]
    EXECUTE_FIELD_NUMBER: _ClassVar[int]
    SUCCESS_FIELD_NUMBER: _ClassVar[int]
    TRIAL_SEED_FIELD_NUMBER: _ClassVar[int]
    DURATION_FIELD_NUMBER: _ClassVar[int]
    timestamp: _timestamp_pb2.Timestamp
    grasp_id: int
    task: str
    action: _containers.RepeatedScalarFieldContainer[float]
    probability: float
    threshold: float
    execute: bool
    success: bool
    trial_seed: int
    duration: float
    def __init__(self, timestamp: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., grasp_id: _Optional[int] = ..., task: _Optional[str] = ..., action: _Optional[_Iterable[float]] = ..., probability: _Optional[float] = ..., threshold: _Optional[float] = ..., execute: _Optional[bool] = ..., success: _Optional[bool] = ..., trial_seed: _Optional[int] = ..., duration: _Optional[float] = ...) -> None: ...

class TaskTrial(_message.Message):
    __slots__ = ("timestamp", "trial_id", "task", "kind", "state", "action", "error", "seed", "success", "source_session", "source_grasp", "predicted", "belief_probability", "release_pose", "final_pose", "judged", "warnings")
    class JudgedEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    class WarningsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    TIMESTAMP_FIELD_NUMBER: _ClassVar[int]
    TRIAL_ID_FIELD_NUMBER: _ClassVar[int]
    TASK_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    SUCCESS_FIELD_NUMBER: _ClassVar[int]
    SOURCE_SESSION_FIELD_NUMBER: _ClassVar[int]
    SOURCE_GRASP_FIELD_NUMBER: _ClassVar[int]
    PREDICTED_FIELD_NUMBER: _ClassVar[int]
    BELIEF_PROBABILITY_FIELD_NUMBER: _ClassVar[int]
    RELEASE_POSE_FIELD_NUMBER: _ClassVar[int]
    FINAL_POSE_FIELD_NUMBER: _ClassVar[int]
    JUDGED_FIELD_NUMBER: _ClassVar[int]
    WARNINGS_FIELD_NUMBER: _ClassVar[int]
    timestamp: _timestamp_pb2.Timestamp
    trial_id: int
    task: str
    kind: str
    state: _containers.RepeatedScalarFieldContainer[float]
    action: _containers.RepeatedScalarFieldContainer[float]
    error: _containers.RepeatedScalarFieldContainer[float]
    seed: int
    success: bool
    source_session: str
    source_grasp: int
    predicted: float
    belief_probability: float
    release_pose: _containers.RepeatedScalarFieldContainer[float]
    final_pose: _containers.RepeatedScalarFieldContainer[float]
    judged: _containers.ScalarMap[str, float]
    warnings: _containers.ScalarMap[str, int]
    def __init__(self, timestamp: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., trial_id: _Optional[int] = ..., task: _Optional[str] = ..., kind: _Optional[str] = ..., state: _Optional[_Iterable[float]] = ..., action: _Optional[_Iterable[float]] = ..., error: _Optional[_Iterable[float]] = ..., seed: _Optional[int] = ..., success: _Optional[bool] = ..., source_session: _Optional[str] = ..., source_grasp: _Optional[int] = ..., predicted: _Optional[float] = ..., belief_probability: _Optional[float] = ..., release_pose: _Optional[_Iterable[float]] = ..., final_pose: _Optional[_Iterable[float]] = ..., judged: _Optional[_Mapping[str, float]] = ..., warnings: _Optional[_Mapping[str, int]] = ...) -> None: ...
