"""The grasp-motion study's target: a study of N trials x K grasps over three motion
parameters, its wall and CPU time, and the pruner's savings (grasps recorded vs N x K)
(prints; asserts nothing).

The target is 30 trials x 200 grasps in under 30 minutes on a 2-core machine:

    .venv/bin/python -P bench/bench_study.py --trials 30 --grasps 200 --out /tmp/study30

A smaller study measures the same things (say what load it ran under):

    .venv/bin/python -P bench/bench_study.py --trials 8 --grasps 80 --chunk 20 --confirm 0

Run twice with the same ``--out``, the second call finds every trial finished and only
reports (and confirms, with ``--confirm``).
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from pathlib import Path

from grasplog.analytics.study.config import StudyConfig
from grasplog.analytics.study.motion import DEFAULT_PARAMS, parse_params
from grasplog.analytics.study.run import best_trial, run_study
from grasplog.replay.config import ReplayConfig


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--params", default=DEFAULT_PARAMS)
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--grasps", type=int, default=200)
    ap.add_argument("--chunk", type=int, default=50)
    ap.add_argument("--startup-trials", type=int, default=5)
    ap.add_argument("--confirm", type=int, default=0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--abort-points", default="1,2,4,8,16,32,64")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--no-prune", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("/tmp/grasplog_bench_study"))
    a = ap.parse_args()
    cfg = StudyConfig(
        out=a.out, params=parse_params(a.params), trials=a.trials, grasps=a.grasps,
        chunk=a.chunk, startup_trials=a.startup_trials, confirm=a.confirm, seed=a.seed,
        workers=a.workers, prune=not a.no_prune,
        replay=ReplayConfig(
            abort_points=tuple(int(n) for n in a.abort_points.split(",")), folds=a.folds
        ),
    )  # fmt: skip
    print(f"study: {a.trials} trials x {a.grasps} grasps, chunk {a.chunk}, seed {a.seed}, "
          f"params {a.params}, workers {a.workers or os.cpu_count()}, load "
          f"{os.getloadavg()[0]:.1f} at start")  # fmt: skip
    t0, c0 = time.perf_counter(), _cpu()

    def on_trial(trial, best):
        a_ = trial.user_attrs
        print(
            f"  trial {trial.number:3d} slot {a_.get('index')}: {trial.state.name.lower():8s} "
            f"{a_.get('grasps_done', 0):4d} grasps, f {a_.get('successes', 0)}/"
            f"{a_.get('grasps_done', 0)}, value {trial.value}, "
            f"{time.perf_counter() - t0:7.1f} s",
            flush=True,
        )

    done = run_study(cfg, on_trial=on_trial)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    counted = [r for r in done.trials if r["state"] != "FAIL" or r["error"]]
    recorded = sum(r["grasps"] for r in counted)
    pruned = sum(r["state"] == "PRUNED" for r in done.trials)
    full = len(counted) * a.grasps
    print(f"wall {wall:.1f} s ({wall / 60:.1f} min), CPU {cpu:.1f} s, load "
          f"{os.getloadavg()[0]:.1f} at the end")  # fmt: skip
    print(f"grasps recorded {recorded} of {full} ({100 * (1 - recorded / full):.1f}% saved "
          f"by the pruner, {pruned} of {len(counted)} trials pruned); this call simulated "
          f"{done.recorded}")  # fmt: skip
    best = best_trial(done.study)
    if best is not None:
        print(f"best: trial {best.number} {best.params}: {best.value:.3f}")
    if done.confirmation is not None:
        for arm, x in done.confirmation.arms.items():
            j = x["judged"]
            print(f"  {arm:8s} {x['motion']}: T {j['T']:.2f} s, f {j['successes']}/"
                  f"{j['grasps']} {x['f_ci']}, {j['seconds']:.2f} s {j['seconds_ci']} with "
                  f"abort (n = {j['n']} {j['policy']}), {j['never_seconds']:.2f} s never")  # fmt: skip
        print(done.confirmation.verdict)


if __name__ == "__main__":
    main()
