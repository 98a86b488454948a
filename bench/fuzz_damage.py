"""Damage many copies of a session and count how the reading entry points take it.

Each of ``--sessions`` rounds damages 1-3 grasp files of a small copy of SESSION (kinds
as in ``tests/helpers.py``: truncations, bit flips, zeroed or garbled ranges, empty and
foreign files), then runs the entry points of replay/postgrasp (``read_session``), info
(``session_info``) and view (``read_views``) on it.  Outcomes per damaged file:

- named: the file is reported damaged with a reason and left out, the others are used;
- intact: it reads as usable and equals the undamaged original (damage confined to the
  MCAP summary section, which only repeats the data);
- WRONG: it reads as usable but differs from the original (silent corruption);
- TRACEBACK: an exception other than grasplog's one-line errors escaped.

    .venv/bin/python bench/fuzz_damage.py sessions/s7 --sessions 1000 --seed 0
"""

from __future__ import annotations

import argparse
import collections
import random
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from grasplog.analytics.info import session_info
from grasplog.analytics.view.sources import plan_view, read_views
from grasplog.schemas.ground.errors import GrasplogError
from grasplog.schemas.recording.layout import SESSION_FILE, grasp_files
from grasplog.schemas.recording.reader import read_grasp, read_session
from helpers import DAMAGE_KINDS, damage, reads_the_same  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("session", type=Path, help="a recorded session (read only)")
    ap.add_argument("--sessions", type=int, default=1000, help="damaged sessions to try")
    ap.add_argument("--grasps", type=int, default=6, help="grasps copied into each session")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-view", action="store_true", help="skip the view entry point")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    outcomes: collections.Counter = collections.Counter()
    by_kind: dict[str, collections.Counter] = {k: collections.Counter() for k in DAMAGE_KINDS}
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fuzz_damage_") as tmp:
        copy = Path(tmp) / "s"
        (copy / "grasps").mkdir(parents=True)
        shutil.copy(args.session / SESSION_FILE, copy / SESSION_FILE)
        for p in grasp_files(args.session)[: args.grasps]:
            shutil.copy(p, copy / "grasps" / p.name)
        files = grasp_files(copy)
        originals = {p: p.read_bytes() for p in files}
        clean = {p: read_grasp(p) for p in files}
        for _ in range(args.sessions):
            victims = rng.sample(files, rng.randint(1, 3))
            kinds = {v: rng.choice(DAMAGE_KINDS) for v in victims}
            for v in victims:
                v.write_bytes(damage(originals[v], kinds[v], rng))
            try:
                data = read_session(copy)
                info = session_info(copy)
                skipped: list = []
                if not args.no_view:
                    [v for batch in read_views(plan_view(copy), skipped) for v in batch]
                named = {p for p, _ in data.damaged}
                assert {copy / "grasps" / n for n, _ in info.damaged} == named
                assert len(data) + len(named) == len(files), "an undamaged grasp was lost"
                assert named <= set(victims), "an undamaged file was called damaged"
                for v in victims:
                    if v in named:
                        result = "named"
                    else:
                        result = "intact" if reads_the_same(read_grasp(v), clean[v]) else "WRONG"
                    outcomes[result] += 1
                    by_kind[kinds[v]][result] += 1
            except GrasplogError as e:  # e.g. every grasp damaged: a one-line refusal
                outcomes["refused (no usable grasp)" if "no usable" in str(e) else str(e)] += 1
            except Exception:  # noqa: BLE001 - what this script exists to count
                outcomes["TRACEBACK"] += 1
                traceback.print_exc(limit=-2)
            finally:
                for v in victims:
                    v.write_bytes(originals[v])
    seconds = time.perf_counter() - started
    print(f"{args.sessions} damaged sessions of {len(files)} grasps in {seconds:.0f} s")
    for name, n in sorted(outcomes.items()):
        print(f"  {name:<28} {n}")
    for kind, c in by_kind.items():
        print(f"  {kind:<9} " + ", ".join(f"{k} {n}" for k, n in sorted(c.items())))


if __name__ == "__main__":
    main()
