"""Ray vs the local process pool on the same grasps, measured side by side (prints only).

Records the same session (same seed, same settled bin pool) with the local process pool
and with a local Ray instance, both with ``--workers`` workers, alternating the two in
``--rounds`` rounds so that machine noise hits both alike.  Ray's start-up (``ray.init``)
is timed apart: it is paid once per cluster, not per session.  The pool starts its
processes for every session; Ray's worker processes start in the first round and stay.

    .venv/bin/python bench/bench_pool.py --grasps 16 --workers 2
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from grasplog.recorder.config import RecordConfig, SceneParams
from grasplog.recorder.scene import settle_bin_pool
from grasplog.recorder.session import record_session
from grasplog.schemas.ground.pool import LocalBackend, RayBackend, import_ray


def record_with(backend, params: SceneParams, pool: np.ndarray, grasps: int, seed: int) -> float:
    """Seconds to record ``grasps`` grasps into a fresh directory with ``backend``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "s"
        out.mkdir()
        np.savez(out / "bin_pool.npz", pool=pool, seed=seed)  # same pool, no settling
        cfg = RecordConfig(out=out, grasps=grasps, seed=seed, scene=params)
        t0 = time.perf_counter()
        summary = record_session(cfg, backend=backend)
        seconds = time.perf_counter() - t0
        assert summary["recorded"] == grasps
    return seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=16, help="grasps per session")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=2, help="alternating pool/Ray rounds")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    ray = import_ray()
    params = SceneParams()
    pool = settle_bin_pool(params, args.seed)
    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=args.workers, include_dashboard=False, logging_level="ERROR")
    ray_start = time.perf_counter() - t0
    backends = {"pool": LocalBackend(args.workers), "ray": RayBackend(workers=args.workers)}
    times = {"pool": 0.0, "ray": 0.0}
    for _ in range(args.rounds):
        for name, backend in backends.items():
            times[name] += record_with(backend, params, pool, args.grasps, args.seed)
    ray.shutdown()
    n = args.grasps * args.rounds
    print(
        f"{args.grasps} grasps x {args.rounds} rounds, {args.workers} workers, "
        f"cores: {os.cpu_count()}; ray.init took {ray_start:.1f} s (once per cluster)"
    )
    for name in backends:
        print(f"{name:5s}: {n / times[name]:6.3f} grasps/s  ({times[name]:6.1f} s)")
    print(f"ratio Ray/pool throughput: {times['pool'] / times['ray']:.3f}  (target >= 0.9)")


if __name__ == "__main__":
    main()
