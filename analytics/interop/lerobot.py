"""``grasplog export --format lerobot``: sessions as a LeRobot dataset (format v3.0).

LeRobot's on-disk layout (its ``lerobot.datasets`` code, codebase version ``v3.0``), one
episode per grasp::

    meta/info.json                          features, fps, path templates, totals
    meta/stats.json                         min / max / mean / std of each numeric feature
    meta/tasks.parquet                      the one task (index: its text; task_index)
    meta/episodes/chunk-000/file-000.parquet one row per episode (grasp)
    data/chunk-000/file-NNN.parquet         the frames, :data:`EPISODES_PER_FILE` grasps a file

A frame is one sample of the signature grid (``fps`` = the encoder rate): its
``observation.state`` holds the encoder angles (motor, finger_0 ..; radians, float32),
``timestamp`` counts from the grasp's first grid sample.  Each episode row carries the
outcome and the abort decision as grasplog fields: ``grasplog/n_markers``,
``grasplog/success``, ``grasplog/session_id``, ``grasplog/grasp_id``,
``grasplog/split`` (the replay split, where replay ran) and, where the session has a
replay run, ``grasplog/abort_n``, ``grasplog/aborted`` and ``grasplog/abort_t`` (rule
(1) of the abort paper with the recommended n's cut-offs: whether, and at which t_i, the
policy aborts the grasp).  Not written: videos (a grasplog grasp has one palm-camera still
after the lift, not a camera stream) and ``action`` (nothing commands the hand but the
preprogrammed close).  The dataset is written under a temporary name and moved into place.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
from grasplog.replay.artifacts import CUTOFFS_FILE, derived_dir, read_probabilities
from grasplog.schemas.ground.errors import ConfigError, DataError, SessionError
from grasplog.schemas.ground.files import read_json
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.layout import grasp_files, is_imported, load_session
from grasplog.schemas.recording.reader import read_usable

CODEBASE_VERSION = "v3.0"
CHUNK_SIZE = 1000  # files per chunk folder (LeRobot's default)
EPISODES_PER_FILE = 500  # grasps per data file (~5 MB at 340 frames x 5 channels)
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
TASK = "singulate one object: grasp from the bin, lift and hold exactly one"


@dataclass
class LeRobotSummary:
    dataset: Path
    grasps: int
    frames: int
    skipped: list[tuple[str, str]]

    @property
    def what(self) -> str:
        return f"a LeRobot {CODEBASE_VERSION} dataset ({self.frames} frames, one episode per grasp)"


def _decisions(session_dir: Path, session_id: str) -> tuple[int | None, dict[int, float | None]]:
    """``(n, grasp id -> abort time t_i or None)`` of the session's replay run at the n it
    recommends; ``(None, {})`` where replay has not run (or recommends nothing)."""
    out = derived_dir(session_dir)
    try:
        n = (read_json(out / CUTOFFS_FILE).get("recommended") or {}).get("n")
        if n is None:
            return None, {}
        frame = read_probabilities(out, session_id, int(n))
    except (OSError, DataError, ValueError, pl.exceptions.PolarsError):
        return None, {}
    fired = frame.filter(pl.col("aborted")).group_by("grasp_id").agg(pl.col("t").min())
    ids = frame["grasp_id"].unique().to_list()
    at = dict(zip(fired["grasp_id"].to_list(), fired["t"].to_list(), strict=True))
    return int(n), {int(g): at.get(g) for g in ids}


def _stats(values: np.ndarray) -> dict:
    return {
        "min": values.min(axis=0).tolist(),
        "max": values.max(axis=0).tolist(),
        "mean": values.mean(axis=0).tolist(),
        "std": values.std(axis=0).tolist(),
        "count": [int(len(values))],
    }


def _features(channels: list[str]) -> dict:
    scalar = lambda dtype: {"dtype": dtype, "shape": [1], "names": None}  # noqa: E731
    return {
        "observation.state": {
            "dtype": "float32",
            "shape": [len(channels)],
            "names": list(channels),
        },
        "timestamp": scalar("float32"),
        "frame_index": scalar("int64"),
        "episode_index": scalar("int64"),
        "index": scalar("int64"),
        "task_index": scalar("int64"),
    }


def _write_tasks(path: Path) -> None:
    """``meta/tasks.parquet`` as LeRobot reads it (pandas: the task text is the index)."""
    pandas = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "grasplog"},
        "pandas_version": "2.0.0",
    }  # fmt: skip
    import pyarrow.parquet as pq  # with rerun-sdk: pandas reads the index from the arrow schema

    frame = pl.DataFrame(
        {"task_index": [0], "task": [TASK]}, schema_overrides={"task_index": pl.Int64}
    )
    table = frame.to_arrow().replace_schema_metadata({"pandas": json.dumps(pandas)})
    pq.write_table(table, path)


def export_lerobot(
    sessions: Sequence[Path], dataset: Path, progress: Progress | None = None
) -> LeRobotSummary:
    """Write the grasps of ``sessions`` as the LeRobot dataset ``dataset`` (a new directory).

    Raises
    ------
    ConfigError
        ``dataset`` exists already.
    SessionError
        A path is not a session, or no grasp is readable.
    DataError
        The sessions' signature layouts differ.
    """
    dataset = Path(dataset)
    if dataset.exists():
        raise ConfigError("out", f"{dataset} exists already; choose a new dataset directory")
    meta = {Path(s): load_session(s) for s in sessions}
    files = [(s, p) for s in meta for p in grasp_files(s)]
    decisions = {s: _decisions(s, str(m["session_id"])) for s, m in meta.items()}
    splits = {}
    for s, m in meta.items():
        from grasplog.replay.artifacts import replay_splits

        splits[s] = replay_splits(s, str(m["session_id"]))
    tmp = dataset.with_name(f".{dataset.name}.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    layout, rows, frames, episodes, skipped = None, 0, [], [], []
    state_all, file_index = [], 0
    try:

        def flush() -> None:
            nonlocal frames, file_index
            if not frames:
                return
            path = tmp / DATA_PATH.format(
                chunk_index=file_index // CHUNK_SIZE, file_index=file_index % CHUNK_SIZE
            )
            path.parent.mkdir(parents=True, exist_ok=True)
            pl.concat(frames).write_parquet(path)
            frames, file_index = [], file_index + 1

        for i, (session, path) in enumerate(files):
            record, problem = read_usable(path, images=False)
            report(progress, i + 1, len(files))
            if record is None or record.aborted_at is not None:
                skipped.append((str(path), problem or "aborted live attempt"))
                continue
            here = (record.grasp_duration, float(record.metadata["encoder_rate"]), record.channels)
            if layout is None:
                layout = here
            elif here != layout:
                raise DataError(
                    f"{path}: signature layout {here} differs from {layout}; export sessions "
                    "of one layout together"
                )
            S, C = record.signature.shape
            ep = len(episodes)
            state = record.signature.astype(np.float32)
            state_all.append(state)
            frames.append(
                pl.DataFrame(
                    {
                        "observation.state": state,
                        "timestamp": (record.t - record.t[0]).astype(np.float32),
                        "frame_index": np.arange(S, dtype=np.int64),
                        "episode_index": np.full(S, ep, dtype=np.int64),
                        "index": np.arange(rows, rows + S, dtype=np.int64),
                        "task_index": np.zeros(S, dtype=np.int64),
                    },
                    schema_overrides={"observation.state": pl.Array(pl.Float32, C)},
                )
            )
            n, abort_at = decisions[session]
            t_abort = abort_at.get(record.grasp_id)
            episodes.append(
                {
                    "episode_index": ep,
                    "tasks": [TASK],
                    "length": S,
                    "data/chunk_index": file_index // CHUNK_SIZE,
                    "data/file_index": file_index % CHUNK_SIZE,
                    "dataset_from_index": rows,
                    "dataset_to_index": rows + S,
                    "meta/episodes/chunk_index": 0,
                    "meta/episodes/file_index": 0,
                    "grasplog/session_id": str(meta[session]["session_id"]),
                    "grasplog/grasp_id": int(record.grasp_id),
                    "grasplog/n_markers": int(record.n_markers),
                    "grasplog/success": bool(record.success),
                    "grasplog/split": splits[session].get(record.grasp_id),
                    "grasplog/abort_n": n,
                    "grasplog/aborted": None if n is None else t_abort is not None,
                    "grasplog/abort_t": None if t_abort is None else float(t_abort),
                }
            )
            rows += S
            if len(frames) == EPISODES_PER_FILE:
                flush()
        flush()
        if not episodes:
            raise SessionError("no readable grasp in " + ", ".join(map(str, meta)))
        schema = {
            "tasks": pl.List(pl.Utf8),
            "grasplog/split": pl.Utf8,
            "grasplog/abort_n": pl.Int64,
            "grasplog/aborted": pl.Boolean,
            "grasplog/abort_t": pl.Float64,
        }
        pl.DataFrame(episodes, schema_overrides=schema).write_parquet(tmp / EPISODES_PATH)
        _write_tasks(tmp / "meta" / "tasks.parquet")
        T, rate, channels = layout
        state = np.concatenate(state_all).astype(np.float64)
        stats = {"observation.state": _stats(state)}
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=2))
        robot = "imported" if any(is_imported(m) for m in meta.values()) else "grasplog-sim"
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": robot,
            "total_episodes": len(episodes),
            "total_frames": rows,
            "total_tasks": 1,
            "chunks_size": CHUNK_SIZE,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": int(round(rate)) if abs(rate - round(rate)) < 1e-9 else rate,
            "splits": {"train": f"0:{len(episodes)}"},
            "data_path": DATA_PATH,
            "video_path": None,
            "features": _features(list(channels)),
            "grasplog": {
                "grasp_duration": T,
                "sessions": [str(m["session_id"]) for m in meta.values()],
            },
        }
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=4))
        tmp.rename(dataset)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return LeRobotSummary(dataset, len(episodes), rows, skipped)
