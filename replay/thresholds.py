"""Search of the cut-off probabilities pi_1..pi_n that minimise Prop. 1 (abort paper) (Section V).

The objective is ``tau(cutoffs) = expected_time(transition_probabilities(p, success,
cutoffs), dt, R)``: Prop. 1 with the ``P_i`` of Eq. 5 (abort paper) re-estimated on the
same recorded grasps for every candidate (Section V).  Three searches:

* :func:`search_evolutionary` -- the paper's kind of baseline (it used Matlab's ``ga``):
  differential evolution over ``[0, 1]^n``;
* :func:`search_optimal_stopping` -- the one-parameter family suggested by optimal stopping
  with calibrated ``p``: continue at ``t_i`` while ``p_i > (T - t_i) / (tau + R)``;
* :func:`search_exact_coordinate` -- exact coordinate descent: ``tau`` is piecewise constant
  in each ``pi_i`` and changes only where ``pi_i`` crosses a recorded ``p[k, i]``, so each
  coordinate can be minimised exactly over a finite candidate set.

Pure functions on numpy arrays, no I/O.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from grasplog.replay.chain import (
    abort_points,
    check_cutoffs,
    check_positive,
    expected_time,
    first_aborts,
    reach_from_aborts,
    transition_from_reach,
    transition_probabilities,
    validate_grasps,
)
from scipy.optimize import differential_evolution

__all__ = [
    "SearchResult",
    "objective",
    "optimal_stopping_cutoffs",
    "search",
    "search_evolutionary",
    "search_exact_coordinate",
    "search_optimal_stopping",
]

#: Finite stand-in for an infinite tau, for optimisers that dislike ``inf``.
PENALTY = 1e12


@dataclass(frozen=True)
class SearchResult:
    """Outcome of a threshold search.

    Attributes
    ----------
    cutoffs : ndarray, shape (n,)
        Best cut-off probabilities ``pi_1..pi_n`` found.
    tau : float
        Prop. 1 at ``cutoffs`` with ``P_i`` from Eq. 5 (abort paper) on the searched grasps.
    P : ndarray, shape (n,)
        Transition probabilities (abort paper, Eq. 5) at ``cutoffs``.
    evaluations : int
        Number of candidate cut-off vectors for which Prop. 1 (abort paper) was evaluated.
    seconds : float
        Wall-clock time of the search.
    method : str
        ``"exact"``, ``"evolutionary"`` or ``"stopping"``.
    """

    cutoffs: np.ndarray
    tau: float
    P: np.ndarray
    evaluations: int
    seconds: float
    method: str


# --------------------------------------------------------------------------- objective


class _Objective:
    """Prop. 1 of Eq. 5 (abort paper) on fixed, validated grasps; counts evaluations."""

    def __init__(self, p, success, dt, abort_cost):
        p, success = validate_grasps(p, success)
        if not success.any():
            raise ValueError(
                "the data has no successful grasp: tau is infinite for every threshold"
            )
        self.p, self.success = p, success
        self.n = p.shape[1]
        self.dt = check_positive("dt", dt, strict=True)
        self.R = check_positive("abort_cost", abort_cost, strict=False)
        self.evaluations = 0
        self.min_support = 0  # grasps an abort point must abort, if it aborts any (exact search)

    def transition(self, cutoffs: np.ndarray) -> np.ndarray:
        cutoffs = np.atleast_2d(cutoffs)
        first = first_aborts(self.p, cutoffs)
        return transition_from_reach(reach_from_aborts(first, self.success, self.n))

    def __call__(self, cutoffs: np.ndarray) -> np.ndarray:
        """tau for each row of ``cutoffs`` (shape (M, n)) -> shape (M,)."""
        cutoffs = np.atleast_2d(cutoffs)
        self.evaluations += cutoffs.shape[0]
        return np.atleast_1d(expected_time(self.transition(cutoffs), self.dt, self.R))

    def result(self, cutoffs, method: str, started: float) -> SearchResult:
        cutoffs = np.asarray(cutoffs, dtype=float).copy()
        P = self.transition(cutoffs)[0]
        return SearchResult(
            cutoffs=cutoffs,
            tau=float(expected_time(P, self.dt, self.R)),
            P=P,
            evaluations=self.evaluations,
            seconds=time.perf_counter() - started,
            method=method,
        )


def objective(p, success, cutoffs, dt: float, abort_cost: float = 0.0):
    """Expected time to success of candidate cut-offs on recorded grasps (abort paper,
    Prop. 1 and Eq. 5).

    Parameters
    ----------
    p, success, cutoffs
        The recorded grasps and the candidate cut-offs, as in
        :func:`grasplog.replay.chain.reach_counts`.
    dt : float
        Spacing of the abort points, ``T / n``.
    abort_cost : float
        Abort cost ``R``.

    Returns
    -------
    float or ndarray, shape (M,)
        ``tau``; ``inf`` where no grasp reaches the success state.
    """
    return expected_time(transition_probabilities(p, success, cutoffs), dt, abort_cost)


# --------------------------------------------------------------------------- evolutionary


def search_evolutionary(
    p,
    success,
    dt: float,
    abort_cost: float = 0.0,
    *,
    seed=None,
    maxiter: int = 200,
    popsize: int = 15,
    tol: float = 0.01,
    x0=None,
) -> SearchResult:
    """Direct search of Prop. 1 by differential evolution, the abort paper's baseline
    (Section VII).

    The paper used Matlab's genetic algorithm ``ga``; this uses
    :func:`scipy.optimize.differential_evolution` over ``[0, 1]^n`` with the whole
    population evaluated in one vectorised call, no gradient polish, and an infinite
    ``tau`` replaced by the finite :data:`PENALTY`.

    Parameters
    ----------
    p, success, dt, abort_cost
        As in :func:`objective`.
    seed : int or numpy.random.Generator or None
        Seed for reproducibility.
    maxiter : int
        Maximum number of generations.
    popsize : int
        Population size multiplier (population ``popsize * n``).
    tol : float
        Relative convergence tolerance of differential evolution.
    x0 : array_like, shape (n,), optional
        Initial guess placed in the population; by default never aborting (all zeros).
        The result is never worse on these grasps than ``x0`` or never aborting: with
        many abort points nearly every random member aborts every grasp and all tie at
        the penalty, which used to return such a member.

    Returns
    -------
    SearchResult
        ``method == "evolutionary"``; ``tau`` is recomputed at the best point.
    """
    started = time.perf_counter()
    f = _Objective(p, success, dt, abort_cost)

    def cost(x: np.ndarray) -> np.ndarray:  # x: (n, S) in vectorised mode
        tau = f(np.asarray(x, dtype=float).reshape(f.n, -1).T)
        return np.where(np.isfinite(tau), tau, PENALTY)

    never = np.zeros(f.n)
    if x0 is not None:
        x0 = check_cutoffs(x0, f.n)
        if x0.ndim != 1:
            raise ValueError(f"x0 must have shape ({f.n},), got {x0.shape}")
        x0 = np.clip(x0, 0.0, 1.0)
    else:
        x0 = never  # the population holds never-aborting, so the search cannot end worse
    res = differential_evolution(
        cost,
        bounds=[(0.0, 1.0)] * f.n,
        rng=seed,
        maxiter=maxiter,
        popsize=popsize,
        tol=tol,
        polish=False,
        vectorized=True,
        updating="deferred",
        x0=x0,
    )
    points = np.array([res.x, x0, never])
    best = points[int(np.argmin(f(points)))]  # ties keep the search's own result
    return f.result(best, "evolutionary", started)


# --------------------------------------------------------------------------- optimal stopping


def optimal_stopping_cutoffs(n: int, T: float, tau, abort_cost: float = 0.0) -> np.ndarray:
    """Cut-offs suggested by optimal stopping with calibrated probabilities.

    At ``t_i`` going on costs ``T - t_i`` more and fails with probability ``1 - p``,
    after which ``R + tau`` remains; aborting costs ``R + tau``.  Going on pays off when
    ``p > (T - t_i) / (tau + R)``, hence ``pi_i = clip((T - t_i) / (tau + R), 0, 1)``.
    At ``t_n = T`` this gives ``pi_n = 0``.

    Parameters
    ----------
    n : int
        Number of abort points.
    T : float
        Time span of the grasp.
    tau : float or array_like, shape (M,)
        Scalar ``c`` of the family (the expected time to success, when self-consistent);
        ``inf`` gives all-zero cut-offs.  ``tau + R`` must be positive.
    abort_cost : float
        Abort cost ``R``.

    Returns
    -------
    ndarray, shape (n,) or (M, n)
    """
    R = check_positive("abort_cost", abort_cost, strict=False)
    remaining = T - abort_points(n, T)
    c = np.asarray(tau, dtype=float)
    if np.isnan(c).any() or (c + R <= 0).any():
        raise ValueError("tau + abort_cost must be positive (and not NaN)")
    cut = np.clip(remaining / (c[..., None] + R), 0.0, 1.0)
    return cut


def _stopping_family(s: np.ndarray, n: int, T: float, R: float) -> np.ndarray:
    """Family members at slopes ``s = 1 / (c + R)`` (``s = 0`` is never abort)."""
    with np.errstate(divide="ignore"):
        c = np.where(s > 0, 1.0 / np.where(s > 0, s, 1.0) - R, np.inf)
    return optimal_stopping_cutoffs(n, T, c, R)


def _search_stopping(f: _Objective, grid: int, refine: int) -> tuple[np.ndarray, float]:
    n, T = f.n, f.n * f.dt
    # Beyond s = 1 / (T - t_1) the first cut-off is 1 and (nearly) everything aborts.
    s_max = 1.0 / (T - f.dt) if n > 1 else 1.0 / T
    s = np.linspace(0.0, s_max, grid)
    best_s, best_tau = 0.0, np.inf
    for _ in range(refine + 1):
        tau = f(_stopping_family(s, n, T, f.R))
        b = int(np.argmin(tau))
        if tau[b] < best_tau:
            best_s, best_tau = float(s[b]), float(tau[b])
        lo, hi = s[max(b - 1, 0)], s[min(b + 1, s.size - 1)]
        s = np.linspace(lo, hi, grid)
    return _stopping_family(np.array(best_s), n, T, f.R), best_tau


def search_optimal_stopping(
    p, success, dt: float, abort_cost: float = 0.0, *, grid: int = 64, refine: int = 2
) -> SearchResult:
    """1-D search of Prop. 1 (abort paper) over the optimal-stopping family of cut-offs.

    Searches the slope ``s = 1 / (c + R)`` of :func:`optimal_stopping_cutoffs` on a grid
    over ``[0, 1 / (T - t_1)]`` (``s = 0`` is never abort), then ``refine`` times on a
    finer grid between the neighbours of the best point.

    Parameters
    ----------
    p, success, dt, abort_cost
        As in :func:`objective` (``T = n * dt``).
    grid : int
        Points per grid.
    refine : int
        Number of refinements.

    Returns
    -------
    SearchResult
        ``method == "stopping"``.
    """
    started = time.perf_counter()
    f = _Objective(p, success, dt, abort_cost)
    if grid < 3:
        raise ValueError(f"grid must be >= 3, got {grid}")
    cutoffs, _ = _search_stopping(f, grid, refine)
    return f.result(cutoffs, "stopping", started)


# --------------------------------------------------------------------------- exact coordinate
#
# For the descent, tau is evaluated from counts: with Eq. 5 (abort paper), prod_i P_i = wins / K and
# prod_{j<=i} P_j = reach_{i+1} / K, so Prop. 1 is (dt * steps + R * (K - wins)) / wins
# where steps = sum_i reach_i is the number of dt-slices spent by all K attempts and
# wins = #reach S.  Holding every cut-off but one (or two) fixed, steps and wins are step
# functions of the free cut-off(s) that cumulative sums give for all candidates at once.


def _coordinate_candidates(column: np.ndarray, min_support: int = 0) -> np.ndarray:
    """Every distinct behaviour of rule (1) at one abort point on the recorded grasps.

    ``pi = 0`` never aborts; ``pi = u_j`` (a recorded value) aborts exactly the grasps below
    ``u_j``.  A value just above ``u_j`` behaves like ``u_{j+1}``, and just above the
    largest one aborts every grasp (``tau = inf``), so they add nothing.  With
    ``min_support`` only cut-offs that abort none or at least that many of the grasps
    reaching this point are candidates (an abort decided by one or two grasps is noise).
    """
    values = np.unique(column)
    if min_support > 0:
        below = np.searchsorted(np.sort(column), values, side="left")
        values = values[below >= min_support]
    return np.concatenate(([0.0], values))


def _abort_order(f: _Objective, x: np.ndarray, depth: int = 3) -> np.ndarray:
    """The first ``depth`` abort indices of each grasp under ``x``, padded with ``n``."""
    below = f.p < x
    rank = np.cumsum(below, axis=1)
    order = np.full((f.p.shape[0], depth), f.n, dtype=np.int64)
    for r in range(depth):
        hit = below & (rank == r + 1)
        has = hit.any(axis=1)
        order[has, r] = hit.argmax(axis=1)[has]
    return order


def _first_abort_except(order: np.ndarray, free) -> np.ndarray:
    """First abort index per grasp ignoring the abort points in ``free`` (``n`` if none)."""
    keep = ~np.isin(order, free)
    return order[np.arange(order.shape[0]), keep.argmax(axis=1)]


def _tau_from_counts(f: _Objective, steps, wins):
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = (f.dt * steps + f.R * (f.p.shape[0] - wins)) / wins
    return np.where(wins > 0, tau, np.inf)


def _rank(candidates: np.ndarray, column: np.ndarray) -> np.ndarray:
    """Index of the largest candidate <= p; the grasp is aborted for every index above."""
    return np.searchsorted(candidates, column, side="right") - 1


def _abort_deltas(f: _Objective, first: np.ndarray, i: int):
    """Change of (slices, wins) per grasp if it is aborted at ``i`` (only if it gets there)."""
    length = np.minimum(first + 1, f.n)
    won = f.success & (first == f.n)
    there = first > i
    return length, won, np.where(there, i + 1 - length, 0), np.where(there, won, False)


def _coordinate_taus(f: _Objective, order: np.ndarray, i: int):
    """Candidates for ``pi_i`` and tau for each, all other cut-offs fixed."""
    first = _first_abort_except(order, [i])
    length, won, d_len, d_won = _abort_deltas(f, first, i)
    cand = _coordinate_candidates(f.p[first > i, i], f.min_support)
    at = _rank(cand, f.p[:, i]) + 1
    m = cand.size
    steps = length.sum() + np.cumsum(np.bincount(at, d_len, minlength=m + 1))[:m]
    wins = won.sum() - np.cumsum(np.bincount(at, d_won, minlength=m + 1))[:m]
    return cand, _tau_from_counts(f, steps, wins)


def _pair_taus(f: _Objective, order: np.ndarray, i: int, j: int):
    """Candidates for ``pi_i`` and ``pi_j`` (``i < j``) and tau on their product."""
    first = _first_abort_except(order, [i, j])
    length, won, dl_i, dw_i = _abort_deltas(f, first, i)
    _, _, dl_j, dw_j = _abort_deltas(f, first, j)
    cand_i = _coordinate_candidates(f.p[first > i, i], f.min_support)
    cand_j = _coordinate_candidates(f.p[first > j, j], f.min_support)
    mi, mj = cand_i.size, cand_j.size
    at_i = _rank(cand_i, f.p[:, i]) + 1
    at_j = _rank(cand_j, f.p[:, j]) + 1
    # Aborted at i for a >= at_i; else aborted at j for b >= at_j: a 2-D box per grasp.
    flat = np.concatenate((at_j, at_i * (mj + 1) + at_j))
    size = (mi + 1) * (mj + 1)

    def table(base, d_i, d_j):
        d_j = np.asarray(d_j, dtype=float)
        box = np.bincount(flat, np.concatenate((d_j, -d_j)), minlength=size)
        box = box.reshape(mi + 1, mj + 1).cumsum(axis=0).cumsum(axis=1)[:mi, :mj]
        line = np.cumsum(np.bincount(at_i, d_i, minlength=mi + 1))[:mi]
        return base + line[:, None] + box

    steps = table(length.sum(), dl_i, dl_j)
    wins = won.sum() - table(0.0, dw_i, dw_j)
    return cand_i, cand_j, _tau_from_counts(f, steps, wins)


def _better(new: float, old: float) -> bool:
    return new < old - 1e-12 * max(1.0, abs(old))


def _single_sweep(f: _Objective, x: np.ndarray, tau: float) -> tuple[float, bool]:
    changed = False
    order = _abort_order(f, x, depth=2)
    for i in range(f.n):
        cand, taus = _coordinate_taus(f, order, i)
        f.evaluations += taus.size
        b = int(np.argmin(taus))  # first minimum: lowest cut-off among ties
        if _better(taus[b], tau):
            x[i], tau, changed = cand[b], float(taus[b]), True
            order = _abort_order(f, x, depth=2)
    return tau, changed


def _pair_sweep(f: _Objective, x: np.ndarray, tau: float, window: int) -> tuple[float, bool]:
    changed = False
    order = _abort_order(f, x, depth=3)
    for i in range(f.n - 1):
        for j in range(i + 1, min(f.n, i + 1 + window)):
            cand_i, cand_j, taus = _pair_taus(f, order, i, j)
            f.evaluations += taus.size
            a, b = np.unravel_index(int(np.argmin(taus)), taus.shape)
            if _better(taus[a, b], tau):
                x[i], x[j], tau, changed = cand_i[a], cand_j[b], float(taus[a, b]), True
                order = _abort_order(f, x, depth=3)
    return tau, changed


def _descend(f: _Objective, start: np.ndarray, max_sweeps: int, window: int) -> np.ndarray:
    x = start.copy()
    first = _abort_order(f, x, depth=1)[:, 0]
    wins = np.count_nonzero((first == f.n) & f.success)
    tau = float(_tau_from_counts(f, np.minimum(first + 1, f.n).sum(), wins))
    for _ in range(max_sweeps):
        tau, changed = _single_sweep(f, x, tau)
        if not changed and window > 0:
            tau, changed = _pair_sweep(f, x, tau, window)
        if not changed:
            break
    return x


def _centre(f: _Objective, x: np.ndarray) -> np.ndarray:
    """Move each cut-off to the middle of its plateau; ``tau`` on these grasps is unchanged.

    Only the grasps that reach ``S_i`` matter for ``pi_i``; any value in
    ``(largest aborted p, smallest kept p]`` among them gives the same ``tau``.  The middle
    keeps a margin to both (like a max-margin classifier) for grasps not seen in the
    search; with no grasp aborted at ``t_i`` the cut-off becomes 0.
    """
    first = first_aborts(f.p, x[None, :])[0]
    out = x.copy()
    for i in range(f.n):
        column = f.p[first >= i, i]
        aborted, kept = column[column < x[i]], column[column >= x[i]]
        if aborted.size == 0:
            out[i] = 0.0
        elif kept.size:
            lo, hi = aborted.max(), kept.min()
            mid = 0.5 * (lo + hi)
            out[i] = mid if lo < mid <= hi else hi
    return out


def _enforce_support(f: _Objective, x: np.ndarray) -> np.ndarray:
    """Zero every cut-off that aborts fewer than ``f.min_support`` of the grasps reaching it
    (in order of the abort points, since zeroing one changes who reaches the next)."""
    x = x.copy()
    if f.min_support <= 0:
        return x
    for i in range(f.n):
        first = first_aborts(f.p, x[None, :])[0]
        aborted = int(np.count_nonzero(first == i))
        if 0 < aborted < f.min_support:
            x[i] = 0.0
    return x


def search_exact_coordinate(
    p,
    success,
    dt: float,
    abort_cost: float = 0.0,
    *,
    max_sweeps: int = 100,
    pair_window: int | None = None,
    centre: bool = True,
    min_support: int = 0,
    init=None,
) -> SearchResult:
    """Coordinate descent on Prop. 1 (abort paper) with every coordinate minimised exactly.

    With the ``P_i`` of Eq. 5 (abort paper), ``tau`` is piecewise constant in each ``pi_i``
    and changes only where ``pi_i`` crosses a recorded ``p[k, i]`` of a grasp that reaches ``S_i``.
    Each coordinate is therefore minimised exactly over ``{0} U unique(p[:, i])``, all
    candidates in one vectorised evaluation (cumulative counts of the grasps that the
    candidate aborts).  Coordinates are swept until a sweep brings no improvement; then
    pairs ``(pi_i, pi_j)`` are minimised exactly on the product of their candidate sets,
    which escapes the points where only a joint move of two cut-offs helps, and the
    single sweeps resume after any pair move.

    Descents start from all-zero cut-offs (never abort: the baseline), from the best
    member of the optimal-stopping family (:func:`search_optimal_stopping`) and from
    ``init`` if given; the best end point is returned, so the result is never worse than
    any start.

    Parameters
    ----------
    p, success, dt, abort_cost
        As in :func:`objective`.
    max_sweeps : int
        Maximum number of sweeps per start.
    pair_window : int or None
        Pair moves consider ``j - i <= pair_window``; ``None`` is every pair, ``0`` turns
        pair moves off (plain coordinate descent).
    centre : bool
        Move each final cut-off to the middle of its plateau (same ``tau`` on these
        grasps, more margin on new ones).
    min_support : int
        Regularisation: a cut-off either aborts none of the grasps that reach its abort
        point or at least this many (``0``: any cut-off).
    init : array_like, shape (n,), optional
        Extra start (e.g. the result of another search).

    Returns
    -------
    SearchResult
        ``method == "exact"``; ``tau`` is recomputed with Eq. 5 and Prop. 1 (abort paper).
    """
    started = time.perf_counter()
    f = _Objective(p, success, dt, abort_cost)
    f.min_support = int(min_support)
    window = f.n if pair_window is None else int(pair_window)
    if window < 0:
        raise ValueError(f"pair_window must be >= 0 or None, got {pair_window!r}")
    starts = [np.zeros(f.n), _enforce_support(f, _search_stopping(f, grid=64, refine=2)[0])]
    if init is not None:
        init = check_cutoffs(init, f.n)
        if init.ndim != 1:
            raise ValueError(f"init must have shape ({f.n},), got {init.shape}")
        starts.append(init.copy())
    ends = [_descend(f, start, max_sweeps, window) for start in starts]
    points = np.array(starts + ends)
    taus = f(points)  # the canonical Eq. 5 -> Prop. 1 (abort paper), so never worse than a start
    best = points[int(np.argmin(taus))]
    if centre and np.isfinite(taus.min()):
        centred = _centre(f, best)
        if f(centred)[0] <= taus.min():
            best = centred
    best = _enforce_support(f, best)
    return f.result(best, "exact", started)


# --------------------------------------------------------------------------- convenience


def search(
    p, success, dt: float, abort_cost: float = 0.0, method: str = "exact", seed=None, **kwargs
) -> SearchResult:
    """Optimise the cut-off probabilities on recorded grasps (Section V).

    Parameters
    ----------
    p, success, dt, abort_cost
        As in :func:`objective`.
    method : {"exact", "evolutionary", "stopping"}
        :func:`search_exact_coordinate`, :func:`search_evolutionary` or
        :func:`search_optimal_stopping`.
    seed : int or None
        Seed of the evolutionary search (the others are deterministic).
    **kwargs
        Passed to the chosen search.

    Returns
    -------
    SearchResult
    """
    if method == "exact":
        return search_exact_coordinate(p, success, dt, abort_cost, **kwargs)
    if method == "evolutionary":
        return search_evolutionary(p, success, dt, abort_cost, seed=seed, **kwargs)
    if method == "stopping":
        return search_optimal_stopping(p, success, dt, abort_cost, **kwargs)
    raise ValueError(f"unknown method {method!r}: use 'exact', 'evolutionary' or 'stopping'")
