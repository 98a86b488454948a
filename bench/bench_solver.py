"""MuJoCo constraint solvers on the same grasps, side by side (prints only).

The scene simulates Newton (scene version 2).  This measures what another solver would
buy and what it would cost in fidelity: the same grasps (same seed, the same bin pool
settled by Newton) are stepped bare (no recording) with each solver, interleaved so that
machine noise hits all alike, and the physics is checked for sanity: the share of steps
whose solver stopped at its iteration cap (not converged), the deepest penetration of
any contact during the grasp, the markers' largest speed 0.1 s after a settled bin is
released (a bin at rest should stay at rest), and the held-marker counts.

    .venv/bin/python bench/bench_solver.py --grasps 8
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from recorder.config import SceneParams
from recorder.grasp import GraspSimulator, mujoco
from recorder.scene import settle_bin_pool

#: (label, solver, iteration cap): the scene's Newton, and CG at the same and a higher cap
VARIANTS = (
    ("newton/30", mujoco.mjtSolver.mjSOL_NEWTON, 30),
    ("cg/30", mujoco.mjtSolver.mjSOL_CG, 30),
    ("cg/100", mujoco.mjtSolver.mjSOL_CG, 100),
)


def stepped(sim: GraspSimulator, grasp_id: int) -> tuple[float, float, float]:
    """Seconds, deepest penetration (m) and share of steps at the iteration cap, one grasp."""
    *_, targets = sim.start(grasp_id)
    ids = sim.control_ids
    m, d = sim.model, sim.data
    deepest, seconds, capped = 0.0, 0.0, 0
    for k in range(len(targets)):
        d.ctrl[ids] = targets[k]
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=sim.substeps)
        seconds += time.perf_counter() - t0
        if d.ncon:
            deepest = max(deepest, float(-d.contact.dist[: d.ncon].min()))
        capped += int(d.solver_niter[0] >= m.opt.iterations)
    return seconds, deepest, capped / len(targets)


def released_speed(sim: GraspSimulator, pool: np.ndarray) -> float:
    """Largest marker speed (m/s) 0.1 s after releasing each settled bin of ``pool``."""
    m, d = sim.model, sim.data
    worst = 0.0
    for qpos in pool:
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        mujoco.mj_step(m, d, nstep=int(round(0.1 / m.opt.timestep)))
        worst = max(worst, float(np.abs(d.qvel[sim.index.marker_qvel[:, :3]]).max()))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    params = SceneParams()
    pool = settle_bin_pool(params, args.seed)
    sims, stats = {}, {}
    for label, solver, cap in VARIANTS:
        sim = GraspSimulator(params, args.seed, pool, render=False)
        sim.model.opt.solver = solver
        sim.model.opt.iterations = cap
        sims[label] = sim
        stats[label] = {"s": 0.0, "pen": 0.0, "cap": [], "held": [], "rest": 0.0}
        stats[label]["rest"] = released_speed(sim, pool)
    for g in range(args.grasps):
        for label, sim in sims.items():
            seconds, deepest, capped = stepped(sim, g)
            st = stats[label]
            st["s"] += seconds
            st["pen"] = max(st["pen"], deepest)
            st["cap"].append(capped)
            st["held"].append(len(sim.held_markers()))
    base = stats[VARIANTS[0][0]]["s"]
    print(
        f"{args.grasps} grasps, seed {args.seed}, {params.n_markers} markers, cores: {os.cpu_count()}"
    )
    for label, st in stats.items():
        held = np.bincount(np.minimum(st["held"], 2), minlength=3).tolist()
        print(
            f"{label:10s}: {st['s'] / args.grasps * 1e3:7.1f} ms/grasp ({base / st['s']:.2f}x), "
            f"{100 * np.mean(st['cap']):3.0f}% of steps at the iteration cap, deepest "
            f"penetration {st['pen'] * 1e3:6.1f} mm, released bin {st['rest'] * 1e3:7.1f} mm/s, "
            f"held 0/1/2+ {held}"
        )


if __name__ == "__main__":
    main()
