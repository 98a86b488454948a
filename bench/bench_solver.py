"""MuJoCo constraint solvers on the same grasps, side by side (prints only).

The scene simulates Newton (since scene version 2).  This measures what another solver would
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
from grasplog.recorder.config import SceneParams
from grasplog.recorder.grasp import GraspSimulator, mujoco
from grasplog.recorder.scene import settle_bin_pool

NEWTON, CG = mujoco.mjtSolver.mjSOL_NEWTON, mujoco.mjtSolver.mjSOL_CG
#: (label, solver, iteration cap, sleep tolerance or None, elliptic cones): the scene's
#: Newton, CG at the same and a higher cap, Newton with MuJoCo's sleeping islands
#: (``mjENBL_SLEEP``) at its default velocity threshold (1e-3) and at 50 and 200 times it
#: (an upper bound of what sleeping could buy: those put markers to sleep that are still
#: moving), and elliptic friction cones with impratio 10 (the modelling guide's advice
#: against slip, issue 22), with and without sleeping
VARIANTS = (
    ("newton/30", NEWTON, 30, None, False),
    ("cg/30", CG, 30, None, False),
    ("cg/100", CG, 100, None, False),
    ("newton+sleep", NEWTON, 30, 1e-3, False),
    ("sleep 0.05", NEWTON, 30, 0.05, False),
    ("sleep 0.2", NEWTON, 30, 0.2, False),
    ("elliptic/10", NEWTON, 30, None, True),
    ("elliptic+sleep", NEWTON, 30, 1e-3, True),
)


def stepped(sim: GraspSimulator, grasp_id: int) -> tuple[float, float, float, float]:
    """Seconds, deepest penetration (m), share of steps at the iteration cap and the mean
    share of degrees of freedom awake, one grasp."""
    *_, targets = sim.start(grasp_id)
    ids = sim.control_ids
    m, d = sim.model, sim.data
    deepest, seconds, capped, awake = 0.0, 0.0, 0, 0
    for k in range(len(targets)):
        d.ctrl[ids] = targets[k]
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=sim.substeps)
        seconds += time.perf_counter() - t0
        if d.ncon:
            deepest = max(deepest, float(-d.contact.dist[: d.ncon].min()))
        capped += int(d.solver_niter[0] >= m.opt.iterations)
        awake += d.nv_awake
    return seconds, deepest, capped / len(targets), awake / len(targets) / m.nv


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
    for label, solver, cap, sleep, elliptic in VARIANTS:
        sim = GraspSimulator(params, args.seed, pool, render=False)
        sim.model.opt.solver = solver
        sim.model.opt.iterations = cap
        if elliptic:
            sim.model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
            sim.model.opt.impratio = 10.0
        if sleep is not None:
            sim.model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
            sim.model.opt.sleep_tolerance = sleep
        sims[label] = sim
        stats[label] = {"s": 0.0, "pen": 0.0, "cap": [], "held": [], "rest": 0.0, "awake": []}
        stats[label]["rest"] = released_speed(sim, pool)
    for g in range(args.grasps):
        for label, sim in sims.items():
            seconds, deepest, capped, awake = stepped(sim, g)
            st = stats[label]
            st["awake"].append(awake)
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
            f"{label:14s}: {st['s'] / args.grasps * 1e3:7.1f} ms/grasp ({base / st['s']:.2f}x), "
            f"{100 * np.mean(st['cap']):3.0f}% of steps at the iteration cap, deepest "
            f"penetration {st['pen'] * 1e3:6.1f} mm, released bin {st['rest'] * 1e3:7.1f} mm/s, "
            f"{100 * np.mean(st['awake']):3.0f}% of dofs awake, held 0/1/2+ {held}"
        )


if __name__ == "__main__":
    main()
