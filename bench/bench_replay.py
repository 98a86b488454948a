"""Wall time of ``grasplog replay`` on recorded sessions: cross-fitted vs paper protocol.

    .venv/bin/python bench/bench_replay.py [SESSION ...] [--grasps K] [--seed 0]

Reads the sessions once (default ``sessions/s7`` and ``sessions/s11``: 2000 grasps), then
times :func:`grasplog.replay.protocol.run_protocol` on the first ``--grasps`` usable grasps (all by
default) with the abort points of Table I (``--abort-points``, default 1..64), side by
side in one run:

* ``crossfit`` -- the default ``ReplayConfig()`` (cross-fitting of ``folds`` models per
  abort point, policies chosen by cross-validation, information curve), model fits on
  ``--workers`` processes (0 = one per core);
* ``paper`` -- ``ReplayConfig(protocol="paper")`` on the same grasps (train / tune /
  held-out split, one model per abort point, exact search).

Prints the seconds of each, their stage breakdown (``result.seconds``), the models fitted
and the ratio to the ``--target`` (120 s: a replay of 2000 grasps should take two
minutes).  With ``--searches``, also the evolutionary vs exact cut-off searches of
``bench_thresholds.run`` on the paper protocol's tuning grasps.  Prints only; never run as
a test.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

from sklearn.exceptions import ConvergenceWarning

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_thresholds import format_table, run  # noqa: E402
from grasplog.replay.config import ReplayConfig
from grasplog.replay.protocol import run_protocol
from replay_sessions import read_grasps, replay_parser  # noqa: E402

TARGET_S = 120.0


def timed(signature, success, cfg: ReplayConfig, rate: float):
    """``(seconds, result)`` of one ``run_protocol`` call."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        t0 = time.perf_counter()
        result = run_protocol(signature, success, cfg, rate=rate)
        return time.perf_counter() - t0, result


def format_times(runs: dict, target: float) -> str:
    """One line per protocol: total, stages, models, ratio to the target."""
    stages = list(dict.fromkeys(k for _, r in runs.values() for k in r.seconds))
    head = ["protocol", "total s", *(f"{k} s" for k in stages), "models", f"/ {target:.0f} s"]
    lines = [head]
    for name, (total, r) in runs.items():
        n_models = sum(len(v) for v in r.models.models.values())
        lines.append(
            [
                name,
                f"{total:.1f}",
                *(f"{r.seconds[k]:.1f}" if k in r.seconds else "-" for k in stages),
                str(n_models),
                f"{total / target:.2f}",
            ]
        )
    widths = [max(len(row[j]) for row in lines) for j in range(len(head))]
    return "\n".join(
        "  ".join(
            c.rjust(w) if j else c.ljust(w)
            for j, (c, w) in enumerate(zip(row, widths, strict=True))
        )
        for row in lines
    )


def main() -> None:
    ap = replay_parser(
        __doc__, "1,2,4,8,16,32,64", "the n of Table I", "split, fold and search seed"
    )
    ap.add_argument("--workers", type=int, default=0, help="model-fitting processes (0 = cores)")
    ap.add_argument(
        "--protocols", default="crossfit,paper", help="which protocols to time (comma-separated)"
    )
    ap.add_argument("--target", type=float, default=TARGET_S, help="target seconds (ratio)")
    ap.add_argument(
        "--searches",
        action="store_true",
        help="also compare the evolutionary and exact searches on the paper's tuning grasps",
    )
    args = ap.parse_args()
    n_list = tuple(int(v) for v in args.abort_points.split(","))
    protocols = [p.strip() for p in args.protocols.split(",") if p.strip()]

    load0 = os.getloadavg()[0]
    data, K, read_s = read_grasps(args)
    signature, success = data.signature[:K], data.success[:K]
    rate = data.rate
    print(
        f"read {len(data)} grasps ({len(data.damaged)} damaged left out) from "
        f"{', '.join(str(s) for s in args.sessions)} in {read_s:.1f} s; using K = {K} "
        f"(success rate {success.mean():.3f}), signature {signature.shape[1:]} at {rate:g} Hz"
    )
    print(
        f"abort points n = {','.join(map(str, n_list))}; seed {args.seed}; "
        f"bootstrap {args.bootstrap}; workers {args.workers or os.cpu_count()} "
        f"(crossfit fits only: the paper protocol fits in one process)\n"
    )

    runs = {}
    for name in protocols:
        cfg = ReplayConfig(
            abort_points=n_list,
            protocol=name,
            seed=args.seed,
            bootstrap=args.bootstrap,
            workers=args.workers,
        )
        runs[name] = timed(signature, success, cfg, rate)
        total, r = runs[name]
        print(f"{name}: {total:.1f} s", flush=True)
    print()
    print(format_times(runs, args.target))
    print(
        f"load average (1 min): {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end "
        f"({os.cpu_count()} cores; other work on the machine slows every stage)"
    )
    if "crossfit" in runs and "paper" in runs:
        print(f"\ncrossfit / paper: {runs['crossfit'][0] / runs['paper'][0]:.2f}")

    print("\nheld-out tau per n (each protocol on its own held-out quarter; crossfit: its policy):")
    head = "n".rjust(3) + "".join(f"  {name:>16}" for name in runs)
    print(head)
    for k, n in enumerate(sorted(n_list)):
        cells = []
        for _, r in runs.values():
            row = r.rows[k]
            tag = f" {row.policy[:5]}" if row.policy else ""
            cells.append(f"{row.holdout.tau:.3f}{tag}" if row.holdout else "-")
        print(f"{n:>3}" + "".join(f"  {c:>16}" for c in cells))
    for name, (_, r) in runs.items():
        print(f"baseline 1/f on {name} held-out grasps: {r.baseline_tau_holdout:.3f}")

    if args.searches and "paper" in runs:
        r = runs["paper"][1]
        tune, hold = r.split.tune, r.split.holdout
        rows = run(
            {n: r.probabilities[n][tune] for n in n_list},
            success[tune],
            n_list,
            seed=args.seed,
            p_test={n: r.probabilities[n][hold] for n in n_list},
            success_test=success[hold],
        )
        print(f"\nsearches on the paper's {len(tune)} tuning grasps (held-out: {len(hold)}):")
        print(format_table(rows))


if __name__ == "__main__":
    main()
