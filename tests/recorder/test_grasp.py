"""Grasps are deterministic functions of (seed, grasp id) and observe what they should."""

from __future__ import annotations

import numpy as np
import pytest
from grasplog.recorder.config import SceneParams
from grasplog.recorder.grasp import GraspSimulator
from grasplog.recorder.scene import settle_bin_pool

PARAMS = SceneParams(bin_pool=2)


@pytest.fixture(scope="module")
def pool():
    return settle_bin_pool(PARAMS, seed=11)


def test_same_seed_gives_identical_outcomes_and_signatures(pool):
    a = GraspSimulator(PARAMS, 11, pool)
    b = GraspSimulator(PARAMS, 11, pool)
    for gid in (0, 1):
        ta, tb = a.run(gid), b.run(gid)
        np.testing.assert_array_equal(ta.position, tb.position)
        np.testing.assert_array_equal(ta.image, tb.image)
        assert ta.n_held == tb.n_held
    # order does not matter: grasp 1 alone equals grasp 1 after grasp 0
    c = GraspSimulator(PARAMS, 11, pool)
    np.testing.assert_array_equal(c.run(1).position, b.run(1).position)


def test_different_grasps_differ(pool):
    sim = GraspSimulator(PARAMS, 11, pool)
    assert not np.array_equal(sim.run(0).position, sim.run(2).position)


def test_trace_shapes_and_encoder_quantisation(pool):
    sim = GraspSimulator(PARAMS, 11, pool)
    tr = sim.run(0)
    n = int(round(PARAMS.total_duration * PARAMS.encoder_rate))
    assert tr.position.shape == (n, 5)
    assert tr.hand_pose.shape == (n, 7)
    res = 2 * np.pi / 2**PARAMS.encoder_resolution_bits
    np.testing.assert_allclose(tr.position / res, np.round(tr.position / res), atol=1e-6)
    assert tr.image.shape == (PARAMS.image_height, PARAMS.image_width, 3)
    # the motor closes to the commanded angle; fingers start open (perpendicular to palm)
    assert tr.position[0, 0] == pytest.approx(0.0, abs=0.02)
    assert tr.position[-1, 0] == pytest.approx(PARAMS.close_angle, abs=0.15)
    assert np.all(np.abs(tr.position[0, 1:]) < 0.05)


def test_held_markers_are_posed_in_the_palm_frame(pool):
    sim = GraspSimulator(PARAMS, 11, pool)
    for gid in range(8):
        tr = sim.run(gid)
        for h in tr.held:
            assert h.r == pytest.approx(np.hypot(*h.position[:2]))
            assert 0 <= h.axis_angle < np.pi
            assert -0.02 < h.position[2] < 0.13  # below the palm face, among the fingers
            assert np.linalg.norm(h.quaternion) == pytest.approx(1.0)
