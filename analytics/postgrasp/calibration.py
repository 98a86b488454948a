"""Calibration table and rejection curve of predicted success.

Post-grasp paper, Sec. III, Fig. 4 (centre: calibration; right: success under rejection).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from grasplog.analytics.stats import wilson_interval
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.stats import calibration_bins, expected_calibration_error


def _check_predictions(predicted: np.ndarray, outcomes: np.ndarray) -> tuple[np.ndarray, ...]:
    p = np.asarray(predicted, dtype=float).reshape(-1)
    y = np.asarray(outcomes).reshape(-1)
    if p.size == 0:
        raise DataError("no predictions given: run some validation trials first")
    if y.shape != p.shape:
        raise DataError(f"{p.size} predictions but {y.size} outcomes: give one outcome each")
    if not np.all(np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise DataError("predicted probabilities must be finite and within [0, 1]")
    y = y.astype(float)
    if not np.all(np.isin(y, (0.0, 1.0))):
        raise DataError("outcomes must be 0/1 or boolean")
    return p, y


@dataclass(frozen=True)
class CalibrationTable:
    """Predicted vs experimental success per probability bin (Fig. 4 centre).

    All arrays have one entry per bin; empty bins have ``count == 0`` and NaN statistics.
    ``ece`` is the expected calibration error ``sum_b n_b / N |rate_b - mean_b|``.
    """

    edges: np.ndarray
    count: np.ndarray
    mean_predicted: np.ndarray
    observed_rate: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    ece: float


def calibration_table(
    predicted: np.ndarray, outcomes: np.ndarray, bins: int | Sequence[float] = 10
) -> CalibrationTable:
    """Bin trials by predicted success probability and compare with observed outcomes.

    Parameters
    ----------
    predicted : array, shape (N,)
        Predicted success probabilities (e.g. ``Decision.probability``).
    outcomes : array, shape (N,)
        0/1 observed success of the same trials.
    bins : int or sequence of float
        Number of equal-width bins on ``[0, 1]``, or increasing bin edges covering the
        predictions. The last bin includes its right edge.

    Returns
    -------
    CalibrationTable
        With Wilson 95% intervals of each bin's observed rate.
    """
    p, y = _check_predictions(predicted, outcomes)
    if np.ndim(bins) == 0:
        if int(bins) < 1:
            raise DataError("bins must be a positive number of bins")
        edges = np.linspace(0.0, 1.0, int(bins) + 1)
    else:
        edges = np.asarray(bins, dtype=float)
        if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
            raise DataError("bin edges must be an increasing sequence of at least 2 values")
        if p.min() < edges[0] or p.max() > edges[-1]:
            raise DataError("bin edges must cover all predictions")
    which = calibration_bins(p, edges)
    nb = len(edges) - 1
    count = np.bincount(which, minlength=nb)
    succ = np.bincount(which, weights=y, minlength=nb)
    psum = np.bincount(which, weights=p, minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_pred = np.where(count > 0, psum / count, np.nan)
        rate = np.where(count > 0, succ / count, np.nan)
    ci = np.array(
        [wilson_interval(int(round(s)), int(n)) for s, n in zip(succ, count, strict=True)]
    )
    ece = expected_calibration_error(p, y, edges)
    return CalibrationTable(edges, count, mean_pred, rate, ci[:, 0], ci[:, 1], ece)


@dataclass(frozen=True)
class RejectionCurve:
    """Success rate of the accepted trials as low-probability ones are rejected (Fig. 4 right).

    One entry per rejected fraction: ``n_accepted``, ``success_rate`` (NaN when nothing
    is accepted), Wilson 95% interval, and ``threshold`` (lowest accepted prediction).
    """

    fractions: np.ndarray
    n_accepted: np.ndarray
    success_rate: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    threshold: np.ndarray


def rejection_curve(
    predicted: np.ndarray,
    outcomes: np.ndarray,
    fractions: Sequence[float] = (0.0, 0.25, 0.5, 0.75),
) -> RejectionCurve:
    """Reject the lowest-predicted fraction of trials and report the rest's success rate.

    Rejecting fraction ``f`` of ``N`` trials drops the ``floor(f N)`` trials with the
    lowest predicted probability (ties are broken by trial order: a stable sort).
    """
    p, y = _check_predictions(predicted, outcomes)
    f = np.asarray(fractions, dtype=float).reshape(-1)
    if f.size == 0 or np.any((f < 0) | (f > 1)) or not np.all(np.isfinite(f)):
        raise DataError("rejected fractions must be within [0, 1]")
    order = np.argsort(p, kind="stable")
    ps, ys = p[order], y[order]
    n_rej = np.floor(f * p.size + 1e-9).astype(int)
    n_acc = p.size - n_rej
    rate, lo, hi, thr = (np.full(f.size, np.nan) for _ in range(4))
    for i, r in enumerate(n_rej):
        if n_acc[i] == 0:
            continue
        s = int(ys[r:].sum())
        rate[i] = s / n_acc[i]
        lo[i], hi[i] = wilson_interval(s, int(n_acc[i]))
        thr[i] = ps[r]
    return RejectionCurve(f, n_acc, rate, lo, hi, thr)
