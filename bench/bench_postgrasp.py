"""Benchmark of the post-grasp framework: fitting each model, and deciding one grasp.

Times, in one run on the same data:

* fitting the sensing model ``P(x|z)`` (Eq. 2: KDE prior + GP ``mu(x)``, ``sigma(x)``) for
  ``N`` grasps, and the task requirement ``phi`` (GP on ``n`` trial outcomes);
* building the ``(G, G)`` matrix ``phi(action_error(x_g, p_h))`` with the structured
  lattice (:func:`grasplog.analytics.postgrasp.requirement.planar_requirement_matrix`) side by side with the
  direct evaluation of ``phi`` on all ``G^2`` pairs, on a grid small enough for the
  direct way; the ratio is printed;
* deciding one grasp: its posterior on the grid, Eq. 3 for every action ``p`` on the
  grid, the best ``p``, one at a time and batched.

Sensing data: the single-marker grasps of ``--session`` (real encoders), or synthetic
states and readings. Trial outcomes are drawn from a known ``phi`` (no MuJoCo: the
physics is timed by the recorder's benchmarks). Prints only; no asserts, no files.

Usage::

    .venv/bin/python bench/bench_postgrasp.py --session sessions/s1000 --trials 1000
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from grasplog.analytics.postgrasp.decision import decide, success_probabilities
from grasplog.analytics.postgrasp.grid import StateGrid
from grasplog.analytics.postgrasp.requirement import TaskRequirement, planar_requirement_matrix
from grasplog.analytics.postgrasp.sensing import SensingModel
from grasplog.analytics.postgrasp.states import state_grid
from grasplog.schemas.ground.inhand import action_error


def sensing_data(session: Path | None, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    if session is not None:
        import grasplog.recorder  # noqa: F401  (MUJOCO_GL before anything imports mujoco)
        from grasplog.analytics.postgrasp.states import grasp_states
        from grasplog.schemas.recording.reader import read_session

        s = grasp_states(read_session([session]))
        return s.label[:n], s.z[:n]
    rng = np.random.default_rng(seed)
    x = np.c_[rng.normal(0, 0.015, (n, 2)), rng.uniform(0, np.pi, n)]
    z = np.c_[
        1.7 + 0.01 * rng.normal(size=n),
        1.2 + 5 * x[:, :2] @ rng.normal(size=(2, 4)) + 0.1 * np.cos(2 * x[:, 2])[:, None],
    ] + rng.normal(0, 0.02, (n, 5))
    return x, z


def true_phi(e: np.ndarray) -> np.ndarray:
    """A placing-like requirement: tilt matters most, lateral a little."""
    return np.exp(-0.5 * (e[:, 2] / 0.12) ** 2 - 0.5 * (e[:, 1] / 0.03) ** 2)


def timed(fn, repeat: int = 1):
    t0 = time.perf_counter()
    for _ in range(repeat):
        out = fn()
    return out, (time.perf_counter() - t0) / repeat


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", type=Path, default=None, help="use its single-marker grasps")
    ap.add_argument("--sensing", type=int, default=600, help="grasps for the sensing model")
    ap.add_argument("--gp-samples", type=int, default=1000)
    ap.add_argument("--trials", type=int, default=1000, help="trials for phi")
    ap.add_argument("--grid", default="16,16,24", help="state grid cells")
    ap.add_argument("--small-grid", default="8,8,12", help="grid for the direct-vs-lattice ratio")
    ap.add_argument("--decisions", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    shape = tuple(int(v) for v in args.grid.split(","))

    x, z = sensing_data(args.session, args.sensing, args.seed)
    grid = state_grid(x, shape)
    lo, hi = np.asarray(grid.lower), np.asarray(grid.upper)
    keep = np.all((x[:, :2] >= lo[:2]) & (x[:, :2] <= hi[:2]), axis=1)
    x, z = x[keep], z[keep]
    print(f"grid {shape} = {grid.size} cells; {len(x)} sensing grasps"
          + (f" from {args.session}" if args.session else " (synthetic)"))  # fmt: skip

    sensing, t_sens = timed(
        lambda: SensingModel(grid, max_gp_samples=args.gp_samples, seed=args.seed).fit(x, z)
    )
    print(f"fit sensing model (Eq. 2), N = {len(x)}: {t_sens:.2f} s")

    rng = np.random.default_rng(args.seed + 1)
    e = rng.uniform(-1, 1, (args.trials, 3)) * [0.02, 0.02, 0.35]
    y = rng.random(args.trials) < true_phi(e)
    req, t_req = timed(lambda: TaskRequirement(grid, error_model="planar").fit(e, y))
    print(f"fit task requirement phi, n = {args.trials} trials: {t_req:.2f} s")

    matrix, t_mat = timed(lambda: planar_requirement_matrix(req.phi, grid))
    print(f"requirement matrix ({grid.size} x {grid.size}, lattice): {t_mat:.2f} s, "
          f"{matrix.nbytes / 2**20:.0f} MiB")  # fmt: skip

    small = StateGrid(grid.lower, grid.upper, tuple(int(v) for v in args.small_grid.split(",")),
                      grid.periodic)  # fmt: skip
    pts = small.points()

    def direct():
        errs = action_error(pts[:, None, :], pts[None, :, :]).reshape(-1, 3)
        return req.phi(errs).reshape(small.size, small.size)

    m_direct, t_direct = timed(direct)
    m_lattice, t_lattice = timed(lambda: planar_requirement_matrix(req.phi, small))
    print(f"small grid {small.shape} = {small.size} cells: direct G^2 phi {t_direct:.2f} s, "
          f"lattice {t_lattice:.3f} s -> {t_direct / t_lattice:.0f}x faster; "
          f"max |diff| {np.abs(m_direct - m_lattice).max():.1e}")  # fmt: skip

    zs = z[rng.integers(0, len(z), args.decisions)]
    req._matrices[grid] = matrix
    _, t_one = timed(lambda: [decide(sensing.posterior(zz), req, grid) for zz in zs[:20]])
    t_one /= 20
    (_, t_post) = timed(lambda: sensing.posterior(zs))
    posts = sensing.posterior(zs)
    _, t_eq3 = timed(lambda: success_probabilities(posts, matrix, grid))
    print(f"decide one grasp (posterior + Eq. 3 over all {grid.size} p + argmax): "
          f"{1e3 * t_one:.1f} ms; batched {args.decisions}: posterior "
          f"{1e3 * t_post / args.decisions:.2f} ms + Eq. 3 {1e3 * t_eq3 / args.decisions:.2f} ms "
          "per grasp")  # fmt: skip


if __name__ == "__main__":
    main()
