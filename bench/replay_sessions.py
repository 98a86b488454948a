"""What the replay benches share: the recorded sessions they read and their common options.

Imported by ``bench_replay.py`` and ``bench_replay_peers.py`` (run as scripts, so this
folder is on ``sys.path``); never by the library.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from grasplog.schemas.recording.reader import SessionData, read_session

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SESSIONS = [ROOT / "sessions" / "s7", ROOT / "sessions" / "s11"]


def replay_parser(doc: str, abort_points: str, abort_help: str, seed_help: str):
    """An argument parser with the options every replay bench takes: the sessions, the
    first ``--grasps``, the ``--abort-points``, ``--seed`` and ``--bootstrap``."""
    ap = argparse.ArgumentParser(
        description=doc.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "sessions",
        nargs="*",
        type=Path,
        default=DEFAULT_SESSIONS,
        help="session directories, read together (default: sessions/s7 sessions/s11)",
    )
    ap.add_argument("--grasps", type=int, default=0, help="use the first K usable grasps (0 = all)")
    ap.add_argument("--abort-points", default=abort_points, help=abort_help)
    ap.add_argument("--seed", type=int, default=0, help=seed_help)
    ap.add_argument("--bootstrap", type=int, default=1000, help="bootstrap resamples (CIs)")
    return ap


def read_grasps(args) -> tuple[SessionData, int, float]:
    """The sessions of ``args`` read together, the number K of grasps to use and the
    seconds the read took."""
    t0 = time.perf_counter()
    data = read_session(args.sessions)
    seconds = time.perf_counter() - t0
    return data, len(data) if args.grasps <= 0 else min(args.grasps, len(data)), seconds
