"""tslearn's cost-aware early classifier as a peer of the abort policies (bench only).

``NonMyopicEarlyClassifier`` is ECONOMY-K (Dachraoui, Bondu & Cornuejols, "Early
classification of time series as a non myopic sequential decision making problem",
ECML/PKDD 2015): at each time t it predicts, for every later t + tau, the expected
misclassification cost plus a delay cost ``alpha (t + tau)`` from K clusters of the
training series and one classifier per time stamp, and commits when waiting no longer
pays (tau* = 0).  Unlike aeon's peers it weighs a cost of time, like rule (1) of the abort
paper; unlike rule (1) its error cost is symmetric (aborting a success costs what running
a failure to the end costs) and it never sees R or tau.

How the signature becomes tslearn's series: one time stamp per abort slice, so tslearn's
decision times are exactly the abort points t_1 .. t_n.  Slice i holds the samples
``[L_{i-1}, L_i)`` (``L_i = floor(i S / n)``, :func:`grasplog.replay.models.prefix_length`);
each channel, z-scored with the training grasps' mean and spread, is averaged over ``m``
equal sub-bins of the slice, so a time stamp has ``C m`` features (``m`` about 64 / n, at
most the slice's length).  The classifier at stamp t sees stamps 1..t, i.e. the prefix
``g([0, t_i])``, flattened, through one scikit-learn base classifier (a random forest).

The delay cost is given per grasp: ``c`` is the cost, in misclassifications, of waiting the
whole grasp T, so ``alpha = c / n`` per stamp and the same ``c`` means the same price of
time for every n.  Each ``c`` asked for is reported; none is chosen on the held-out grasps.
"""

from __future__ import annotations

import numpy as np
from grasplog.replay.models import prefix_length

SUCCESS, FAILURE = 1, 0  # the class labels every peer is given (aeon's and tslearn's)
TARGET_STAMPS = 64  # about this many sub-bins per grasp, whatever n


def channel_scale(signature: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean and spread of (K, S, C) signatures (the training grasps only)."""
    mean = signature.mean(axis=(0, 1))
    std = signature.std(axis=(0, 1))
    return mean, np.where(std > 0, std, 1.0)


def slice_series(signature: np.ndarray, n: int, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """(K, S, C) signatures as (K, n, C m) series: one time stamp per abort slice."""
    K, S, C = signature.shape
    z = (signature - mean) / std
    bounds = [0] + [prefix_length(i, n, S) for i in range(1, n + 1)]
    m = max(1, min(-(-TARGET_STAMPS // n), int(np.diff(bounds).min())))
    out = np.empty((K, n, C * m))
    for i in range(n):
        parts = np.array_split(z[:, bounds[i] : bounds[i + 1], :], m, axis=1)
        out[:, i, :] = np.stack([p.mean(axis=1) for p in parts], axis=2).reshape(K, C * m)
    return out


def _flatten(X) -> np.ndarray:
    """A prefix of series (k, t, d) -- or a list of (t, d) -- as (k, t d) rows."""
    X = np.asarray(X, dtype=float)
    return X.reshape(len(X), -1)


def make_economy(cost: float, n: int, trees: int, seed: int, jobs: int, clusters: int = 2):
    """ECONOMY-K with a random forest on the flattened prefix at every stamp."""
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import FunctionTransformer
    from tslearn.early_classification import NonMyopicEarlyClassifier

    base = make_pipeline(
        FunctionTransformer(_flatten),
        RandomForestClassifier(n_estimators=trees, random_state=seed, n_jobs=jobs),
    )
    return NonMyopicEarlyClassifier(
        n_clusters=clusters,
        base_classifier=base,
        min_t=1,
        cost_time_parameter=cost / n,
        random_state=seed,
    )


def economy_aborts(clf, X: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """First abort index per grasp (``n``: not aborted) and the stamp of commitment.

    tslearn commits at stamp t (1-based) with a class; a commitment to failure at t < n
    aborts at t_t (index t - 1); one to success, or any at t = n, runs the grasp to the
    end, where its outcome decides -- the mapping of ``stream_aborts``.
    """
    preds, times = clf.predict_class_and_earliness(X)
    times = np.asarray(times, dtype=np.int64)
    first = np.full(len(X), n, dtype=np.int64)
    abort = (np.asarray(preds) == FAILURE) & (times < n)
    first[abort] = times[abort] - 1
    return first, times - 1
