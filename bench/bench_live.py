"""Live abort-and-retry loop vs plain recording, side by side on the same scene and seed.

Three ways to produce the same N grasps of one seed, one process each (no pool):

* ``record``  -- ``grasplog record``'s worker path (simulate + write);
* ``live, never`` -- ``grasplog run --policy never`` (the loop, no model calls);
* ``live, models`` -- the loop with a replay run's models called at every abort point
  of n, with all cut-offs 0, so every attempt still runs to the end (same work as
  record plus n model calls per attempt): the cost of deciding live.

Prints attempts per second and the ratio to ``record`` (target >= 0.8x). With
``--workers W`` (> 1) also ``record`` and ``live, models`` on a local pool of W workers
(fresh-bin attempts in parallel, written in order by the loop).

    .venv/bin/python bench/bench_live.py --policy sessions/s7/derived/replay --n 16 --grasps 30
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--policy", type=Path, required=True, help="a replay run's directory")
    ap.add_argument("--n", type=int, default=16, help="abort points of the live model calls")
    ap.add_argument("--grasps", type=int, default=30, help="grasps per contender")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--workers", type=int, default=1, help="also on a pool of this many")
    args = ap.parse_args()

    from grasplog.recorder.config import RecordConfig, SceneParams
    from grasplog.recorder.session import record_session
    from grasplog.replay.artifacts import load_policy
    from grasplog.replay.config import RunConfig
    from grasplog.replay.live import AbortRule, run_live
    from grasplog.schemas.ground.pool import LocalBackend

    policy = load_policy(args.policy)
    models = policy.saved["models"]
    scene = SceneParams()
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # settle the bin pool once (cached per directory): copy it so no contender pays it
        warm = tmp / "warm"
        record_session(RecordConfig(out=warm, grasps=1, seed=args.seed, workers=1, scene=scene))
        pool = warm / "bin_pool.npz"

        def fresh(name: str) -> Path:
            d = tmp / name
            d.mkdir()
            (d / "bin_pool.npz").write_bytes(pool.read_bytes())
            return d

        out = fresh("record")
        t0 = time.perf_counter()
        record_session(
            RecordConfig(out=out, grasps=args.grasps, seed=args.seed, workers=1, scene=scene)
        )
        rates["record"] = args.grasps / (time.perf_counter() - t0)
        W = args.workers
        if W > 1:
            out = fresh(f"record_{W}")
            t0 = time.perf_counter()
            record_session(
                RecordConfig(out=out, grasps=args.grasps, seed=args.seed, workers=W, scene=scene)
            )
            rates[f"record, {W} workers"] = args.grasps / (time.perf_counter() - t0)
        with_models = AbortRule(models, args.n, np.zeros(args.n))
        contenders = [("live, never", None, None), ("live, models", with_models, None)]
        if W > 1:
            contenders.append((f"live, models, {W} workers", with_models, LocalBackend(W)))
        for name, live, backend in contenders:
            out = fresh(name.replace(", ", "_").replace(" ", "_"))
            cfg = RunConfig(
                out=out,
                successes=10**6,
                seed=args.seed,
                scene=scene,
                policy={"kind": name},
                max_attempts=args.grasps,
            )
            t0 = time.perf_counter()
            try:
                run_live(cfg, live, backend=backend)
            except Exception as e:  # the attempt limit ends the loop by design
                if "attempts gave" not in str(e):
                    raise
            rates[name] = args.grasps / (time.perf_counter() - t0)
    base = rates["record"]
    print(f"{args.grasps} grasps each, seed {args.seed}, models: n = {args.n}")
    for name, r in rates.items():
        print(f"  {name:<26} {r:6.2f} attempts/s   {r / base:5.2f}x record")
    print("target: live with models >= 0.8x record")
    if W > 1:
        ratio = rates[f"live, models, {W} workers"] / rates["live, models"]
        print(f"live, models: {W} workers {ratio:.2f}x one process")


if __name__ == "__main__":
    main()
