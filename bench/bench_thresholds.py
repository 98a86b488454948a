"""Benchmark of the threshold searches of Section V: evolutionary baseline vs exact descent.

For each number of abort points ``n`` both searches minimise Prop. 1 (abort paper) with ``P_i`` from
Eq. 5 (abort paper) on the same grasps; the table shows the normalised expected times (``tau / T``),
the seconds each search took, their ratio and Table I's improvement
``(tau_1 - tau_n) / (tau_1 - 1)``, plus ``tau`` of the found cut-offs on held-out grasps
that did not tune them.  Then it times Prop. 1 of Eq. 5 (abort paper) for many candidates at once.

Synthetic data (``synthetic_grasps``): every grasp has a latent outcome, success with
probability ``f = 0.46`` (the paper's baseline ``1 / f = 2.17``).  Along the grasp the
hand gathers Gaussian evidence whose log-likelihood ratio has independent increments with
cumulative information ``I(t) = information * (t / T)^2``: a grasp reveals more of its
outcome the further it goes, and most of it late.  ``p_i`` is the exact posterior
``P(success | evidence up to t_i)``, i.e. calibrated models ``M_i``.  The grasps are drawn
once on the finest grid (the least common multiple of ``n_list``) and every ``n`` reads
the columns at its own ``t_i = i T / n``, so all ``n`` see the same grasps, as when the
paper re-discretises the same recorded signatures.

Usage::

    .venv/bin/python bench/bench_thresholds.py --K 100 --seed 0 --n-list 1,2,4,8,16

``run(p, success, n_list, ...)`` takes recorded data: ``p`` either a mapping
``{n: array (K, n)}`` (one set of models per ``n``) or one array ``(K, N)`` on a fine grid
with ``N`` divisible by every ``n``.  Prints only; no asserts, no files.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Mapping

import numpy as np
from grasplog.replay.chain import baseline_expected_time, improvement
from grasplog.replay.synthetic import synthetic_grasps
from grasplog.replay.thresholds import objective, search_evolutionary, search_exact_coordinate


def columns_for(p, n: int) -> np.ndarray:
    """The ``(K, n)`` probabilities at ``t_i = i T / n`` from a mapping or a fine grid."""
    if isinstance(p, Mapping):
        return np.asarray(p[n])
    p = np.asarray(p)
    if p.shape[1] % n:
        raise ValueError(f"fine grid of {p.shape[1]} abort points is not divisible by n = {n}")
    step = p.shape[1] // n
    return p[:, step - 1 :: step]


def run(
    p,
    success,
    n_list,
    T: float = 1.0,
    abort_cost: float = 0.0,
    seed: int = 0,
    maxiter: int = 200,
    popsize: int = 15,
    p_test=None,
    success_test=None,
) -> list[dict]:
    """Both searches per ``n`` on the same grasps; one row of results per ``n``.

    Parameters
    ----------
    p : Mapping[int, array_like] or array_like, shape (K, N)
        Success probabilities per ``n`` (see :func:`columns_for`).
    success : array_like of bool, shape (K,)
        Ground-truth outcomes.
    n_list : iterable of int
        Numbers of abort points.
    T : float
        Grasp duration (``dt = T / n``); taus are reported divided by ``T``.
    abort_cost : float
        Abort cost ``R``.
    seed : int
        Seed of the evolutionary search.
    maxiter, popsize : int
        Differential evolution settings.
    p_test, success_test : optional
        Held-out grasps (same layout as ``p``) on which the found cut-offs are evaluated.

    Returns
    -------
    list of dict
        Keys ``n, tau_evo, sec_evo, tau_exact, sec_exact, ratio, impr_evo, impr_exact``
        (taus in units of ``T``), plus ``test_evo, test_exact, test_base`` with held-out
        grasps.
    """
    tau_1 = baseline_expected_time(success, T, abort_cost) / T
    test_1 = None
    if p_test is not None:
        test_1 = baseline_expected_time(success_test, T, abort_cost) / T
    rows = []
    for n in n_list:
        pn, dt = columns_for(p, n), T / n
        evo = search_evolutionary(
            pn, success, dt, abort_cost, seed=seed, maxiter=maxiter, popsize=popsize
        )
        exact = search_exact_coordinate(pn, success, dt, abort_cost)
        row = {
            "n": n,
            "tau_evo": evo.tau / T,
            "sec_evo": evo.seconds,
            "tau_exact": exact.tau / T,
            "sec_exact": exact.seconds,
            "ratio": evo.seconds / exact.seconds,
            "impr_evo": improvement(tau_1, evo.tau / T),
            "impr_exact": improvement(tau_1, exact.tau / T),
        }
        if p_test is not None:
            pt = columns_for(p_test, n)
            row["test_base"] = test_1
            for name, result in (("test_evo", evo), ("test_exact", exact)):
                row[name] = objective(pt, success_test, result.cutoffs, dt, abort_cost) / T
        rows.append(row)
    return rows


def format_table(rows: list[dict]) -> str:
    """Fixed-width text table of :func:`run`'s rows."""
    keys = list(rows[0])
    lines = ["  ".join(f"{k:>10}" for k in keys)]
    for row in rows:
        lines.append("  ".join(_cell(row[k]) for k in keys))
    return "\n".join(lines)


