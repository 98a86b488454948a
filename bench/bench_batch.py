"""MuJoCo's batch API against a plain loop and a process pool, on the grasps' own physics
(prints; asserts nothing).

The same K grasps (their start states and control schedules, :class:`GraspSimulator`)
are stepped bare, with nothing recorded, three ways:

1. a plain loop, one ``MjData``, one grasp after the other, in this process;
2. ``mujoco.batch.Batch(model, nsim=K, nthread=N)``: the K grasps in lockstep on a thread
   pool of MuJoCo's own (one Python call per control tick for all of them), checked bit
   for bit against the loop;
3. a process pool of N workers, each stepping whole grasps as in 1.

    .venv/bin/python bench/bench_batch.py --grasps 8 --threads 2
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor

import mujoco
import mujoco.batch
import numpy as np
from grasplog.recorder.config import SceneParams
from grasplog.recorder.grasp import GraspSimulator
from grasplog.recorder.scene import settle_bin_pool

#: the integration state a grasp starts from (what mj_getState's mjSTATE_INTEGRATION holds)
STATE_FIELDS = (
    "time", "qpos", "qvel", "act", "qacc_warmstart", "ctrl", "qfrc_applied", "xfrc_applied",
    "mocap_pos", "mocap_quat", "eq_active",
)  # fmt: skip

_sim: dict = {}


def _start(sim: GraspSimulator, grasp_id: int) -> tuple[dict, np.ndarray]:
    """The state grasp ``grasp_id`` starts from and its control targets."""
    *_, targets = sim.start(grasp_id)
    d = sim.data
    return {f: np.array(getattr(d, f), dtype=float) for f in STATE_FIELDS}, targets


def _loop(sim: GraspSimulator, state: dict, targets: np.ndarray) -> np.ndarray:
    m, d, ids = sim.model, sim.data, sim.control_ids
    for f, value in state.items():
        if f == "time":
            d.time = float(value)
        else:
            getattr(d, f)[...] = value
    for k in range(len(targets)):
        d.ctrl[ids] = targets[k]
        mujoco.mj_step(m, d, nstep=sim.substeps)
    return d.qpos.copy()


def _worker_init(params: SceneParams, seed: int, pool: np.ndarray) -> None:
    _sim["sim"] = GraspSimulator(params, seed, pool)


def _worker_grasp(grasp_id: int) -> np.ndarray:
    sim = _sim["sim"]
    return _loop(sim, *_start(sim, grasp_id))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=8, help="K, grasps per measurement")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="N")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    params = SceneParams()
    pool = settle_bin_pool(params, args.seed)
    sim = GraspSimulator(params, args.seed, pool)
    starts = [_start(sim, g) for g in range(args.grasps)]

    t0 = time.perf_counter()
    loop = [_loop(sim, state, targets) for state, targets in starts]
    t_loop = time.perf_counter() - t0

    batch = mujoco.batch.Batch(sim.model, nsim=args.grasps, nthread=args.threads)
    views = {f: batch.bind(f) for f in STATE_FIELDS if f in mujoco.batch.DATA_FIELDS}
    for i, (state, _) in enumerate(starts):
        for f, view in views.items():
            view[i] = state[f]
    ctrl = batch.bind("ctrl")
    targets = np.stack([t for _, t in starts])  # (K, ticks, 5)
    ids = sim.control_ids
    t0 = time.perf_counter()
    for k in range(targets.shape[1]):
        ctrl[:, ids] = targets[:, k]
        batch.step(nstep=sim.substeps)
    t_batch = time.perf_counter() - t0
    qpos = batch.bind("qpos")
    same = all(np.array_equal(qpos[i], loop[i]) for i in range(args.grasps))

    with ProcessPoolExecutor(
        args.threads, initializer=_worker_init, initargs=(params, args.seed, pool)
    ) as ex:
        list(ex.map(_worker_grasp, range(args.threads)))  # start the workers
        t0 = time.perf_counter()
        pooled = list(ex.map(_worker_grasp, range(args.grasps)))
        t_pool = time.perf_counter() - t0
    same_pool = all(np.array_equal(a, b) for a, b in zip(pooled, loop, strict=True))

    K = args.grasps
    print(
        f"{K} grasps of seed {args.seed}, {sim.n_ticks * sim.substeps} mj_step each, "
        f"{params.n_markers} markers, MuJoCo {mujoco.__version__}, cores: {os.cpu_count()}"
    )
    print(f"plain loop, 1 process        : {K / t_loop:6.2f} grasps/s  (1.00x)")
    print(
        f"mujoco.batch, {args.threads} threads      : {K / t_batch:6.2f} grasps/s  "
        f"({t_loop / t_batch:.2f}x; bit-identical to the loop: {same})"
    )
    print(
        f"process pool, {args.threads} workers      : {K / t_pool:6.2f} grasps/s  "
        f"({t_loop / t_pool:.2f}x; bit-identical to the loop: {same_pool})"
    )


if __name__ == "__main__":
    main()
