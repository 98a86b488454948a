"""Record a session and look at its outcomes: how often the hand singulates a marker.

    python examples/record_and_outcomes.py sessions/example --grasps 60

Records ``--grasps`` grasps (or finishes an interrupted recording), prints the outcome
table grouped by the number of markers held, and draws the grasp signature of one
success and one failure into ``signatures.png`` beside the session.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files, no window
import matplotlib.pyplot as plt
import polars as pl

import grasplog


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="session directory")
    ap.add_argument("--grasps", type=int, default=60)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()

    config = grasplog.RecordConfig(out=args.out, grasps=args.grasps, seed=args.seed)
    done = grasplog.record(config, resume=(args.out / "session.json").exists())
    session = done.session
    print(f"{session}: {done.recorded} grasps recorded now, {done.skipped} already there")

    outcomes = session.outcomes()
    print(outcomes.group_by("n_markers").len().sort("n_markers"))
    print(f"success rate f = {outcomes['success'].sum() / outcomes.height:.3f}")

    signatures = session.signatures()
    channels = [c for c in signatures.columns if c == "motor" or c.startswith("finger")]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), sharey=True)
    for ax, success in zip(axes, (True, False), strict=True):
        ids = outcomes.filter(pl.col("success") == success)["grasp_id"]
        if ids.is_empty():
            ax.set_title(f"no {'success' if success else 'failure'} recorded")
            continue
        grasp = signatures.filter(pl.col("grasp_id") == ids[0])
        for c in channels:
            ax.plot(grasp["t"], grasp[c], label=c)
        n = outcomes.filter(pl.col("grasp_id") == ids[0])["n_markers"][0]
        ax.set_title(f"grasp {ids[0]}: {n} marker(s) held")
        ax.set_xlabel("t (s)")
    axes[0].set_ylabel("encoder (rad)")
    axes[0].legend(fontsize=7)
    path = args.out / "signatures.png"
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
