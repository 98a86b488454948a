"""Reading a session: mcap's record walk vs the fast one, and the signature matrix (prints).

1. the records of the same grasp files walked by mcap's ``StreamReader`` and by
   :func:`grasplog.schemas.recording.records.records`, file by file alternately (same CRC checks);
2. ``read_session`` (the signature matrix) over the whole session with each walk in
   one process, and with the fast walk on ``--workers`` processes (what ``replay``
   does), per grasp and extrapolated to 8000 grasps (target < 15 s);
3. ``session_info`` (``grasplog info``): every file through its MCAP summary
   (:mod:`grasplog.schemas.recording.summary`) against every file read whole, side by side.

    .venv/bin/python bench/bench_reader.py sessions/s7
    .venv/bin/python bench/bench_reader.py sessions/s7 sessions/s11 sessions/s13
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from grasplog.analytics import info as info_mod
from grasplog.analytics.info import session_info
from grasplog.schemas.recording import records as mcap_records
from grasplog.schemas.recording.layout import grasp_files
from grasplog.schemas.recording.reader import read_session
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader


def _library_records(
    f, record_size_limit: int = mcap_records.RECORD_SIZE_LIMIT, topics=None, skipped=None
):
    """mcap's walk in place of :func:`grasplog.schemas.recording.records.records`, with the same
    selection of topics applied to what it yields (mcap builds every record first)."""
    reader = StreamReader(f, validate_crcs=True, record_size_limit=record_size_limit)
    skipped = skipped if skipped is not None else mcap_records.Skipped()
    wanted: set[int] = set()
    for record in reader.records:
        if isinstance(record, Channel):
            skipped.channel(record)
            if topics is None or record.topic in topics:
                wanted.add(record.id)
        if isinstance(record, Message) and record.channel_id not in wanted:
            skipped.note_message(record)
            continue
        yield record


def _walk(path: Path, fast: bool) -> int:
    with open(path, "rb") as f:
        it = mcap_records.records(f) if fast else _library_records(f)
        return sum(1 for _ in it)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sessions", type=Path, nargs="+", help="one or more sessions, read together")
    ap.add_argument("--walk", type=int, default=200, help="files in the record-walk comparison")
    ap.add_argument("--workers", type=int, default=2, help="processes of the parallel read")
    args = ap.parse_args()
    files = grasp_files(args.sessions[0])[: args.walk]
    spent = {False: 0.0, True: 0.0}
    for path in files:
        for fast in (False, True):
            t0 = time.perf_counter()
            _walk(path, fast)
            spent[fast] += time.perf_counter() - t0
    n = len(files)
    print(
        f"record walk, {n} files: mcap {spent[False] / n * 1e3:.2f} ms/file, "
        f"fast {spent[True] / n * 1e3:.2f} ms/file, speed-up {spent[False] / spent[True]:.2f}x"
    )
    fast_walk = mcap_records.records
    runs = (
        ("mcap walk, 1 process", _library_records, 1),
        ("fast walk, 1 process", fast_walk, 1),
        (f"fast walk, {args.workers} processes", fast_walk, args.workers),
    )
    for name, walk, workers in runs:
        mcap_records.records = walk  # what schemas.recording.reader reads the files with
        try:
            t0 = time.perf_counter()
            data = read_session(args.sessions, workers=workers)
            seconds = time.perf_counter() - t0
        finally:
            mcap_records.records = fast_walk
        k = len(data) + len(data.damaged)
        print(
            f"read_session, {name}: {k} grasps in {seconds:.1f} s ({seconds / k * 1e3:.2f} "
            f"ms/grasp; 8000 grasps ~ {seconds / k * 8000:.0f} s, target < 15 s)"
        )
    spent, real_glance = {}, info_mod.glance
    for name, summary in (("every file read whole", False), ("through the summary", True)):
        info_mod.glance = real_glance if summary else (lambda path, session_id=None: None)
        try:
            t0 = time.perf_counter()
            for session in args.sessions:
                session_info(session)
            spent[name] = time.perf_counter() - t0
        finally:
            info_mod.glance = real_glance
        print(
            f"session_info, {name}: {spent[name]:.1f} s ({spent[name] / k * 1e3:.2f} ms/grasp; "
            f"8000 grasps ~ {spent[name] / k * 8000:.0f} s)"
        )
    whole, fast = spent.values()
    print(f"info through the summary: {whole / fast:.1f}x faster")


if __name__ == "__main__":
    main()
