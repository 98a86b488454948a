"""Markov chain of early abort and retry (Rodriguez et al., "Abort and Retry in Grasping").

Pure maths on numpy arrays, no I/O.  Notation follows the paper (Sections III-C, IV, V):

* a grasp lasts ``T``; there are ``n`` abort points ``t_i = i * T / n`` (``i = 1..n``), so
  ``dt = T / n`` and ``t_n = T`` is the end of the grasp;
* ``p`` has shape ``(K, n)``: ``p[k, i-1]`` is model ``M_i``'s success probability for grasp
  ``k`` on its signature prefix ``g([0, t_i])``;
* ``success`` has shape ``(K,)``: ground truth (exactly one marker held);
* ``cutoffs`` are the cut-off probabilities ``pi_1..pi_n``; rule (1) aborts at ``t_i`` when
  ``p_i < pi_i`` and continues when ``p_i >= pi_i``;
* the chain O -> S_1 -> ... -> S_n -> S of Fig. 5 continues from ``S_i`` with probability
  ``P_i``; reaching the final state ``S`` (written ``S_{n+1}`` here) means not aborted at
  any ``t_i`` *and* truly a success, so a grasp that runs to the end but fails is an abort
  at ``S_n`` that costs the full ``T`` plus the abort cost ``R``.

Indices in arrays are 0-based: column ``i - 1`` holds abort point ``t_i``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "TimeEstimate",
    "abort_indices",
    "abort_points",
    "baseline_expected_time",
    "expected_time",
    "improvement",
    "measured_time_to_success",
    "reach_counts",
    "simulate_chain",
    "transition_probabilities",
    "validate_grasps",
]

#: Upper bound on booleans materialised at once when comparing ``p`` with ``M`` candidates.
_CHUNK_ELEMENTS = 1 << 22
#: Upper bound on uniform draws per attempt round in :func:`simulate_chain`.
_SIMULATION_ELEMENTS = 1 << 20


class TimeEstimate(NamedTuple):
    """An estimated expected time to a successful grasp and its standard error."""

    mean: float
    sem: float


# --------------------------------------------------------------------------- validation


def check_positive(name: str, value: float, *, strict: bool) -> float:
    value = float(value)
    if not np.isfinite(value) or value < 0 or (strict and value == 0):
        bound = "> 0" if strict else ">= 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")
    return value


def _check_unit_interval(name: str, values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if np.isnan(values).any():
        raise ValueError(f"{name} contains NaN")
    if values.size and (values.min() < 0.0 or values.max() > 1.0):
        raise ValueError(
            f"{name} must lie in [0, 1], got values in [{values.min()!r}, {values.max()!r}]"
        )
    return values


def validate_grasps(p, success=None) -> tuple[np.ndarray, np.ndarray | None]:
    """Check and convert the recorded success probabilities and outcomes of K grasps.

    Parameters
    ----------
    p : array_like, shape (K, n)
        ``p[k, i-1]`` is ``p_i`` of grasp ``k`` (Section III-C), a probability in [0, 1].
    success : array_like of bool, shape (K,), optional
        Ground-truth outcome of each grasp.

    Returns
    -------
    p : ndarray of float, shape (K, n)
    success : ndarray of bool, shape (K,), or None when not given

    Raises
    ------
    ValueError
        If ``p`` is not 2-D or empty, holds NaN or values outside [0, 1], or ``success``
        does not have one entry per grasp.
    """
    p = np.asarray(p, dtype=float)
    if p.ndim != 2:
        raise ValueError(f"p must be 2-D with shape (K grasps, n abort points), got {p.shape}")
    if p.shape[0] == 0 or p.shape[1] == 0:
        raise ValueError(f"p needs at least one grasp and one abort point, got {p.shape}")
    p = _check_unit_interval("p", p)
    if success is None:
        return p, None
    success = np.asarray(success)
    if success.ndim != 1 or success.shape[0] != p.shape[0]:
        raise ValueError(
            f"success must have shape ({p.shape[0]},) to match p {p.shape}, got {success.shape}"
        )
    if success.dtype != bool:
        if not np.isin(success, (0, 1)).all():
            raise ValueError("success must be boolean (or 0/1)")
        success = success.astype(bool)
    return p, success


def check_cutoffs(cutoffs, n: int) -> np.ndarray:
    cutoffs = np.asarray(cutoffs, dtype=float)
    if cutoffs.ndim not in (1, 2) or cutoffs.shape[-1] != n:
        raise ValueError(
            f"cutoffs must have shape ({n},) or (M, {n}) for n = {n} abort points, "
            f"got {cutoffs.shape}"
        )
    if not np.isfinite(cutoffs).all():
        raise ValueError("cutoffs must be finite (NaN would silently never abort)")
    return cutoffs


def _check_transition(P) -> np.ndarray:
    P = _check_unit_interval("P", P)
    if P.ndim == 0 or P.shape[-1] == 0:
        raise ValueError(f"P must have shape (..., n) with n >= 1, got {P.shape}")
    return P


# --------------------------------------------------------------------------- Prop. 1 (abort paper)


def abort_points(n: int, T: float = 1.0) -> np.ndarray:
    """Abort instants ``t_i = i * T / n`` for ``i = 1..n`` (Section III-C, Fig. 5).

    Parameters
    ----------
    n : int
        Number of abort points (``n >= 1``); the last one, ``t_n = T``, is the end.
    T : float
        Time span of the grasp.

    Returns
    -------
    ndarray, shape (n,)
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    T = check_positive("T", T, strict=True)
    return np.arange(1, int(n) + 1) * (T / int(n))


