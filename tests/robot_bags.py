"""Hand-written ROS 2 bags of a two-finger gripper, made with rosbags' own writer (not
grasplog's exporter): another joint order, extra joints, 250 Hz with jitter in the stamps.

Each grasp closes the motor along ``q_m(t) = A (1 - cos(pi t / C))`` for ``t < C`` (then
holds); each finger follows ``q_f = g q_m`` with a gain ``g`` drawn around a value that
depends on the objects held (a finger stops earliest on one object, closes
further on none), so the outcome is in the signature, the more so as the hand closes.
``q_m'' <= A (pi / C)^2`` bounds every channel's second derivative (``g < 1``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

AMPLITUDE, CLOSE = 0.6, 0.5  # rad, s
MAX_SECOND_DERIVATIVE = AMPLITUDE * (np.pi / CLOSE) ** 2
RATE = 250.0
GRASP_LENGTH, SPACING = 0.8, 1.5  # s: a grasp's phase window, and start to start
T0 = 1_800_000_000  # s of ROS time of the first grasp
DURATION = 0.6  # T of the map, s
JOINT_ORDER = ["arm_lift", "right_finger", "gripper_motor", "left_finger", "wrist_roll"]
GAIN = {0: 0.8, 1: 0.55, 2: 0.7}

MAP = """
[joints]
topic = "/robot/joint_states"
motor = "gripper_motor"
fingers = ["left_finger", "right_finger"]

[signature]
duration = 0.6
rate = 100.0

[grasps]
phase_topic = "/gripper/phase"
start = "grasp_start"
end = "grasp_end"

[outcome]
topic = "/gripper/objects_held"

[camera]
image_topic = "/wrist_cam/image_raw"
info_topic = "/wrist_cam/camera_info"
"""


def grasp_start_ns(i: int) -> int:
    """ROS time of grasp ``i``'s start (its joint stamps count from it)."""
    return T0 * 10**9 + int(round(i * SPACING * 1e9))


def motor(t: np.ndarray) -> np.ndarray:
    tc = np.clip(t, 0.0, CLOSE)
    return AMPLITUDE * (1.0 - np.cos(np.pi * tc / CLOSE))


@dataclass
class Faults:
    """What to break in a bag (each leaves the other grasps intact)."""

    gap_in: int | None = None  # this grasp loses 60 ms of joint samples
    unlabelled: int | None = None  # no outcome message for this grasp
    swapped: int = 0  # pairs of consecutive joint messages written in the wrong order
    lacking_joint: int = 0  # joint messages (of grasp 0) without left_finger
    no_metadata: bool = False  # the bag is still being written (no metadata.yaml)


@dataclass
class RobotBag:
    path: Path
    held: list[int]  # objects held per grasp
    gains: np.ndarray  # (K, 2) left, right finger gains
    stamps: list[np.ndarray] = field(default_factory=list)  # per grasp, s from its start


def write_robot_bag(
    path: Path, grasps: int, seed: int = 0, faults: Faults | None = None, storage: str = "mcap"
):
    """Write the bag (``storage``: ``mcap`` or ``sqlite3``); returns its :class:`RobotBag`
    (the truth to compare against).  Besides the mapped topics it has ``/gripper/go``
    (``std_msgs/msg/Empty`` at each grasp's start, for trigger windows)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    faults = faults or Faults()
    rng = np.random.default_rng(seed)
    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    held = rng.choice([0, 1, 2], size=grasps, p=[0.3, 0.5, 0.2]).tolist()
    gains = np.array([[GAIN[h] + rng.normal(0, 0.05) for _ in range(2)] for h in held])
    bag = RobotBag(Path(path), held, gains)

    def header(ns: int, frame: str = "base"):
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id=frame,
        )

    messages = []  # (bag time ns, topic, msgtype, message)
    info = T["sensor_msgs/msg/CameraInfo"](
        header=header(T0 * 10**9, "wrist_cam"), height=6, width=8, distortion_model="plumb_bob",
        d=np.zeros(5), k=np.array([10.0, 0, 4, 0, 10.0, 3, 0, 0, 1]), r=np.eye(3).ravel(),
        p=np.zeros(12), binning_x=0, binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )  # fmt: skip
    messages.append((T0 * 10**9, "/wrist_cam/camera_info", "sensor_msgs/msg/CameraInfo", info))
    for i in range(grasps):
        start = grasp_start_ns(i)
        n = int(round((GRASP_LENGTH + 0.2) * RATE))
        t = (np.arange(n) - 10) / RATE + rng.uniform(-0.4e-3, 0.4e-3, n)  # 40 ms lead, jitter
        if faults.gap_in == i:
            t = t[(t < 0.3) | (t > 0.36)]
        bag.stamps.append(t)
        for k, tk in enumerate(t):
            ns = start + int(round(tk * 1e9))
            q_m = motor(np.array([tk]))[0]
            values = {
                "arm_lift": 0.1 * tk,
                "right_finger": gains[i, 1] * q_m,
                "gripper_motor": q_m,
                "left_finger": gains[i, 0] * q_m,
                "wrist_roll": -0.2,
            }
            names = list(JOINT_ORDER)
            if i == 0 and k < faults.lacking_joint:
                names.remove("left_finger")
            msg = T["sensor_msgs/msg/JointState"](
                header=header(ns),
                name=names,
                position=np.array([values[j] for j in names]),
                velocity=np.zeros(len(names)),
                effort=np.full(len(names), 0.3),
            )
            messages.append((ns, "/robot/joint_states", "sensor_msgs/msg/JointState", msg))
        messages.append((start, "/gripper/go", "std_msgs/msg/Empty", T["std_msgs/msg/Empty"]()))
        for name, at in (("grasp_start", 0.0), ("grasp_end", GRASP_LENGTH)):
            ns = start + int(at * 1e9)
            messages.append(
                (ns, "/gripper/phase", "std_msgs/msg/String", T["std_msgs/msg/String"](data=name))
            )
        if faults.unlabelled != i:
            ns = start + int((GRASP_LENGTH + 0.1) * 1e9)
            msg = T["std_msgs/msg/Int32"](data=held[i])
            messages.append((ns, "/gripper/objects_held", "std_msgs/msg/Int32", msg))
        ns = start + int((GRASP_LENGTH - 0.1) * 1e9)
        pixels = np.full((6, 8, 3), 40 * held[i], dtype=np.uint8).ravel()
        image = T["sensor_msgs/msg/Image"](
            header=header(ns, "wrist_cam"), height=6, width=8, encoding="rgb8", is_bigendian=0,
            step=24, data=pixels,
        )  # fmt: skip
        messages.append((ns, "/wrist_cam/image_raw", "sensor_msgs/msg/Image", image))
    messages.sort(key=lambda m: m[0])
    if faults.swapped:  # the recorder received some joint messages late: bag order differs
        joint = [j for j, m in enumerate(messages) if m[1] == "/robot/joint_states"]
        for j in joint[50 : 50 + 4 * faults.swapped : 4]:
            nxt = joint[joint.index(j) + 1]
            messages[j], messages[nxt] = messages[nxt], messages[j]
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {}
        for _, topic, msgtype, _ in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
        received = 0
        for ns, topic, msgtype, msg in messages:
            # the bag's (receive) time: 1 ms after the stamp, in the order received
            received = max(received + 1, ns + 10**6)
            writer.write(conns[topic], received, store.serialize_cdr(msg, msgtype))
    if faults.no_metadata:
        (Path(path) / "metadata.yaml").unlink()
    return bag
