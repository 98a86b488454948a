"""Colours and series names of ``grasplog view``: one colour per concept across all panels."""

from __future__ import annotations

CHANNEL_COLOURS = {
    "motor": (148, 103, 189),  # purple: readable on the viewer's dark and light themes
    "finger_0": (31, 119, 180),
    "finger_1": (255, 127, 14),
    "finger_2": (44, 160, 44),
    "finger_3": (214, 39, 40),
}
OTHER_CHANNEL_COLOUR = (200, 200, 200)
P_COLOUR = (66, 135, 245)
CUTOFF_COLOUR = (250, 160, 30)
ABORT_COLOUR = (235, 40, 40)
TRUTH_COLOUR = (40, 220, 90)
VISION_COLOUR = (240, 60, 220)
MARKER_COLOUR = (242, 224, 20)
HAND_COLOUR = (150, 152, 160)
BIN_COLOUR = (64, 82, 115)
AXES_COLOUR = (150, 150, 150)
CALIBRATION_SCALE = 100.0  # calibration plot units: percent
RULE_COLOURS = {"belief": P_COLOUR, "most_likely": CUTOFF_COLOUR}


def channel_colours(channels: list[str]) -> list[tuple[int, int, int]]:
    """The colour of each encoder channel, in order."""
    return [CHANNEL_COLOURS.get(c, OTHER_CHANNEL_COLOUR) for c in channels]


def channel_name(channel: str) -> str:
    """A channel as the legends write it: ``finger 0``."""
    return channel.replace("_", " ")
