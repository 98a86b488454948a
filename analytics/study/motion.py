"""Which scene parameters are the robot's motion, and the ranges a study searches them in.

The abort paper's next step is "to learn an optimal singulating policy from a small
parametrized set" (abort paper, Sec. VII): the set here is the blind grasp state machine
of :mod:`grasplog.recorder.grasp` -- how deep the palm goes, how far the motor closes and
how long each phase lasts.  Everything else in :class:`SceneParams` is the world (the
markers, the bin, the noise, the camera, the encoder) and stays what the scene version
says: a study that changed it would compare worlds, not motions.

Light on purpose (the standard library and :mod:`grasplog.recorder.config` only), so
``grasplog study --help`` imports nothing heavy.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from grasplog.recorder.config import SceneParams
from grasplog.schemas.ground.errors import ConfigError

#: the motion fields of SceneParams and the limits a study may search them within
#: (low, high, unit): the palm stays inside the bin above its floor, the motor target
#: inside what the position actuator drives (its joint stops at 2.0 rad; beyond, it
#: squeezes against the stop), and each phase takes between 0.1 s and 3 s
MOTION_LIMITS: dict[str, tuple[float, float, str]] = {
    "palm_depth": (0.04, 0.20, "m"),
    "close_angle": (0.3, 2.5, "rad"),
    "t_descend": (0.1, 3.0, "s"),
    "t_close": (0.1, 3.0, "s"),
    "t_lift": (0.1, 3.0, "s"),
    "t_present": (0.1, 3.0, "s"),
    "t_still": (0.1, 3.0, "s"),
}

#: the ranges of the issue's example, the default of ``grasplog study --params``
DEFAULT_PARAMS = "palm_depth=0.10:0.14,close_angle=1.5:2.2,t_close=0.6:1.4"


@dataclass(frozen=True)
class ParamRange:
    """One motion parameter searched uniformly in ``[low, high]``."""

    name: str
    low: float
    high: float

    def __post_init__(self) -> None:
        check_motion_field(self.name)
        lo, hi, unit = MOTION_LIMITS[self.name]
        if not (math.isfinite(self.low) and math.isfinite(self.high)) or self.low >= self.high:
            raise ConfigError(
                "params", f"{self.name}: the range needs low < high (got {self.low}:{self.high})"
            )
        if self.low < lo or self.high > hi:
            raise ConfigError(
                "params",
                f"{self.name}: {self.low}:{self.high} leaves its limits {lo}:{hi} {unit}",
            )

    def spec(self) -> str:
        return f"{self.name}={self.low:g}:{self.high:g}"


def world_fields() -> tuple[str, ...]:
    """The fields of :class:`SceneParams` that are the world, not the motion."""
    return tuple(f.name for f in dataclasses.fields(SceneParams) if f.name not in MOTION_LIMITS)


def check_motion_field(name: str) -> None:
    """Refuse (one line) a name that is not a motion parameter of :class:`SceneParams`."""
    motion = ", ".join(MOTION_LIMITS)
    if name in world_fields():
        raise ConfigError(
            "params",
            f"{name} is part of the world (markers, bin, noise, camera, encoder), which the "
            f"scene version fixes; a study varies the grasp motion only: {motion}",
        )
    if name not in MOTION_LIMITS:
        raise ConfigError("params", f"{name!r} is not a scene parameter; the motion is: {motion}")


def parse_params(text: str) -> tuple[ParamRange, ...]:
    """``"palm_depth=0.10:0.14,t_close=0.6:1.4"`` -> the checked ranges, in the given order."""
    ranges: list[ParamRange] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        name, eq, span = part.partition("=")
        low, colon, high = span.partition(":")
        name = name.strip()
        if name and not eq:
            check_motion_field(name)  # a world parameter is refused before the syntax
        try:
            if not (eq and colon):
                raise ValueError
            rng = (float(low), float(high))
        except ValueError:
            raise ConfigError(
                "params", f"takes NAME=LOW:HIGH,... such as {DEFAULT_PARAMS} (got {part!r})"
            ) from None
        ranges.append(ParamRange(name, *rng))
    if not ranges:
        raise ConfigError("params", f"needs at least one NAME=LOW:HIGH, e.g. {DEFAULT_PARAMS}")
    names = [r.name for r in ranges]
    if len(set(names)) != len(names):
        raise ConfigError("params", f"names a parameter twice ({', '.join(names)})")
    return tuple(ranges)


def motion_of(scene: SceneParams, names) -> dict[str, float]:
    """The values of the motion parameters ``names`` in ``scene``."""
    return {n: float(getattr(scene, n)) for n in names}


def with_motion(world: SceneParams, motion: dict[str, float]) -> SceneParams:
    """``world`` with the motion parameters of ``motion`` (checked to be motion only)."""
    for name in motion:
        check_motion_field(name)
    return dataclasses.replace(world, **motion)
