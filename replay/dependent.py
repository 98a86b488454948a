"""The expected time to a success when attempts are not independent (a sequential bin).

Pure maths on numpy arrays, no I/O.  Proposition 1 of the abort paper (Sec. IV) assumes
"statistical independence between successive repetitions", so that the chain of Fig. 5
restarts from the same ``O`` after every abort.  In a bin that is not reset the next
attempt starts from the bin the last one left: its success chances depend on the bin
state ``s`` (markers left), and the state moves with what the attempt did (a success
takes one marker out, an abort drops the markers back, a multi-marker lift takes several).

:func:`renewal_tau` generalises Proposition 1 to a *Markov-modulated* chain: the bin
state ``s`` is a Markov chain whose step depends on the attempt's outcome; given ``s``
an attempt is Fig. 5's chain with transition probabilities ``P_i(s)``.  By the
renewal-reward theorem (over the state chain's regenerations), the long-run time per
success is

    tau = sum_s pi_s E[cost | s] / sum_s pi_s P(success | s)

with ``pi`` the stationary distribution of the state chain under the policy.  With one
state this is Proposition 1 exactly (``E[cost] = dt (1 + sum_{i<n} prod_{j<=i} P_j) +
R (1 - prod P)``, ``P(success) = prod P``).

:func:`bin_state_tau` estimates that chain from recorded sequential grasps: each recorded
grasp, in the state it was recorded in, is one equally likely attempt of that state; under
cut-offs ``pi`` it either aborts (its markers fall back: the bin keeps its count) or runs
to the end (the bin loses what the recording lost), and the refill rule closes the loop.
:func:`block_bootstrap` gives a CI that respects the dependence by resampling whole refill
cycles.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from grasplog.replay.chain import expected_time
from grasplog.schemas.ground.stats import percentile_interval

__all__ = [
    "BinGrasps",
    "Dependence",
    "DependentEstimate",
    "bin_state_tau",
    "block_bootstrap",
    "dependence",
    "dependent_estimate",
    "grasp_ends",
    "outcome_costs",
    "outcome_probabilities",
    "prop1_tau",
    "renewal_tau",
    "simulate_modulated",
    "stationary",
]


def outcome_probabilities(P: np.ndarray) -> np.ndarray:
    """Where an attempt of Fig. 5's chain ends, per state: shape (S, n + 1).

    Column ``i - 1`` (``i = 1..n``) is stopping at ``S_i`` (aborted at ``t_i``, or at
    ``i = n`` run to the end and failed), column ``n`` reaching the success state ``S``.
    ``P`` has shape (S, n): ``P[s, i - 1] = P_i`` in state ``s``.
    """
    P = np.atleast_2d(np.asarray(P, dtype=float))
    reach = np.cumprod(np.concatenate([np.ones((len(P), 1)), P], axis=1), axis=1)
    stop = reach[:, :-1] * (1.0 - P)
    return np.concatenate([stop, reach[:, -1:]], axis=1)


def outcome_costs(n: int, dt: float, R: float) -> np.ndarray:
    """Seconds charged by each outcome of :func:`outcome_probabilities` (Prop. 1's
    accounting): ``t_i + R`` for a stop at ``S_i``, ``T = n dt`` for a success."""
    return np.append(np.arange(1, n + 1) * dt + R, n * dt)


def stationary(M: np.ndarray) -> np.ndarray:
    """The stationary distribution of the row-stochastic matrix ``M`` (S, S): the left
    eigenvector of eigenvalue 1, from the linear system ``pi (M - I) = 0, sum pi = 1``."""
    S = len(M)
    A = np.vstack([(M - np.eye(S)).T, np.ones(S)])
    b = np.append(np.zeros(S), 1.0)
    pi, *_ = np.linalg.lstsq(A, b, rcond=None)
    pi = np.clip(pi, 0.0, None)
    return pi / pi.sum()


def renewal_tau(P: np.ndarray, Q: np.ndarray, dt: float, R: float = 0.0) -> float:
    """Expected time to a success of a Markov-modulated abort-and-retry chain.

    ``P`` (S, n): the transition probabilities of Fig. 5 in each bin state; ``Q``
    (n + 1, S, S): the next state's distribution after each outcome (as in
    :func:`outcome_probabilities`) from each state.  Generalises Prop. 1 of the abort
    paper (one state: :func:`grasplog.replay.chain.expected_time`) by the renewal-reward
    theorem over the stationary state distribution (module docstring).  ``inf`` when no
    state ever succeeds.
    """
    q = outcome_probabilities(P)  # (S, n + 1)
    n = q.shape[1] - 1
    Q = np.asarray(Q, dtype=float)
    M = np.einsum("so,ost->st", q, Q)
    pi = stationary(M)
    cost = float(pi @ (q @ outcome_costs(n, dt, R)))
    win = float(pi @ q[:, n])
    return cost / win if win > 0 else float("inf")


def prop1_tau(end: np.ndarray, n: int, dt: float, R: float) -> float:
    """Prop. 1 with P_i estimated (Eq. 5 of the abort paper) from attempts that ended at
    ``end`` (as in :func:`outcome_probabilities`: ``i - 1`` stopped at ``S_i``, ``n``
    success): the prediction that treats them as independent."""
    end = np.asarray(end)
    reach = np.array([(end >= i).sum() for i in range(n + 1)], dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        P = np.where(reach[:-1] > 0, reach[1:] / reach[:-1], 0.0)
    return expected_time(P, dt, R)


class BinGrasps(NamedTuple):
    """Recorded sequential grasps as :func:`bin_state_tau` needs them (arrays of length K).

    ``end``: where each grasp ends under the policy (0-based stop ``i - 1`` at ``S_i``, or
    ``n`` success); ``left``: markers in the bin when it started; ``after``: markers left in
    the bin when it ran to the end (the recording's own outcome); ``cycle``: its refill
    cycle (chain, refills) as one integer label, the bootstrap's block.
    """

    end: np.ndarray
    left: np.ndarray
    after: np.ndarray
    cycle: np.ndarray


class DependentEstimate(NamedTuple):
    tau: float
    tau_ci: tuple[float, float]
    prop1: float  # Prop. 1 from the same grasps, as if independent
    prop1_ci: tuple[float, float]
    cycles: int  # refill cycles resampled


def grasp_ends(first_abort: np.ndarray, success: np.ndarray, n: int) -> np.ndarray:
    """Where grasps end under cut-offs (as in :func:`outcome_probabilities`) from their
    first abort index (0-based, ``n`` never aborted; :func:`grasplog.replay.chain.abort_indices`)
    and their outcome."""
    first_abort = np.asarray(first_abort)
    return np.where(first_abort >= n, np.where(success, n, n - 1), first_abort)


def bin_state_tau(
    g: BinGrasps,
    n: int,
    dt: float,
    R: float,
    n_markers: int,
    refill_due: Callable[[int], bool],
    min_grasps: int = 20,
) -> float:
    """:func:`renewal_tau` over bin states (markers left) estimated from recorded grasps.

    The attempts of state ``m`` are the recorded grasps that started with ``m`` markers
    left, widened to ``m +- r`` with the smallest ``r`` that gives ``min_grasps`` of them
    (a few held-out grasps spread over many states: a state estimated from three
    failures that took nothing out would be a trap the chain never leaves), each equally
    likely.  Under the policy one ends at ``g.end``; if it ran to the end the bin loses
    what the recording lost (``left - after``), if it was aborted the markers fall back and
    the count stays.  A count where ``refill_due(m)`` holds is a full bin (``n_markers``).
    The state is the count alone, so ``refill_due`` must depend on it alone (``below:S``).
    """
    if not len(g.left):
        return float("inf")
    states = np.arange(n_markers + 1)
    S = len(states)
    costs = outcome_costs(n, dt, R)
    distance = np.abs(g.left[None, :] - states[:, None])  # (S, K)
    need = min(min_grasps, len(g.left))
    radius = np.sort(distance, axis=1)[:, need - 1]
    ran = g.end >= n - 1  # ran to the end: success, or failed at S_n
    taken = np.where(ran, g.left - g.after, 0)  # markers a grasp took out of the bin
    M = np.zeros((S, S))
    cost = np.zeros(S)
    win = np.zeros(S)
    for m in states:
        rows = np.flatnonzero(distance[m] <= radius[m])
        nxt = np.clip(m - taken[rows], 0, n_markers)
        nxt = np.array([n_markers if refill_due(int(x)) else int(x) for x in nxt])
        np.add.at(M[m], nxt, 1.0 / len(rows))
        cost[m] = costs[g.end[rows]].mean()
        win[m] = (g.end[rows] == n).mean()
    pi = stationary(M)
    w = float(pi @ win)
    return float(pi @ cost) / w if w > 0 else float("inf")


def block_bootstrap(
    g: BinGrasps,
    estimate: Callable[[BinGrasps], float],
    resamples: int,
    seed: int = 0,
) -> tuple[float, tuple[float, float]]:
    """``estimate(g)`` and its 95% CI from ``resamples`` resamples of whole refill cycles
    (the blocks ``g.cycle``): attempts within a cycle are dependent, cycles nearly not."""
    point = estimate(g)
    labels = np.unique(g.cycle)
    if not resamples or len(labels) < 2:
        return point, (float("nan"), float("nan"))
    rows = [np.flatnonzero(g.cycle == c) for c in labels]
    rng = np.random.default_rng([seed, 0xB8])
    values = np.empty(resamples)
    for b in range(resamples):
        pick = rng.integers(0, len(labels), len(labels))
        idx = np.concatenate([rows[j] for j in pick])
        values[b] = estimate(BinGrasps(*(a[idx] for a in g)))
    return point, percentile_interval(np.where(np.isfinite(values), values, np.inf))


def dependent_estimate(
    g: BinGrasps,
    n: int,
    dt: float,
    R: float,
    n_markers: int,
    refill_due: Callable[[int], bool],
    resamples: int = 200,
    seed: int = 0,
) -> DependentEstimate:
    """The bin-state renewal prediction and Prop. 1 from the same sequential grasps, each
    with a refill-cycle block-bootstrap 95% CI."""

    def renewal(x: BinGrasps) -> float:
        return bin_state_tau(x, n, dt, R, n_markers, refill_due)

    def independent(x: BinGrasps) -> float:
        return prop1_tau(x.end, n, dt, R)

    tau, ci = block_bootstrap(g, renewal, resamples, seed)
    p1, p1_ci = block_bootstrap(g, independent, resamples, seed)
    return DependentEstimate(tau, ci, p1, p1_ci, len(np.unique(g.cycle)))


def simulate_modulated(
    P: np.ndarray,
    Q: np.ndarray,
    dt: float,
    R: float,
    attempts: int,
    seed: int = 0,
) -> float:
    """Measured time per success of ``attempts`` attempts of the Markov-modulated chain of
    :func:`renewal_tau`, simulated (the check of the formula): total time / successes."""
    rng = np.random.default_rng([seed, 0x5E])
    q = outcome_probabilities(P)
    n = q.shape[1] - 1
    costs = outcome_costs(n, dt, R)
    cq = np.cumsum(q, axis=1)
    cQ = np.cumsum(np.asarray(Q, dtype=float), axis=2)
    s, total, wins = 0, 0.0, 0
    u = rng.random((attempts, 2))
    for a in range(attempts):
        o = min(int(np.searchsorted(cq[s], u[a, 0], side="right")), n)
        total += costs[o]
        wins += o == n
        s = min(int(np.searchsorted(cQ[o, s], u[a, 1], side="right")), len(P) - 1)
    return total / wins if wins else float("inf")


class Dependence(NamedTuple):
    """How consecutive attempts of sequential bins depend on each other (never-abort
    grasps): success rates overall, after a success and after a failure of the same chain,
    and by markers left; each ``(successes, grasps)``."""

    overall: tuple[int, int]
    after_success: tuple[int, int]
    after_failure: tuple[int, int]
    by_left: list[tuple[int, int, int, int]]  # (low, high, successes, grasps) per band


def dependence(
    success: np.ndarray, chain: np.ndarray, order: np.ndarray, left: np.ndarray, bands: int = 4
) -> Dependence:
    """:class:`Dependence` of grasps with outcome ``success``, bin ``chain``, position
    ``order`` (grasp id: increasing within a chain) and ``left`` markers at the start;
    ``bands`` equal-width bands of markers left."""
    success = np.asarray(success, dtype=bool)
    chain, order, left = np.asarray(chain), np.asarray(order), np.asarray(left)
    idx = np.lexsort((order, chain))
    s, c = success[idx], chain[idx]
    same = c[1:] == c[:-1]
    prev, nxt = s[:-1][same], s[1:][same]
    lo, hi = int(left.min()), int(left.max())
    edges = np.linspace(lo, hi + 1, bands + 1)
    rows = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        inside = (left >= a) & (left < b)
        if inside.any():
            rows.append(
                (
                    int(np.ceil(a)),
                    int(np.ceil(b)) - 1,
                    int(success[inside].sum()),
                    int(inside.sum()),
                )
            )
    return Dependence(
        (int(success.sum()), len(success)),
        (int(nxt[prev].sum()), int(prev.sum())),
        (int(nxt[~prev].sum()), int((~prev).sum())),
        rows,
    )
