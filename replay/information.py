"""The information curve: how well p_i tells success from failure, abort point by abort point.

For each abort point the ROC AUC (ranking), the Brier score (mean squared error of p) and
the expected calibration error ECE (10 equal-width bins: the mean over grasps of
|mean p - success rate| in each grasp's bin).  The optimal-stopping rule
pi_i = (T - t_i) / (tau + R) is only optimal for calibrated p, so the ECE matters as much
as the AUC.  Pure functions; computed on grasps that did not train the model scoring them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from grasplog.schemas.ground.stats import expected_calibration_error as ece_over_edges
from sklearn.metrics import roc_auc_score

ECE_BINS = 10


def expected_calibration_error(p: np.ndarray, success: np.ndarray, bins: int = ECE_BINS) -> float:
    """ECE of probabilities ``p`` against outcomes ``success`` with ``bins`` equal-width bins."""
    return ece_over_edges(p, success, np.linspace(0.0, 1.0, bins + 1))


@dataclass(frozen=True)
class PointQuality:
    """Quality of p at one abort point on one set of grasps."""

    abort_point: int  # i, 1-based
    t: float  # t_i / T
    grasps: int
    auc: float  # NaN when the set holds one outcome only
    brier: float
    ece: float

    def as_dict(self) -> dict:
        return asdict(self)


def information_curve(p: np.ndarray, success: np.ndarray) -> list[PointQuality]:
    """AUC, Brier score and ECE of each column of ``p`` (K, n) against ``success`` (K,)."""
    p = np.asarray(p, dtype=float)
    y = np.asarray(success, dtype=bool)
    K, n = p.shape
    out = []
    for i in range(n):
        auc = float(roc_auc_score(y, p[:, i])) if 0 < y.sum() < K else float("nan")
        out.append(
            PointQuality(
                abort_point=i + 1,
                t=(i + 1) / n,
                grasps=K,
                auc=auc,
                brier=float(np.mean((p[:, i] - y) ** 2)) if K else float("nan"),
                ece=expected_calibration_error(p[:, i], y),
            )
        )
    return out
