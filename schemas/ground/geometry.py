"""Rigid-body helpers and the scene's fixed sizes, read once from the MJCF models.

Poses are ``(x, y, z, qw, qx, qy, qz)`` and quaternions ``(w, x, y, z)``, as MuJoCo
writes them.  The marker and bin sizes have one home, :func:`marker_geometry`,
:func:`task_marker_geometry` and :func:`bin_geometry`, which read them from the MJCF
models in ``schemas/ground/assets/`` (no MuJoCo needed): the simulator, the vision system and the view all take them from here.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose a * b for poses (x, y, z, qw, qx, qy, qz): b expressed in a's frame."""
    wa, va = a[3], a[4:]
    wb, vb = b[3], b[4:]
    q = np.concatenate([[wa * wb - va @ vb], wa * vb + wb * va + np.cross(va, vb)])
    return np.concatenate([a[:3] + quat_to_matrix(a[3:]) @ b[:3], q])


# -- the scene's fixed sizes, read from the MJCF models ---------------------------------
#: the MuJoCo models of the hand, the bin scene and the task stations
#: (data of this package, so every layer reads them from beneath it)
ASSETS = Path(__file__).resolve().parent / "assets"
SCENE_XML = ASSETS / "scene.xml"
HAND_XML = ASSETS / "p2_hand.xml"
TASKS_XML = ASSETS / "tasks.xml"


def _mm(value: float) -> float:
    """A size read from the MJCF, rounded to the micrometre it is written in."""
    return round(float(value), 6)


@dataclass(frozen=True)
class MarkerGeometry:
    """The highlighter marker: radius and half-length of its cylinder part (metres).

    The bin marker is a capsule (``scene.xml``, class ``marker``); the task marker a
    flat-ended cylinder of the same envelope (``tasks.xml``, class ``task_marker``).
    """

    radius: float
    half_length: float  # of the cylinder between the two caps

    @property
    def diameter(self) -> float:
        return _mm(2 * self.radius)

    @property
    def length(self) -> float:
        """End to end, caps included."""
        return _mm(2 * (self.half_length + self.radius))


@dataclass(frozen=True)
class TaskMarkerGeometry:
    """The task marker of ``tasks.xml``: a flat-ended cylinder (metres)."""

    radius: float
    half_length: float  # half the marker's length, end to end


@dataclass(frozen=True)
class BinGeometry:
    """The square bin of ``scene.xml`` (metres, world frame, bin centred on the origin)."""

    half_inner: float  # half the inner side
    floor_top: float  # height of the floor's top face
    wall_top: float  # height of the walls' top


def _geom_of(root: ET.Element, xpath: str) -> ET.Element:
    geom = root.find(xpath)
    if geom is None:
        raise ValueError(f"no {xpath} in the MJCF")
    return geom


def _floats(geom: ET.Element, key: str) -> list[float]:
    return [float(v) for v in geom.attrib[key].split()]


def _radius_half_length(xml: Path, default_class: str) -> tuple[float, float]:
    """Radius and half length, metres, of the capsule or cylinder geom of a default class."""
    geom = _geom_of(ET.parse(xml).getroot(), f".//default[@class='{default_class}']/geom")
    radius, half = _floats(geom, "size")
    return _mm(radius), _mm(half)


@functools.cache
def marker_geometry() -> MarkerGeometry:
    """The bin marker of ``scene.xml``."""
    return MarkerGeometry(*_radius_half_length(SCENE_XML, "marker"))


@functools.cache
def task_marker_geometry() -> TaskMarkerGeometry:
    """The task marker of ``tasks.xml`` (class ``task_marker``)."""
    return TaskMarkerGeometry(*_radius_half_length(TASKS_XML, "task_marker"))


@functools.cache
def bin_geometry() -> BinGeometry:
    """The bin of ``scene.xml``: inner half side, floor top and wall top."""
    root = ET.parse(SCENE_XML).getroot()
    floor = _geom_of(root, ".//geom[@name='bin_floor']")
    wall = _geom_of(root, ".//geom[@name='bin_wall_px']")
    wall_x, _, wall_z = _floats(wall, "pos")
    wall_half_x, _, wall_half_z = _floats(wall, "size")
    floor_z = _floats(floor, "pos")[2] + _floats(floor, "size")[2]
    return BinGeometry(
        half_inner=_mm(wall_x - wall_half_x),
        floor_top=_mm(floor_z),
        wall_top=_mm(wall_z + wall_half_z),
    )
