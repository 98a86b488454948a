"""Arithmetic for the simulation's inputs that gives the same bits on every CPU.

MuJoCo amplifies a difference in the last bit of a control target into another grasp
(contact is chaotic), so every number that goes *into* the simulation -- the arm's path,
the bin's symmetries, the markers' drop poses, the task stations -- is computed here.

numpy picks its kernels by the CPU it runs on: ``s**3`` and ``np.cos`` go to SVML on
AVX-512 machines and to the C library elsewhere, and ``@`` to the OpenBLAS kernel of
the CPU (measured: a scene-version-2 grasp recorded on one machine and re-simulated on
an AVX2 machine under the same MuJoCo differed in 65% of its encoder samples, from a
wrist height 3e-17 m off at t = 0.47 s).  Element-wise ``+ - * /`` and ``sqrt`` are
correctly rounded by IEEE 754 on any lane width, so these functions use only them, and
Python's :mod:`math` (one scalar C library call, the same on any x86-64 machine with
FMA) for the few angles.  They take and return numpy arrays like the code they replace.
"""

from __future__ import annotations

import math

import numpy as np


def min_jerk(s: np.ndarray | float) -> np.ndarray:
    """The minimum-jerk profile 10 s^3 - 15 s^4 + 6 s^5 of ``s`` clipped to [0, 1].

    Written as ``s*s*s*(10 - 15*s + 6*s*s)``: products, not ``np.power``.
    """
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * (s * s))


def quat_z(angle: float) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a turn by ``angle`` radians about z."""
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def quat_x(angle: float) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a turn by ``angle`` radians about x."""
    return np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])


#: (cos, sin) of k quarter turns, exactly
QUARTER_TURNS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))

#: the quaternion of k quarter turns about z: components 0, +-1 and sqrt(1/2), exactly
QUARTER_TURN_QUATS = (
    np.array([1.0, 0.0, 0.0, 0.0]),
    np.array([math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]),
    np.array([0.0, 0.0, 0.0, 1.0]),
    np.array([-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]),
)


def rotate_xy_quarter_turns(xy: np.ndarray, turns: int) -> np.ndarray:
    """Points ``xy`` (N, 2) turned by ``turns`` quarter turns about the origin (exact)."""
    c, s = QUARTER_TURNS[turns % 4]
    x, y = xy[:, 0], xy[:, 1]
    return np.stack([c * x - s * y, s * x + c * y], axis=1)


def in_frame(rot: np.ndarray, origin: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``rot.T @ (p - origin)``: world point ``p`` in the frame whose axes are the columns
    of ``rot`` (3x3) and whose origin is ``origin``, summed in a fixed order."""
    v = np.asarray(p, dtype=float) - origin
    return rot[0] * v[0] + rot[1] * v[1] + rot[2] * v[2]


def rot_in_frame(rot: np.ndarray, mat: np.ndarray) -> np.ndarray:
    """``rot.T @ mat`` (3x3 each), summed in a fixed order."""
    return (
        rot[0][:, None] * mat[0][None, :]
        + rot[1][:, None] * mat[1][None, :]
        + rot[2][:, None] * mat[2][None, :]
    )