def expected_time(P, dt: float, abort_cost: float = 0.0) -> np.ndarray | float:
    """Expected time to a successful grasp, Prop. 1 of the abort paper.

    ``tau = dt * (1 + sum_{i=1}^{n-1} prod_{j<=i} P_j) / prod_i P_i
    + R * (1 - prod_i P_i) / prod_i P_i``.

    Parameters
    ----------
    P : array_like, shape (..., n)
        Transition probabilities ``P_1..P_n`` of the chain in Fig. 5 (probability of going
        on from ``S_i``; ``P_n`` is the fraction reaching the success state ``S``).
        Leading axes are independent chains (e.g. M candidate cut-offs).
    dt : float
        Spacing of the abort points, ``T / n``.
    abort_cost : float
        Time ``R`` spent by an abort, independent of the state (Section IV).

    Returns
    -------
    tau : float or ndarray, shape (...)
        ``inf`` wherever ``prod_i P_i == 0`` (the success state is never reached).
    """
    P = _check_transition(P)
    dt = check_positive("dt", dt, strict=True)
    R = check_positive("abort_cost", abort_cost, strict=False)
    running = np.cumprod(P, axis=-1)
    total = running[..., -1]
    visits = 1.0 + running[..., :-1].sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        tau = dt * visits / total + R * (1.0 - total) / total
    tau = np.where(total > 0, tau, np.inf)
    return float(tau) if tau.ndim == 0 else tau


def baseline_expected_time(success, T: float = 1.0, abort_cost: float = 0.0) -> float:
    """Expected time without early abort: Prop. 1 (abort paper) with ``n = 1`` and ``pi_1 = 0``.

    Every grasp runs to the end and a failure costs ``T + R``, so with success rate ``f``
    (Section III-B) ``tau = (T + R (1 - f)) / f``, which is ``T / f`` when ``R = 0``.

    Parameters
    ----------
    success : array_like of bool, shape (K,)
        Ground-truth outcomes.
    T : float
        Time span of the grasp.
    abort_cost : float
        Abort cost ``R``.

    Returns
    -------
    float
        ``inf`` when no grasp succeeded.
    """
    success = np.asarray(success)
    if success.ndim != 1 or success.size == 0:
        raise ValueError(f"success must be a non-empty 1-D array, got shape {success.shape}")
    f = float(np.mean(success.astype(bool)))
    return expected_time(np.array([f]), T, abort_cost)


