"""Apply one session's abort policy to another session's grasps (no re-fitting).

    python examples/policy_on_another_session.py sessions/s7 sessions/s11

The policy of ``grasplog replay POLICY_SESSION`` (its cut-offs and models, in
``derived/replay``) is re-applied to every grasp of ``OTHER``: the expected time to a
successful grasp per n, against never aborting, on grasps the models never saw.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import grasplog


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy_session", type=Path, help="a session that 'grasplog replay' ran on")
    ap.add_argument("other", type=Path, help="the session to apply its policy to")
    args = ap.parse_args()

    applied = grasplog.apply_policy(args.other, args.policy_session / "derived" / "replay")
    for note in applied.notes:
        print(f"note: {note}")
    r = applied.reapplied
    print(f"{len(r.success)} grasps of {args.other}; never aborting: tau/T = {r.never:.3f}")
    for n, name, ev in r.evaluations:
        lo, hi = ev.tau_ci
        print(
            f"n = {n:>3} ({name}): tau/T = {ev.tau:.3f} [95% CI {lo:.3f}, {hi:.3f}], "
            f"{ev.aborted} of {ev.grasps} grasps aborted early"
        )


if __name__ == "__main__":
    main()
