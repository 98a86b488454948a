"""Recorder throughput, measured side by side in one run (prints; asserts nothing).

1. grasps per second of the full recorder (simulate + render + write MCAP), one process;
2. the ratio of that throughput to bare ``mj_step`` over the same steps and controls
   (target >= 0.9: recording should cost little on top of the physics);
3. a session recorded with 2 workers vs 1 (target >= 1.8x on an idle 2-core machine),
   over the whole run and after each worker's first grasp (without starting the workers
   and building their simulators and renderers).

    .venv/bin/python bench/bench_recorder.py --grasps 12
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from grasplog.recorder.config import RecordConfig, SceneParams
from grasplog.recorder.grasp import GraspSimulator, mujoco
from grasplog.recorder.grasp_file import write_grasp
from grasplog.recorder.scene import settle_bin_pool
from grasplog.recorder.session import new_session, record_session
from grasplog.schemas.recording.layout import grasp_path
from grasplog.schemas.recording.writer import encode_jpeg


def bare_steps(sim: GraspSimulator, grasp_id: int) -> None:
    """Only the physics of one grasp: same reset, same control schedule, no recording."""
    *_, targets = sim.start(grasp_id)
    ids = sim.control_ids
    m, d = sim.model, sim.data
    for k in range(len(targets)):
        d.ctrl[ids] = targets[k]
        mujoco.mj_step(m, d, nstep=sim.substeps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=12, help="grasps per measurement")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--skip-workers", action="store_true", help="skip the 1-vs-2 worker run")
    args = ap.parse_args()

    params = SceneParams()
    pool = settle_bin_pool(params, args.seed)
    sim = GraspSimulator(params, args.seed, pool)
    ids = range(args.grasps)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = RecordConfig(out=Path(tmp), grasps=args.grasps, seed=args.seed)
        session = new_session(cfg)
        calib = encode_jpeg(sim.render_calibration(), params.jpeg_quality)
        K = sim.intrinsics()
        sim.run(0)  # warm up the renderer
        # interleave bare and recorded grasps so machine noise hits both alike
        bare = rec = 0.0
        for g in ids:
            t0 = time.perf_counter()
            bare_steps(sim, g)
            bare += time.perf_counter() - t0
            t0 = time.perf_counter()
            write_grasp(grasp_path(tmp, g), sim.run(g), session, calib, K)
            rec += time.perf_counter() - t0
    steps = sim.n_ticks * sim.substeps
    print(
        f"grasps per measurement: {args.grasps}  ({steps} mj_step per grasp, "
        f"{params.n_markers} markers, cores: {os.cpu_count()})"
    )
    print(
        f"bare mj_step      : {args.grasps / bare:6.3f} grasps/s  ({bare / args.grasps * 1e3:7.1f} ms/grasp)"
    )
    print(
        f"recorder (1 proc) : {args.grasps / rec:6.3f} grasps/s  ({rec / args.grasps * 1e3:7.1f} ms/grasp)"
    )
    print(f"ratio recorder/bare throughput: {bare / rec:.3f}  (target >= 0.9)")
    if args.skip_workers:
        return
    times, steady = {}, {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "s"
            cfg = RecordConfig(
                out=out, grasps=args.grasps, seed=args.seed, workers=workers, scene=params
            )
            out.mkdir()
            np.savez(out / "bin_pool.npz", pool=pool, seed=args.seed)  # same pool, no settling
            done: list[float] = []
            t0 = time.perf_counter()
            record_session(cfg, on_grasp=lambda *_, done=done: done.append(time.perf_counter()))
            times[workers] = time.perf_counter() - t0
            # steady state: from each worker's first finished grasp to the last grasp
            steady[workers] = (len(done) - workers) / (done[-1] - done[workers - 1])
    for workers in (1, 2):
        print(
            f"session, {workers} worker{'s' if workers > 1 else ' '}: "
            f"{args.grasps / times[workers]:6.3f} grasps/s over the whole run, "
            f"{steady[workers]:6.3f} after each worker's first grasp"
        )
    print(
        f"speed-up 2 vs 1 workers: {times[1] / times[2]:.2f}x over the whole run (start-up "
        f"included), {steady[2] / steady[1]:.2f}x after it  (target >= 1.8x on an idle "
        "2-core machine)"
    )


if __name__ == "__main__":
    main()
