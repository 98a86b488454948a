"""The one home of the bootstrap interval and the calibration error (schemas/ground/stats.py)."""

from __future__ import annotations

import math

import numpy as np
from grasplog.analytics.postgrasp.calibration import calibration_table
from grasplog.replay.information import expected_calibration_error
from grasplog.schemas.ground.stats import percentile_interval


def test_the_interval_takes_order_statistics_and_keeps_an_infinite_bound():
    boot = np.arange(1, 1001, dtype=float)
    assert percentile_interval(boot) == (25.0, 976.0)  # no interpolation, outward
    boot[-30:] = np.inf  # 3% of resamples without a success
    lo, hi = percentile_interval(boot)
    assert lo == 25.0 and math.isinf(hi)


def test_both_layers_compute_the_same_ece_as_its_definition():
    rng = np.random.default_rng(3)
    p = rng.random(400)
    p[:4] = [0.0, 1.0, 0.5, 0.9999]
    y = rng.random(400) < p**2  # miscalibrated on purpose
    edges = np.linspace(0, 1, 11)
    which = np.clip(np.searchsorted(edges, p, side="right") - 1, 0, 9)
    by_hand = sum(
        (which == b).sum() / p.size * abs(y[which == b].mean() - p[which == b].mean())
        for b in range(10)
        if (which == b).any()
    )
    assert math.isclose(expected_calibration_error(p, y), by_hand, rel_tol=1e-12)
    assert math.isclose(calibration_table(p, y, 10).ece, by_hand, rel_tol=1e-12)
    assert by_hand > 0.05  # the miscalibration is seen
