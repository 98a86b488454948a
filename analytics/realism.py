"""How much of the outcome the grasp signature carries, and when (issue check on realism).

A plain logistic regression on the first fraction of the signature, scored by held-out
(cross-validated) ROC AUC: the signature must separate success from failure clearly
better at the end of the grasp than early on.
"""

from __future__ import annotations

import numpy as np
from grasplog.schemas.ground.errors import DataError
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import roc_auc_score
from sklearn.model_selection import StratifiedKFold, cross_val_predict
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler


def prefix_auc(
    signature: np.ndarray,
    success: np.ndarray,
    fraction: float,
    seed: int = 0,
    quadratic: bool = False,
) -> float:
    """Held-out AUC of logistic regression on ``signature[:, :fraction*S, :]`` (5-fold CV).

    Success (exactly one marker) lies *between* the two failure modes (no marker: fingers
    close fully; several: fingers stay open), which a model linear in the encoder angles
    cannot express; ``quadratic=True`` adds the squared angles as features (still a plain
    logistic regression) so that "in between" is representable.
    """
    success = np.asarray(success, dtype=bool)
    if success.all() or not success.any() or min(success.sum(), (~success).sum()) < 5:
        raise DataError("AUC needs at least 5 successes and 5 failures")
    S = signature.shape[1]
    L = max(1, int(round(fraction * S)))
    X = signature[:, :L, :].reshape(len(signature), -1)
    if quadratic:
        X = np.hstack([X, X**2])
    model = make_pipeline(StandardScaler(), LogisticRegression(C=0.1, max_iter=5000))
    cv = StratifiedKFold(n_splits=5, shuffle=True, random_state=seed)
    scores = cross_val_predict(model, X, success, cv=cv, method="predict_proba")[:, 1]
    return float(roc_auc_score(success, scores))


def auc_over_time(
    signature, success, fractions=(0.25, 0.5, 0.75, 1.0), seed: int = 0, quadratic: bool = False
) -> dict:
    """``{fraction: held-out AUC}`` for prefixes of the signature."""
    return {f: prefix_auc(signature, success, f, seed, quadratic) for f in fractions}
