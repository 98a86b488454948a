"""``grasplog export``: the grasp signatures and outcomes of sessions as plain tables.

Two tables, for pandas / polars / spreadsheet users, written to ``OUT/``:

``signatures.<fmt>``  one row per grasp and signature sample: ``session_id``,
                      ``session`` (directory name), ``grasp_id``, ``t`` (seconds on the
                      common grid over (0, T]), one column per encoder channel (radians,
                      ``motor``, ``finger_0`` ..), ``n_markers``, ``success`` and
                      ``split`` (the replay split, where ``derived/replay`` exists).
``outcomes.<fmt>``    one row per grasp: ``session_id``, ``session``, ``grasp_id``,
                      ``seed``, ``n_markers``, ``success``, ``split``, ``grasp_duration``
                      (T), ``scene_version``, and a sequential bin's state at the
                      grasp's start: ``chain``, ``markers_left``, ``since_refill``,
                      ``refills`` (null for fresh bins).

Sessions are read one batch of grasps at a time into parquet parts under a temporary
directory; the tables are then streamed out of those parts with polars' lazy
``scan_parquet(...).sink_*`` so memory stays at one batch however many sessions are
exported.  Each output is written under a temporary name and moved into place.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
from grasplog.replay.artifacts import replay_splits
from grasplog.schemas.ground.errors import ConfigError, DataError, SessionError
from grasplog.schemas.ground.files import atomic_write
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.layout import grasp_files, load_session
from grasplog.schemas.recording.reader import read_usable

FORMATS = ("parquet", "csv")
#: formats of other tools (:mod:`grasplog.analytics.interop`): ``-o`` is the bag or dataset
INTEROP_FORMATS = ("ros2", "lerobot")
BATCH = 100  # grasps per parquet part


@dataclass
class ExportSummary:
    signatures: Path
    outcomes: Path
    grasps: int
    rows: int
    skipped: list[tuple[str, str]]  # (file, why)


def signature_frame(record, session_id: str, name: str, split: str | None) -> pl.DataFrame:
    """The rows of ``signatures.<fmt>`` of one grasp record: one per signature sample."""
    S = len(record.t)
    sig = {
        "session_id": [session_id] * S,
        "session": [name] * S,
        "grasp_id": np.full(S, record.grasp_id, dtype=np.int64),
        "t": record.t,
    }
    for c, channel in enumerate(record.channels):
        sig[channel] = record.signature[:, c]
    sig |= {
        "n_markers": np.full(S, record.n_markers, dtype=np.int64),
        "success": np.full(S, record.success),
        "split": [split] * S,
    }
    return pl.DataFrame(sig, schema_overrides={"split": pl.Utf8})


def outcome_row(record, session_id: str, name: str, split: str | None) -> dict:
    """The row of ``outcomes.<fmt>`` of one grasp record (:data:`OUTCOME_SCHEMA`)."""
    return {
        "session_id": session_id,
        "session": name,
        "grasp_id": record.grasp_id,
        "seed": record.seed,
        "n_markers": record.n_markers,
        "success": record.success,
        "split": split,
        "grasp_duration": record.grasp_duration,
        "scene_version": record.scene_version,
        **bin_columns(record.metadata),
    }


#: a sequential bin's state at the start of each grasp (recorder/bin.py); null for fresh bins
BIN_COLUMNS = ("chain", "markers_left", "since_refill", "refills")


def bin_columns(metadata: dict) -> dict:
    """The :data:`BIN_COLUMNS` of a grasp file's metadata (None where it has no bin state)."""
    state = json.loads(metadata["bin"]) if "bin" in metadata else {}
    return {name: state.get(name) for name in BIN_COLUMNS}


OUTCOME_SCHEMA = {
    "session_id": pl.Utf8,
    "session": pl.Utf8,
    "grasp_id": pl.Int64,
    "seed": pl.Int64,
    "n_markers": pl.Int64,
    "success": pl.Boolean,
    "split": pl.Utf8,
    "grasp_duration": pl.Float64,
    "scene_version": pl.Int64,
    **{name: pl.Int64 for name in BIN_COLUMNS},
}


