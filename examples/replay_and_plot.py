"""Replay a session offline (Section V) and plot each grasp's p(t) of success.

    python examples/replay_and_plot.py sessions/example --abort-points 1,4,16

Fits the per-abort-point models (PCA + RVM) on the session's grasps, chooses the cut-offs,
prints Table I's held-out column, and draws the cross-fitted probabilities p_i of every
grasp at the largest n (the finest p(t)), successes and failures apart, into ``p_of_t.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import grasplog


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("session", type=Path)
    ap.add_argument("--abort-points", default="1,4,16", help="the n to evaluate, e.g. 1,4,16")
    ap.add_argument("--out", type=Path, default=None, help="the PNG [SESSION/p_of_t.png]")
    args = ap.parse_args()

    points = tuple(int(n) for n in args.abort_points.split(","))
    run = grasplog.replay_sessions(args.session, grasplog.ReplayConfig(abort_points=points))
    result = run.result
    for row in result.rows:
        held = row.holdout
        tau = f"{held.tau:.3f}" if held is not None else "-"
        print(f"n = {row.n:>3}: policy {row.policy or '-':>8}, held-out tau/T = {tau}")
    print(f"never aborting, held-out: tau/T = {result.baseline_tau_holdout:.3f}")
    print(f"recommended: n = {result.recommended}")
    n = max(points)
    p = result.probabilities[n]  # (K, n): p_i of every grasp, from a model that never saw it
    T = run.data.grasp_duration
    t = np.arange(1, n + 1) * T / n
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for k in range(len(p)):
        good = bool(run.success[k])
        ax.plot(t, p[k], "o-", color="tab:green" if good else "tab:red", alpha=0.35, lw=1, ms=3)
    ax.set_xlabel("abort point t_i (s)")
    ax.set_ylabel("p_i = P(success)")
    ax.set_title(f"n = {n}: successes green, failures red ({len(p)} grasps)")
    ax.set_ylim(0, 1)
    out = args.out or args.session / "p_of_t.png"
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    print(f"wrote {out}: {p.size} probabilities of {len(p)} grasps (artefacts in {run.out})")


if __name__ == "__main__":
    main()
