"""The map file of ``grasplog import ros2``: which topics of a bag hold what, in TOML.

The user's words for their robot (``docs/interop.md`` has the full reference)::

    [joints]
    topic = "/joint_states"              # sensor_msgs/msg/JointState
    motor = "gripper_motor"              # channel 0 of the signature
    fingers = ["left_finger", "right_finger"]

    [signature]
    duration = 4.0                       # T: seconds from a grasp's start
    rate = 100.0                         # Hz of the signature grid [default: the source's]

    [grasps]                             # one of: phase_topic, trigger_topic, csv
    phase_topic = "/grasp/phase"
    start = "descend"                    # the phase that starts a grasp

    [outcome]                            # one of: topic, csv
    topic = "/grasp/outcome"             # objects held after the lift

    [camera]                             # optional
    image_topic = "/camera/image/compressed"
    info_topic = "/camera/camera_info"

Parsed with :mod:`tomllib`; every key is checked, an unknown or misspelt one is refused
in one line naming it.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from grasplog.schemas.ground.errors import ConfigError

#: the option a map error is reported against (the CLI shows its flag)
OPTION = "map"

_KEYS = {
    "joints": {"topic", "motor", "fingers"},
    "signature": {"duration", "rate", "max_gap"},
    "grasps": {"phase_topic", "start", "end", "trigger_topic", "csv"},
    "outcome": {"topic", "csv"},
    "camera": {"image_topic", "info_topic"},
}
_REQUIRED = ("joints", "signature", "grasps", "outcome")


@dataclass(frozen=True)
class BagMap:
    """What a map file says; paths (``csv``) are resolved against the map's folder."""

    joint_topic: str
    motor: str
    fingers: tuple[str, ...]
    duration: float  # T, seconds
    rate: float | None  # Hz of the signature grid; None: the source's median rate
    max_gap: float | None  # seconds; None: 3 source periods
    phase_topic: str | None = None
    start_phase: str = "descend"
    end_phase: str | None = None
    trigger_topic: str | None = None
    windows_csv: Path | None = None
    outcome_topic: str | None = None
    outcome_csv: Path | None = None
    image_topic: str | None = None
    info_topic: str | None = None
    source: dict = field(default_factory=dict)  # the map as read, for session.json

    @property
    def joints(self) -> tuple[str, ...]:
        """The source joint names of the signature channels, motor first."""
        return (self.motor, *self.fingers)

    @property
    def channels(self) -> list[str]:
        """grasplog's channel names: ``motor``, ``finger_0`` .. (as simulated sessions)."""
        return ["motor", *(f"finger_{i}" for i in range(len(self.fingers)))]

    def topics(self) -> list[str]:
        """Every bag topic the map reads."""
        named = (
            self.joint_topic,
            self.phase_topic,
            self.trigger_topic,
            self.outcome_topic,
            self.image_topic,
            self.info_topic,
        )
        return [t for t in named if t]


def _bad(problem: str) -> ConfigError:
    return ConfigError(OPTION, problem)


def _text(table: dict, section: str, key: str, required: bool = False) -> str | None:
    value = table.get(key)
    if value is None:
        if required:
            raise _bad(f"needs [{section}] {key}")
        return None
    if not isinstance(value, str) or not value:
        raise _bad(f"[{section}] {key} must be a non-empty string (got {value!r})")
    return value


def _number(table: dict, section: str, key: str, required: bool = False) -> float | None:
    value = table.get(key)
    if value is None:
        if required:
            raise _bad(f"needs [{section}] {key}")
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise _bad(f"[{section}] {key} must be a positive number (got {value!r})")
    if not value < 1e5:
        raise _bad(f"[{section}] {key} {value} is absurd")
    return float(value)


def _one_of(table: dict, section: str, keys: tuple[str, ...]) -> str:
    given = [k for k in keys if k in table]
    if len(given) != 1:
        raise _bad(f"[{section}] needs exactly one of {', '.join(keys)} (got {given or 'none'})")
    return given[0]


def parse_map(text: str, folder: Path = Path(".")) -> BagMap:
    """A :class:`BagMap` from the TOML ``text``; ``csv`` paths are relative to ``folder``.

    Raises
    ------
    ConfigError
        Not TOML, a section or key missing or unknown, a value of the wrong type.
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise _bad(f"is not valid TOML ({e})") from e
    unknown = sorted(set(doc) - set(_KEYS))
    if unknown:
        raise _bad(f"has an unknown section [{unknown[0]}]; sections are {', '.join(_KEYS)}")
    for section in _REQUIRED:
        if not isinstance(doc.get(section), dict):
            raise _bad(f"needs a [{section}] section")
    for section, table in doc.items():
        if not isinstance(table, dict):
            raise _bad(f"{section} must be a [{section}] section")
        extra = sorted(set(table) - _KEYS[section])
        if extra:
            raise _bad(
                f"[{section}] has an unknown key {extra[0]!r}; it takes "
                + ", ".join(sorted(_KEYS[section]))
            )
    joints, sig, grasps, outcome = (doc[s] for s in _REQUIRED)
    camera = doc.get("camera", {})
    fingers = joints.get("fingers")
    if (
        not isinstance(fingers, list)
        or not fingers
        or not all(isinstance(f, str) and f for f in fingers)
    ):
        raise _bad(f"[joints] fingers must be a list of joint names (got {fingers!r})")
    motor = _text(joints, "joints", "motor", required=True)
    if len({motor, *fingers}) != 1 + len(fingers):
        raise _bad("[joints] names a joint twice")
    window = _one_of(grasps, "grasps", ("phase_topic", "trigger_topic", "csv"))
    if window != "phase_topic" and ("start" in grasps or "end" in grasps):
        raise _bad("[grasps] start and end name phases: they need phase_topic")
    label = _one_of(outcome, "outcome", ("topic", "csv"))
    if bool(camera.get("image_topic")) != bool(camera.get("info_topic")) and camera.get(
        "info_topic"
    ):
        raise _bad("[camera] info_topic needs an image_topic")

    def path(table: dict, section: str) -> Path | None:
        name = _text(table, section, "csv")
        return None if name is None else (Path(folder) / name)

    return BagMap(
        joint_topic=_text(joints, "joints", "topic", required=True),
        motor=motor,
        fingers=tuple(fingers),
        duration=_number(sig, "signature", "duration", required=True),
        rate=_number(sig, "signature", "rate"),
        max_gap=_number(sig, "signature", "max_gap"),
        phase_topic=_text(grasps, "grasps", "phase_topic") if window == "phase_topic" else None,
        start_phase=(_text(grasps, "grasps", "start") or "descend").lower(),
        end_phase=(_text(grasps, "grasps", "end") or "").lower() or None,
        trigger_topic=_text(grasps, "grasps", "trigger_topic"),
        windows_csv=path(grasps, "grasps"),
        outcome_topic=_text(outcome, "outcome", "topic") if label == "topic" else None,
        outcome_csv=path(outcome, "outcome"),
        image_topic=_text(camera, "camera", "image_topic"),
        info_topic=_text(camera, "camera", "info_topic"),
        source=doc,
    )


def load_map(path: Path) -> BagMap:
    """:func:`parse_map` of the file ``path``; one line if it cannot be read."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise _bad(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise _bad(f"{path}: cannot be read ({e})") from None
    return parse_map(text, path.parent)
