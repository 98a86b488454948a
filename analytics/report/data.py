"""What ``grasplog report`` shows: a session's outcomes and every derived result it has.

Reads, without fitting anything; a derived result that is absent or unreadable becomes a
:class:`Missing` entry naming the command that makes it.  What is read: docs/report.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl
from grasplog.analytics.postgrasp.files import POSTGRASP_DIR, PostgraspResults, load_postgrasp
from grasplog.analytics.report.settled import HeldTrace, read_held_trace
from grasplog.analytics.vision.files import read_vision_report
from grasplog.replay.artifacts import derived_dir, read_information, read_probabilities, read_table
from grasplog.schemas.ground.errors import GrasplogError, SessionError
from grasplog.schemas.ground.progress import Progress, report
from grasplog.schemas.recording.layout import grasp_files, load_session


@dataclass(frozen=True)
class Missing:
    """A section the report cannot show, why, and the command that makes its data."""

    section: str
    why: str
    command: str


@dataclass
class ReportData:
    """Everything :mod:`grasplog.analytics.report.page` draws, read from one session directory."""

    session_dir: Path
    session: dict
    grasp_ids: np.ndarray  # (K,) readable grasps
    outcomes: np.ndarray  # (K,) markers held
    settled: np.ndarray  # (K,) seconds: outcome settled from then on
    grasp_duration: float  # T, seconds
    unreadable: list[str] = field(default_factory=list)  # grasp file names left out
    aborted: int = 0  # live attempts stopped by rule (1): not in the outcomes
    table: dict | None = None  # replay table.json
    information: dict | None = None  # replay information.json
    probabilities: pl.DataFrame | None = None  # replay probabilities.parquet
    vision: dict | None = None  # vision report.json
    postgrasp: PostgraspResults | None = None
    missing: list[Missing] = field(default_factory=list)
    bin_states: list[dict] = field(default_factory=list)  # sequential bins: per grasp (K,)

    @property
    def success_count(self) -> int:
        return int(np.count_nonzero(self.outcomes == 1))


def _outcomes(session_dir: Path, progress: Progress | None):
    files = grasp_files(session_dir)
    if not files:
        raise SessionError(
            f"{session_dir}: no grasp recordings; record some with "
            f"'grasplog record --out {session_dir}'"
        )
    traces: list[HeldTrace] = []
    unreadable = []
    for done, path in enumerate(files, start=1):
        gid = int(path.stem.rsplit("_", 1)[-1])
        trace = read_held_trace(path, gid)
        if trace is None:
            unreadable.append(path.name)
        else:
            traces.append(trace)
        report(progress, done, len(files))
    if not traces:
        raise SessionError(f"{session_dir}: none of its {len(files)} grasp files is readable")
    return traces, unreadable


def _load(data: ReportData, section: str, command: str, read: Callable[[], None]) -> None:
    try:
        read()
    except FileNotFoundError as e:
        data.missing.append(Missing(section, f"{Path(e.filename).name} not found", command))
    except (GrasplogError, OSError, ValueError, KeyError, TypeError) as e:
        data.missing.append(Missing(section, f"unreadable ({e})", command))


def read_report_data(session_dir: Path, progress: Progress | None = None) -> ReportData:
    """Read a session and its derived results for the report.

    ``progress(grasps read, grasp files)`` is called after each grasp file.

    Raises
    ------
    SessionError
        Not a session directory, or none of its grasp files is readable.
    """
    session_dir = Path(session_dir)
    session = load_session(session_dir)
    traces, unreadable = _outcomes(session_dir, progress)
    aborted = sum(t.aborted for t in traces)
    traces = [t for t in traces if not t.aborted]
    if not traces:
        raise SessionError(f"{session_dir}: every attempt was aborted; no outcome to report")
    from grasplog.analytics.info import signature_duration

    T = signature_duration(session)
    data = ReportData(
        session_dir=session_dir,
        session=session,
        grasp_ids=np.array([t.grasp_id for t in traces], dtype=int),
        outcomes=np.array([t.outcome for t in traces], dtype=int),
        settled=np.array([t.settled_time for t in traces], dtype=float),
        grasp_duration=float(T),
        unreadable=unreadable,
        aborted=aborted,
        bin_states=[t.bin for t in traces] if all(t.bin for t in traces) else [],
    )
    replay = derived_dir(session_dir)
    cmd = f"grasplog replay {session_dir}"

    def table() -> None:
        data.table = read_table(replay)

    def information() -> None:
        data.information = read_information(replay)

    def probabilities() -> None:
        data.probabilities = read_probabilities(replay, session.get("session_id"))

    _load(data, "Table I: expected time to success vs n", cmd, table)
    _load(data, "Information curve", cmd, information)
    _load(data, "p(t) of successes and failures (Fig. 4)", cmd, probabilities)

    def vision() -> None:
        data.vision = read_vision_report(session_dir)

    _load(data, "Vision confusion matrices", f"grasplog vision {session_dir}", vision)
    post, note = load_postgrasp(session_dir)
    if post is None:
        data.missing.append(
            Missing(
                "Post-grasp calibration and rejection",
                note.removeprefix("post-grasp results not shown: ") or f"{POSTGRASP_DIR} not found",
                f"grasplog postgrasp run {session_dir} --quick",
            )
        )
    data.postgrasp = post
    return data