def _cell(value) -> str:
    if isinstance(value, (int, np.integer)):
        return f"{value:>10d}"
    if not np.isfinite(value):
        return f"{value!s:>10}"
    return f"{value:>10.4f}"


def evaluations_per_second(M: int = 10_000, n: int = 16, K: int = 100, seed: int = 0):
    """Prop. 1 of Eq. 5 (abort paper) for ``M`` candidate cut-offs in one call, per second."""
    rng = np.random.default_rng(seed)
    p, success = synthetic_grasps(K, n, rng)
    cutoffs = rng.uniform(0.0, 0.5, size=(M, n))
    objective(p, success, cutoffs, 1 / n)  # warm up
    best = math.inf
    for _ in range(3):
        started = time.perf_counter()
        objective(p, success, cutoffs, 1 / n)
        best = min(best, time.perf_counter() - started)
    return M / best


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--K", type=int, default=100, help="grasps that tune the cut-offs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-list", default="1,2,4,8,16,32,64,128")
    parser.add_argument("--abort-cost", type=float, default=0.0, help="R in units of T")
    parser.add_argument("--maxiter", type=int, default=200, help="differential evolution")
    parser.add_argument("--popsize", type=int, default=15, help="differential evolution")
    parser.add_argument("--K-test", type=int, default=20_000, help="held-out grasps")
    args = parser.parse_args(argv)
    n_list = [int(v) for v in args.n_list.split(",")]
    fine = math.lcm(*n_list)
    rng = np.random.default_rng(args.seed)
    p, success = synthetic_grasps(args.K, fine, rng)
    p_test, success_test = synthetic_grasps(args.K_test, fine, rng)
    print(
        f"K = {args.K} tuning grasps (f = {success.mean():.3f}), {args.K_test} held-out, "
        f"R = {args.abort_cost}, seed = {args.seed}, differential evolution maxiter = "
        f"{args.maxiter}, popsize = {args.popsize}; taus in units of T"
    )
    rows = run(
        p,
        success,
        n_list,
        abort_cost=args.abort_cost,
        seed=args.seed,
        maxiter=args.maxiter,
        popsize=args.popsize,
        p_test=p_test,
        success_test=success_test,
    )
    print(format_table(rows))
    rate = evaluations_per_second(seed=args.seed)
    print(f"Prop. 1 of Eq. 5, M = 10000 candidates, n = 16, K = 100: {rate:,.0f} per second")


if __name__ == "__main__":
    main()
