"""The planar in-hand state of a held marker and the error of a state-parameterised action.

Post-grasp paper (Paolini et al.), Sec. II-B: an action ``a_p`` is designed for a marker
believed to be at in-hand state ``p``; its outcome depends on how the true state ``x``
differs from ``p``. The state here is ``x = (x_palm, y_palm, theta)``: the marker centre
in the palm plane (metres) and the direction of its axis in that plane (radians, period
pi because both ends of the marker are alike). The paper's Fig. 2 uses ``(r, theta)``;
this state holds the same information plus where along its axis the marker sits, which
sets the release height of every task.

The action error ``e = x - p`` is taken in the frame of the *believed* marker, i.e. the
pose of the true marker seen from where the action thinks it is (a difference on SE(2),
not of coordinates)::

    e_axial   = (c_x - c_p) . u(theta_p)      u = (cos, sin): along the believed axis
    e_lateral = (c_x - c_p) . v(theta_p)      v = (-sin, cos): across it
    e_tilt    = wrap(theta_x - theta_p)       into [-pi/2, pi/2)

This is what the task physics responds to (:func:`grasplog.recorder.tasks.release_errors`: the
action turns ``u(theta_p)`` to point down, so ``e_axial`` is a lower release and
``e_lateral`` a sideways shift), and it makes ``phi`` a function of ``e`` alone, as the
paper assumes. When ``theta_p = 0`` it equals the coordinate difference.

Pure numpy; vectorised over leading dimensions.
"""

from __future__ import annotations

import math

import numpy as np

#: The held-marker test (abort paper, Sec. VI-B: the markers counted in the hand), in the
#: palm frame: a marker lifted out of the bin counts as held when it is this close to the
#: palm axis (metres)...
HOLD_RADIUS = 0.12
#: ...and at most this far below the palm face (among the fingers)...
HOLD_DEPTH = 0.13
#: ...or, at the other end, resting on the back of the hand (carried out; the camera sees it)
HOLD_BACK = -0.08


def in_hold(p_palm) -> bool:
    """Whether a lifted marker whose centre is at ``p_palm`` (palm frame, metres) is held:
    the one test of the simulator's count and of every check made from the files."""
    return math.hypot(p_palm[0], p_palm[1]) <= HOLD_RADIUS and HOLD_BACK < p_palm[2] < HOLD_DEPTH


STATE_NAMES = ("x_palm", "y_palm", "theta")
STATE_UNITS = ("m", "m", "rad")
ERROR_NAMES = ("axial", "lateral", "tilt")
AXIS_PERIOD = np.pi


def wrap_axis(angle_difference: np.ndarray) -> np.ndarray:
    """Wrap axis-angle differences (period pi) into ``[-pi/2, pi/2)``."""
    return (np.asarray(angle_difference, dtype=float) + np.pi / 2) % np.pi - np.pi / 2


def action_error(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Error ``e = (axial, lateral, tilt)`` of the true state ``x`` seen from the action ``p``.

    Parameters
    ----------
    x, p : array, shape (..., 3)
        True and believed states ``(x_palm, y_palm, theta)``; broadcast against each other.

    Returns
    -------
    array, shape (..., 3)
        Metres, metres, radians in ``[-pi/2, pi/2)`` (see the module notes).
    """
    x, p = np.asarray(x, dtype=float), np.asarray(p, dtype=float)
    dx, dy = x[..., 0] - p[..., 0], x[..., 1] - p[..., 1]
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    return np.stack([dx * c + dy * s, -dx * s + dy * c, wrap_axis(x[..., 2] - p[..., 2])], -1)


def action_for_error(x: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The action ``p`` whose error for true state ``x`` is ``e``: the inverse of
    :func:`action_error` (``action_error(x, action_for_error(x, e)) == e`` for
    ``e_tilt`` in ``[-pi/2, pi/2)``); ``theta_p`` is returned in ``[0, pi)``."""
    x, e = np.asarray(x, dtype=float), np.asarray(e, dtype=float)
    theta = (x[..., 2] - e[..., 2]) % AXIS_PERIOD  # canonical: u(theta_p) defines the error
    c, s = np.cos(theta), np.sin(theta)
    px = x[..., 0] - (e[..., 0] * c - e[..., 1] * s)
    py = x[..., 1] - (e[..., 0] * s + e[..., 1] * c)
    return np.stack([px, py, theta], -1)


def perpendicular_offset(x: np.ndarray) -> np.ndarray:
    """The paper's ``r`` (Fig. 2): signed distance of the marker axis from the palm centre.

    ``r = c . v(theta)``; with ``theta`` in ``[0, pi)`` the sign says on which side of the
    palm centre the axis passes.
    """
    x = np.asarray(x, dtype=float)
    return -x[..., 0] * np.sin(x[..., 2]) + x[..., 1] * np.cos(x[..., 2])