def improvement(tau_1, tau_n, T: float = 1.0):
    """Fraction of the way from the baseline ``tau_1`` to the ideal ``T`` (Table I).

    ``(tau_1 - tau_n) / (tau_1 - T)``, i.e. ``(tau_1 - tau_n) / (tau_1 - 1)`` in units of
    ``T``; Table I's ``2.17 -> 1.58`` is ``0.504``.

    Parameters
    ----------
    tau_1 : float or array_like
        Expected time without early abort (``n = 1``).
    tau_n : float or array_like
        Expected time with ``n`` abort points.
    T : float
        Time span of the grasp (the unreachable ideal time to success).

    Returns
    -------
    float or ndarray
        NaN where it is undefined (``tau_1 <= T`` or an infinite time).
    """
    T = check_positive("T", T, strict=True)
    tau_1 = np.asarray(tau_1, dtype=float)
    tau_n = np.asarray(tau_n, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = (tau_1 - tau_n) / (tau_1 - T)
    ok = np.isfinite(tau_1) & np.isfinite(tau_n) & (tau_1 > T)
    value = np.where(ok, value, np.nan)
    return float(value) if value.ndim == 0 else value


# --------------------------------------------------------------------------- Eq. 5 (abort paper)


def first_aborts(p: np.ndarray, cutoffs: np.ndarray) -> np.ndarray:
    """First abort index per candidate and grasp, shape (M, K); ``n`` if never aborted."""
    K, n = p.shape
    out = np.empty((cutoffs.shape[0], K), dtype=np.int64)
    step = max(1, _CHUNK_ELEMENTS // (K * n))
    for start in range(0, cutoffs.shape[0], step):
        block = cutoffs[start : start + step]
        below = p[None, :, :] < block[:, None, :]  # rule (1): abort where p_i < pi_i
        first = below.argmax(axis=-1)
        first[~below.any(axis=-1)] = n
        out[start : start + step] = first
    return out


def _checked_first_aborts(p, success, cutoffs):
    """Validated ``p``, ``success`` and ``cutoffs``, and the first abort indices (M, K) of
    rule (1) for the cut-off rows (one row when ``cutoffs`` is 1-D)."""
    p, success = validate_grasps(p, success)
    cutoffs = check_cutoffs(cutoffs, p.shape[1])
    return p, success, cutoffs, first_aborts(p, np.atleast_2d(cutoffs))


def abort_indices(p, cutoffs) -> np.ndarray:
    """First abort point of each grasp under rule (1), ``p_i < pi_i``.

    Parameters
    ----------
    p : array_like, shape (K, n)
        Recorded success probabilities.
    cutoffs : array_like, shape (n,) or (M, n)
        Cut-off probabilities ``pi_1..pi_n``, one row per candidate.

    Returns
    -------
    ndarray of int, shape (K,) or (M, K)
        0-based index ``i - 1`` of the first ``t_i`` where the grasp is aborted, or ``n``
        when no classifier aborted it (it ran to the end).
    """
    _, _, cutoffs, first = _checked_first_aborts(p, None, cutoffs)
    return first[0] if cutoffs.ndim == 1 else first


def reach_from_aborts(first: np.ndarray, success: np.ndarray, n: int) -> np.ndarray:
    M = first.shape[0]
    offsets = (n + 1) * np.arange(M)[:, None]
    hist = np.bincount((first + offsets).ravel(), minlength=M * (n + 1)).reshape(M, n + 1)
    reach = np.empty((M, n + 1), dtype=np.int64)
    # A grasp reaches S_i (0-based i) iff its first abort index is >= i.
    reach[:, :n] = np.cumsum(hist[:, ::-1], axis=1)[:, ::-1][:, :n]
    # success is (K,) shared by all rows, or (M, K) per row (bootstrap resamples)
    reach[:, n] = ((first == n) & np.broadcast_to(success, first.shape)).sum(axis=1)
    return reach


def transition_from_reach(reach: np.ndarray) -> np.ndarray:
    before, after = reach[..., :-1], reach[..., 1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(before > 0, after / np.maximum(before, 1), 0.0)


def reach_counts(p, success, cutoffs) -> np.ndarray:
    """Number of recorded grasps that reach ``S_1 .. S_n`` and the success state ``S``.

    Rule (1) is re-applied to the recorded probabilities (Section V): every grasp reaches
    ``S_1``; it reaches ``S_{i+1}`` if it reached ``S_i`` and ``p_i >= pi_i``; it reaches
    ``S = S_{n+1}`` if it was never aborted *and* it is a true success.

    Parameters
    ----------
    p : array_like, shape (K, n)
        Recorded success probabilities.
    success : array_like of bool, shape (K,)
        Ground-truth outcomes.
    cutoffs : array_like, shape (n,) or (M, n)
        Cut-off probabilities, one row per candidate.

    Returns
    -------
    ndarray of int, shape (n + 1,) or (M, n + 1)
        ``#reach S_1 .. #reach S_n, #reach S``; the first entry is always ``K``.
    """
    p, success, cutoffs, first = _checked_first_aborts(p, success, cutoffs)
    reach = reach_from_aborts(first, success, p.shape[1])
    return reach[0] if cutoffs.ndim == 1 else reach


def transition_probabilities(p, success, cutoffs) -> np.ndarray:
    """Transition probabilities estimated from recorded grasps, Eq. 5 (abort paper).

    ``P_i = #(grasps reaching S_{i+1}) / #(grasps reaching S_i)``, with ``P_i = 0`` when no
    grasp reaches ``S_i`` (then ``tau`` is infinite anyway).

    Parameters
    ----------
    p, success, cutoffs
        As in :func:`reach_counts`; the ``M`` candidate rows of ``cutoffs`` are evaluated
        at once (in chunks that bound memory to about ``2**22`` booleans).

    Returns
    -------
    P : ndarray, shape (n,) or (M, n)
    """
    return transition_from_reach(reach_counts(p, success, cutoffs))


# --------------------------------------------------------------------------- checks of the model


def simulate_chain(
    P, dt: float, abort_cost: float, n_trials: int, rng=None, max_attempts: int = 1_000_000
) -> TimeEstimate:
    """Monte-Carlo run of the Markov chain of Fig. 5, to check Proposition 1.

    Each trial is one episode: attempts start at ``O``, move ``S_i -> S_{i+1}`` with
    probability ``P_i`` (cost ``dt`` per transition) or abort (cost ``R``, back to ``O``),
    until an attempt reaches ``S``.  All trials of a block advance one attempt at a time,
    each attempt drawing one Bernoulli per abort point.

    Parameters
    ----------
    P : array_like, shape (n,)
        Transition probabilities.
    dt : float
        Cost of a transition, ``T / n``.
    abort_cost : float
        Cost ``R`` of an abort.
    n_trials : int
        Number of simulated episodes (``>= 2``).
    rng : numpy.random.Generator or int or None
        Source of randomness (or a seed).
    max_attempts : int
        Safety limit on attempts per block of trials (an almost-zero ``prod P`` would
        otherwise run for ever).

    Returns
    -------
    TimeEstimate
        Mean simulated time to success and its standard error; ``(inf, nan)`` when
        ``prod P == 0``.
    """
    P = _check_transition(P)
    if P.ndim != 1:
        raise ValueError(f"simulate_chain takes one chain, P of shape (n,), got {P.shape}")
    dt = check_positive("dt", dt, strict=True)
    R = check_positive("abort_cost", abort_cost, strict=False)
    if int(n_trials) != n_trials or n_trials < 2:
        raise ValueError(f"n_trials must be an integer >= 2, got {n_trials!r}")
    if np.prod(P) == 0:
        return TimeEstimate(np.inf, np.nan)
    rng = np.random.default_rng(rng)
    n = P.shape[0]
    times = np.zeros(int(n_trials))
    block = max(1, _SIMULATION_ELEMENTS // n)
    for start in range(0, times.size, block):
        times[start : start + block] = _simulate_block(
            P, dt, R, min(block, times.size - start), rng, max_attempts
        )
    return TimeEstimate(float(times.mean()), float(times.std(ddof=1) / np.sqrt(times.size)))


def _simulate_block(P, dt, R, size, rng, max_attempts) -> np.ndarray:
    n = P.shape[0]
    times = np.zeros(size)
    active = np.arange(size)
    for _ in range(max_attempts):
        go_on = rng.random((active.size, n)) < P  # continue from S_i with probability P_i
        reached = go_on.all(axis=1)
        stops = np.where(reached, n, (~go_on).argmax(axis=1) + 1)  # abort at S_stops
        times[active] += stops * dt + np.where(reached, 0.0, R)
        active = active[~reached]
        if active.size == 0:
            return times
    raise RuntimeError(f"simulate_chain: episodes still running after {max_attempts} attempts")


def measured_time_to_success(
    p, success, cutoffs, T: float = 1.0, abort_cost: float = 0.0
) -> TimeEstimate:
    """Time to success measured by actually aborting and retrying through recorded grasps.

    The grasps are taken in the given order as consecutive attempts of a robot that
    applies rule (1): an attempt aborted at ``t_i`` costs ``t_i + R``, one that runs to the
    end and fails costs ``T + R``, and one that runs to the end and succeeds costs ``T``
    and ends the episode.  The attempts after the last success (an unfinished episode)
    are dropped.

    On the grasps up to the last completed episode the mean equals Prop. 1 with ``P_i`` from
    Eq. 5 (abort paper) exactly (both are total time over the number of successes); on fresh
    grasps it agrees with the chain only in expectation, which is what checks the model.

    Parameters
    ----------
    p : array_like, shape (K, n)
        Recorded success probabilities, in the order the attempts happen.
    success : array_like of bool, shape (K,)
        Ground-truth outcomes.
    cutoffs : array_like, shape (n,)
        Cut-off probabilities ``pi_1..pi_n``.
    T : float
        Time span of the grasp (``dt = T / n``).
    abort_cost : float
        Abort cost ``R``.

    Returns
    -------
    TimeEstimate
        Mean time per episode and its standard error over episodes; ``(inf, nan)`` when no
        episode ends in success, ``sem`` is NaN with a single episode.
    """
    p, success, cutoffs, first = _checked_first_aborts(p, success, cutoffs)
    if cutoffs.ndim != 1:
        raise ValueError(f"cutoffs must have shape ({p.shape[1]},), got {cutoffs.shape}")
    R = check_positive("abort_cost", abort_cost, strict=False)
    t = abort_points(p.shape[1], T)
    first = first[0]
    n = p.shape[1]
    won = (first == n) & success
    cost = t[np.minimum(first, n - 1)] + np.where(won, 0.0, R)
    ends = np.flatnonzero(won)
    if ends.size == 0:
        return TimeEstimate(np.inf, np.nan)
    episodes = np.diff(np.concatenate(([0.0], np.cumsum(cost)[ends])))
    sem = episodes.std(ddof=1) / np.sqrt(episodes.size) if episodes.size > 1 else np.nan
    return TimeEstimate(float(episodes.mean()), float(sem))
