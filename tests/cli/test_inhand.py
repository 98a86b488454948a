"""The in-hand state and the action error (grasplog/inhand.py)."""

from __future__ import annotations

import numpy as np
from grasplog.schemas.ground.inhand import (
    action_error,
    action_for_error,
    perpendicular_offset,
    wrap_axis,
)


def test_action_error_is_the_true_marker_seen_from_the_believed_one():
    p = np.array([0.01, 0.0, np.pi / 2])  # believed axis along palm y
    x = np.array([0.01, 0.004, np.pi / 2 + 0.1])  # 4 mm further along that axis, turned
    np.testing.assert_allclose(action_error(x, p), [0.004, 0.0, 0.1], atol=1e-12)
    x = np.array([0.007, 0.0, np.pi / 2])  # 3 mm to the -x side: across the axis
    np.testing.assert_allclose(action_error(x, p), [0.0, 0.003, 0.0], atol=1e-12)
    # with theta_p = 0 it is the coordinate difference
    np.testing.assert_allclose(
        action_error(np.array([0.002, -0.001, 0.2]), np.zeros(3)), [0.002, -0.001, 0.2]
    )


def test_action_for_error_inverts_action_error_across_the_axis_wrap():
    rng = np.random.default_rng(0)
    x = np.c_[rng.normal(0, 0.02, (500, 2)), rng.uniform(0, np.pi, 500)]
    e = rng.uniform(-1, 1, (500, 3)) * [0.02, 0.01, 1.5]
    p = action_for_error(x, e)
    assert np.all((p[:, 2] >= 0) & (p[:, 2] < np.pi))
    np.testing.assert_allclose(action_error(x, p), e, atol=1e-12)


def test_wrap_and_perpendicular_offset():
    assert np.all(np.abs(wrap_axis(np.linspace(-7, 7, 50))) <= np.pi / 2)
    # an axis along palm x passing 5 mm above the palm centre
    assert perpendicular_offset(np.array([0.03, 0.005, 0.0])) == np.float64(0.005)
