"""Scene version 4 beside version 5, and version 5 with sleeping on and off, on the same
grasps (prints; asserts nothing).

    .venv/bin/python -P bench/bench_sleep.py [--grasps 500] [--seed 7] [--workers 2]

Three simulators step grasps 0..N-1 of one seed (physics only: no rendering, no files),
one row after another, each on ``--workers`` processes:

* ``v4``: scene version 4, its own settled pool (1.5 s of settling, the pile awake);
* ``v5``: scene version 5: the pool settled to rest, every grasp starting with the pile
  asleep (MuJoCo's sleeping islands), woken by the hand;
* ``v5 awake``: the same pool, contacts and grasps with sleeping off, so the pile starts
  awake (at rest, velocities zero).

Printed per row: grasps/s (wall, side by side in this run, and the ratio to ``v4``), the
milliseconds MuJoCo's step takes per grasp, the share of degrees of freedom awake (mean
over a grasp's control ticks), the share of steps whose solver ran to its iteration cap,
the deepest contact penetration, the held-marker histogram and f with its 95% Wilson
interval; then how many single grasps hold a different number of markers with sleeping
off than on, and what 8000 grasps would take at each row's rate.  Sleeping changes the
floating-point path (sleeping bodies are skipped), so single grasps may differ; what
must agree is the outcome distribution (issue 22).
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from grasplog.analytics.stats import wilson_interval
from grasplog.recorder.config import SceneParams
from grasplog.recorder.grasp import GraspSimulator
from grasplog.recorder.scene import settle_bin_pool

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_solver import stepped  # noqa: E402

ROWS = ("v4", "v5", "v5 awake")
_sim: dict = {}


def make_sim(row: str, seed: int, pool: np.ndarray) -> GraspSimulator:
    """The simulator of ``row`` (see the module docstring)."""
    version = 4 if row == "v4" else 5
    sim = GraspSimulator(SceneParams(), seed, pool, render=False, scene_version=version)
    if row == "v5 awake":
        sim.physics = dataclasses.replace(sim.physics, sleep=False)
        sim.model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    return sim


def _init(row: str, seed: int, pool: np.ndarray) -> None:
    _sim["sim"] = make_sim(row, seed, pool)


def _grasp(grasp_id: int) -> tuple[float, float, float, float, int]:
    sim = _sim["sim"]
    seconds, deepest, capped, awake = stepped(sim, grasp_id)
    return seconds, deepest, capped, awake, len(sim.held_markers())


def run_row(row: str, seed: int, grasps: int, workers: int, pool: np.ndarray) -> dict:
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(workers, _init, (row, seed, pool)) as workers_pool:
        out = workers_pool.map(_grasp, range(grasps), chunksize=8)
    wall = time.perf_counter() - t0
    seconds, deepest, capped, awake, held = (np.array(c) for c in zip(*out, strict=True))
    return {"wall": wall, "step": seconds, "deepest": deepest.max(), "capped": capped.mean(),
            "awake": awake.mean(), "held": held}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=500)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    a = ap.parse_args()
    if a.grasps < 1 or a.workers < 1:
        ap.error("--grasps and --workers must be at least 1")
    params = SceneParams()
    pools = {4: settle_bin_pool(params, a.seed, version=4)}
    pools[5] = settle_bin_pool(params, a.seed, version=5)
    print(
        f"MuJoCo {mujoco.__version__}, {a.grasps} grasps of seed {a.seed}, {params.n_markers} "
        f"markers, {a.workers} processes on {os.cpu_count()} cores"
    )
    rows = {}
    for row in ROWS:
        rows[row] = run_row(row, a.seed, a.grasps, a.workers, pools[4 if row == "v4" else 5])
        r = rows[row]
        rate = a.grasps / r["wall"]
        held = np.bincount(np.minimum(r["held"], 2), minlength=3)
        ones = int(held[1])
        lo, hi = wilson_interval(ones, a.grasps)
        print(
            f"{row:9s}: {rate:5.2f} grasps/s ({rate / (a.grasps / rows['v4']['wall']):.2f}x v4), "
            f"step {1e3 * r['step'].mean():5.0f} ms/grasp, {100 * r['awake']:3.0f}% of dofs "
            f"awake, {100 * r['capped']:4.1f}% of steps at the cap, deepest penetration "
            f"{1e3 * r['deepest']:4.1f} mm, held 0/1/2+ {held.tolist()}, f {ones / a.grasps:.3f} "
            f"[{lo:.3f}, {hi:.3f}], 8000 grasps in {8000 / rate / 60:4.1f} min",
            flush=True,
        )
    on, off = rows["v5"]["held"], rows["v5 awake"]["held"]
    print(
        f"sleeping on vs off: {int(np.sum(on != off))} of {a.grasps} grasps hold another "
        f"number of markers ({int(np.sum(np.minimum(on, 2) != np.minimum(off, 2)))} another "
        "outcome class 0/1/2+)"
    )


if __name__ == "__main__":
    main()