def _write_parts(
    meta: dict[Path, dict], parts: Path, progress
) -> tuple[int, int, int, list[tuple[str, str]]]:
    """Parquet parts of the sessions (``meta``: each one's session.json) under ``parts``.

    Returns (parts written, grasps exported, signature rows, skipped files)."""
    sessions = list(meta)
    files = [(s, p) for s in sessions for p in grasp_files(s)]
    done, part, grasps, rows, skipped = 0, 0, 0, 0, []
    sig_batch, out_batch = [], []
    splits = {s: replay_splits(s, str(meta[s]["session_id"])) for s in sessions}

    def flush() -> None:
        nonlocal part, sig_batch, out_batch
        if sig_batch:
            pl.concat(sig_batch, how="vertical").write_parquet(parts / f"sig_{part:06d}.parquet")
            pl.DataFrame(out_batch, schema=OUTCOME_SCHEMA).write_parquet(
                parts / f"out_{part:06d}.parquet"
            )
            part += 1
        sig_batch, out_batch = [], []

    channels = None
    for session, path in files:
        record, problem = read_usable(path, images=False)
        if record is None or record.aborted_at is not None:
            skipped.append((str(path), problem or "aborted live attempt (signature ends early)"))
        else:
            if channels is None:
                channels = record.channels
            elif record.channels != channels:
                raise DataError(
                    f"{path}: signature channels {record.channels} differ from {channels}; "
                    "export sessions of one signature layout together"
                )
            sid = str(meta[session]["session_id"])
            split = splits[session].get(record.grasp_id)
            sig = signature_frame(record, sid, session.name, split)
            sig_batch.append(sig)
            out_batch.append(outcome_row(record, sid, session.name, split))
            grasps, rows = grasps + 1, rows + sig.height
            if len(out_batch) == BATCH:
                flush()
        done += 1
        report(progress, done, len(files))
    flush()
    return part, grasps, rows, skipped


def _sink(frame: pl.LazyFrame, path: Path, fmt: str) -> None:
    atomic_write(path, frame.sink_parquet if fmt == "parquet" else frame.sink_csv)


def export_sessions(
    sessions: Sequence[Path],
    out_dir: Path,
    fmt: str = "parquet",
    progress: Progress | None = None,
) -> ExportSummary:
    """Write ``signatures.<fmt>`` and ``outcomes.<fmt>`` of ``sessions`` into ``out_dir``.

    Raises
    ------
    SessionError
        A path is not a session, a session is named twice, or no grasp is readable.
    ConfigError
        ``fmt`` is unknown.
    DataError
        The sessions' signature channels differ.
    """
    if fmt not in FORMATS:
        raise ConfigError("format", f"must be one of {', '.join(FORMATS)} (got {fmt!r})")
    sessions = [Path(s) for s in sessions]
    meta = {s: load_session(s) for s in sessions}  # one-line error if not a session
    ids = [meta[s]["session_id"] for s in sessions]
    if len(set(ids)) != len(ids):
        raise SessionError("the same session is named twice: its grasps would be exported twice")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    parts = Path(tempfile.mkdtemp(prefix=".export-", dir=out_dir))
    try:
        n_parts, outcomes, rows, skipped = _write_parts(meta, parts, progress)
        if n_parts == 0:
            raise SessionError("no readable grasp in " + ", ".join(map(str, sessions)))
        sig_path, out_path = out_dir / f"signatures.{fmt}", out_dir / f"outcomes.{fmt}"
        _sink(pl.scan_parquet(parts / "sig_*.parquet"), sig_path, fmt)
        _sink(pl.scan_parquet(parts / "out_*.parquet"), out_path, fmt)
    finally:
        shutil.rmtree(parts, ignore_errors=True)
    return ExportSummary(sig_path, out_path, outcomes, rows, skipped)


def export_interop(sessions: Sequence[Path], out: Path, fmt: str, progress: Progress | None = None):
    """Write ``sessions`` as a ROS 2 bag (``ros2``) or a LeRobot dataset (``lerobot``) at
    ``out``; returns the summary of :mod:`grasplog.analytics.interop`'s writer.

    Raises
    ------
    ConfigError
        ``fmt`` is unknown, or ``out`` exists already.
    SessionError, DataError
        As :func:`export_sessions`.
    """
    if fmt == "ros2":
        from grasplog.analytics.interop.ros2_export import export_ros2

        return export_ros2(sessions, out, progress)
    if fmt == "lerobot":
        from grasplog.analytics.interop.lerobot import export_lerobot

        return export_lerobot(sessions, out, progress)
    raise ConfigError("format", f"must be one of {', '.join(INTEROP_FORMATS)} (got {fmt!r})")
