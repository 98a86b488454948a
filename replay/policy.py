"""Cut-off policies that transfer: tune on some grasps, judge on others (Section V, honestly).

A *policy* is a way of turning recorded ``(p, success)`` into cut-offs pi_1..pi_n:

* ``never`` -- pi = 0: never abort (tau = T / f, Sec. III-B);
* ``stopping`` -- the one-parameter optimal-stopping family pi_i = (T - t_i) / (c + R),
  the rule that is optimal when p is calibrated (:func:`grasplog.replay.thresholds.search_optimal_stopping`);
* ``exact`` -- the free search of Prop. 1 (abort paper), regularised: a cut-off aborts none
  or at least :data:`MIN_SUPPORT` of the grasps that reach it, pair moves only between
  neighbours.

Which policy (and which n) to recommend is chosen by cross-validation on the grasps the
caller may use: each fold's cut-offs are tuned on the other folds and applied to it, and
the pooled outcome gives the cross-validated tau of Prop. 1.  A policy is recommended over
never aborting only when its cross-validated tau is at least :data:`MIN_GAIN` lower and it
is faster in at least :data:`CONFIDENCE` of paired bootstrap resamples of those grasps, so
a signature that carries no information leads to "never abort" (on pure-noise p, 1 of 40
seeded data sets of 200 grasps still passed: the guard is statistical, not absolute).
Pure functions on arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from grasplog.replay.chain import abort_indices
from grasplog.replay.thresholds import search_exact_coordinate, search_optimal_stopping

POLICIES = ("never", "stopping", "exact")
MIN_SUPPORT = 5  # grasps behind every abort of the regularised free search
#: The free search is a candidate up to this n only: beyond, its n free cut-offs on a few
#: hundred grasps overfit (cross-validated tau on the default scene, 750 grasps, n = 32 /
#: 64: exact 2.88 / 3.96 against stopping 2.60 / 2.59) and its search is what costs time.
EXACT_MAX_N = 16
PAIR_WINDOW = 2  # pair moves of the free search: abort points at most this far apart
CONFIDENCE = 0.95  # share of paired bootstrap resamples in which a policy must beat never
MIN_GAIN = 0.01  # ...and by at least this fraction of never's cross-validated tau
BOOTSTRAP = 1000


def tune(policy: str, p: np.ndarray, success: np.ndarray, dt: float, R: float) -> np.ndarray:
    """Cut-offs (n,) of ``policy`` tuned on recorded ``p`` (K, n) and ``success`` (K,)."""
    n = p.shape[1]
    if policy == "never" or not np.any(success):
        return np.zeros(n)
    if policy == "stopping":
        return search_optimal_stopping(p, success, dt, R).cutoffs
    if policy == "exact":
        return search_exact_coordinate(
            p, success, dt, R, pair_window=PAIR_WINDOW, min_support=MIN_SUPPORT
        ).cutoffs
    raise ValueError(f"unknown policy {policy!r}; choose one of {', '.join(POLICIES)}")


def attempt_outcomes(p: np.ndarray, success: np.ndarray, cutoffs: np.ndarray):
    """Per grasp under rule (1): abort-point intervals spent (1..n) and whether it won.

    With the P_i of Eq. 5, Prop. 1 (abort paper) equals
    ``(dt * sum(slices) + R * (K - wins)) / wins`` over the grasps (see
    :mod:`grasplog.replay.thresholds`), so these two arrays are all a policy's tau on a set of
    grasps depends on.
    """
    n = p.shape[1]
    first = abort_indices(p, cutoffs)
    return np.minimum(first + 1, n), np.asarray(success, bool) & (first == n)


def pooled_tau(slices: np.ndarray, wins: np.ndarray, dt: float, R: float) -> np.ndarray:
    """Prop. 1 (abort paper) from per-grasp outcomes; a leading batch axis is allowed."""
    steps = np.sum(slices, axis=-1)
    w = np.sum(wins, axis=-1)
    K = np.shape(slices)[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = (dt * steps + R * (K - w)) / w
    return np.where(w > 0, tau, np.inf)


@dataclass
class CrossValidated:
    """One policy judged by cross-validation."""

    policy: str
    tau: float  # pooled over the held-back folds
    slices: np.ndarray  # (K,) per grasp, each under cut-offs not tuned on its fold
    wins: np.ndarray  # (K,)


def cross_validate(
    policy: str, p: np.ndarray, success: np.ndarray, folds: np.ndarray, dt: float, R: float
) -> CrossValidated:
    """tau of ``policy`` when each fold's cut-offs are tuned on the other folds only."""
    slices = np.empty(len(success), dtype=np.int64)
    wins = np.empty(len(success), dtype=bool)
    for f in np.unique(folds):
        test = folds == f
        cut = tune(policy, p[~test], success[~test], dt, R)
        slices[test], wins[test] = attempt_outcomes(p[test], success[test], cut)
    return CrossValidated(policy, float(pooled_tau(slices, wins, dt, R)), slices, wins)


def beats(a: CrossValidated, b: CrossValidated, dt: float, R: float, seed: int = 0) -> float:
    """Share of paired bootstrap resamples of the grasps in which ``a`` is faster than ``b``."""
    K = len(a.slices)
    idx = np.random.default_rng([seed, 0xCB]).integers(0, K, size=(BOOTSTRAP, K))
    ta = pooled_tau(a.slices[idx], a.wins[idx], dt, R)
    tb = pooled_tau(b.slices[idx], b.wins[idx], dt, R)
    return float(np.mean(ta < tb))


@dataclass
class Choice:
    """The policy recommended for one n, and why."""

    policy: str
    cv: dict[str, float]  # cross-validated tau of every candidate
    confidence: float  # share of resamples in which the best candidate beat never
    cutoffs: np.ndarray  # the chosen policy re-tuned on every grasp it may use


def choose(
    p: np.ndarray,
    success: np.ndarray,
    folds: np.ndarray,
    dt: float,
    R: float,
    policies=POLICIES,
    seed: int = 0,
) -> Choice:
    """Cross-validate every policy, keep the best if it reliably beats never aborting."""
    if p.shape[1] > EXACT_MAX_N:
        policies = [name for name in policies if name != "exact"]
    judged = {name: cross_validate(name, p, success, folds, dt, R) for name in policies}
    never = judged.get("never") or cross_validate("never", p, success, folds, dt, R)
    best = min(judged.values(), key=lambda c: (c.tau, POLICIES.index(c.policy)))
    confidence = 0.0 if best.policy == "never" else beats(best, never, dt, R, seed)
    gain = 1.0 - best.tau / never.tau if np.isfinite(never.tau) else 1.0
    chosen = best.policy if confidence >= CONFIDENCE and gain >= MIN_GAIN else "never"
    return Choice(
        policy=chosen,
        cv={name: c.tau for name, c in judged.items()},
        confidence=confidence,
        cutoffs=tune(chosen, p, success, dt, R),
    )
