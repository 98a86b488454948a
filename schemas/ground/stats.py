"""Two statistics every layer above uses: the percentile bootstrap interval and the expected
calibration error. Pure numpy.

- :func:`percentile_interval`: the 95% percentile interval of bootstrap resamples, taken
  without interpolation (the 2.5% quantile rounded down, the 97.5% one rounded up), so that
  resamples with an infinite value (a resample without a success gives tau = inf) keep the
  bound infinite instead of turning it into NaN.
- :func:`expected_calibration_error`: ``sum_b n_b / N |rate_b - mean_b|`` over bins of the
  predicted probability (Naeini et al. 2015), the last bin closed on the right.
"""

from __future__ import annotations

import numpy as np


def percentile_interval(boot, level: float = 0.95) -> tuple[float, float]:
    """The ``level`` percentile interval of the bootstrap values ``boot`` (no interpolation)."""
    boot = np.asarray(boot, dtype=float)
    tail = (1.0 - level) / 2.0
    lo = float(np.quantile(boot, tail, method="lower"))
    hi = float(np.quantile(boot, 1.0 - tail, method="higher"))
    return lo, hi


def calibration_bins(p: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """The bin of each probability in ``p`` for increasing ``edges`` (last bin closed)."""
    return np.clip(np.searchsorted(edges, p, side="right") - 1, 0, len(edges) - 2)


def expected_calibration_error(p, success, edges) -> float:
    """ECE of probabilities ``p`` against outcomes ``success`` over the bins ``edges``
    (NaN when there is no prediction)."""
    p = np.asarray(p, dtype=float)
    y = np.asarray(success, dtype=float)
    if p.size == 0:
        return float("nan")
    edges = np.asarray(edges, dtype=float)
    which = calibration_bins(p, edges)
    nb = len(edges) - 1
    gap = np.abs(np.bincount(which, p, nb) - np.bincount(which, y, nb))
    return float(gap.sum() / p.size)
