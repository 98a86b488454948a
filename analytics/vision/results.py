"""What the vision system's evaluation holds (abort paper, Sec. VI-B): one grasp's vision result
beside the simulator's truth, a session's results, and the report of its accuracy."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import polars as pl
from grasplog.analytics.stats import wilson_interval

#: The paper's figures (Sec. VI-B): correct / images.
PAPER_012 = (265, 266)


PAPER_234 = (126, 133)


#: Columns of the derived table, in order, with their polars types.
TABLE_SCHEMA = {
    "session_id": pl.String,
    "grasp_id": pl.Int64,
    "count": pl.Int64,
    "confidence": pl.Float64,
    "truth_count": pl.Int64,
    "marker_x": pl.List(pl.Float64),
    "marker_y": pl.List(pl.Float64),
    "marker_axis_angle": pl.List(pl.Float64),
}


@dataclass
class TruthMarker:
    """The simulator's pose of one held marker, as the report needs it (palm frame)."""

    position: list[float]  # (3,) metres
    axis: list[float]  # (3,) unit vector of the marker axis
    axis_angle: float  # radians in [0, pi)
    tilt: float  # radians


@dataclass
class GraspVision:
    """The vision result of one grasp, with the ground truth it is judged against."""

    session_id: str
    grasp_id: int
    count: int
    confidence: float
    truth_count: int
    marker_x: list[float]
    marker_y: list[float]
    marker_axis_angle: list[float]
    marker_kind: list[str] = field(default_factory=list)
    truth: list[TruthMarker] = field(default_factory=list)
    plane_error_mm: list[float] = field(default_factory=list)  # per truth marker
    failure: str = ""  # likely cause when the count is wrong (see failure_kind)
    seconds: float = 0.0  # pipeline time


@dataclass
class SessionVision:
    """The vision results of every usable grasp of a session, and the files left out."""

    session_dir: Path
    session_id: str
    rows: list[GraspVision]
    damaged: list[tuple[str, str]]  # (file name, why)
    seconds: float = 0.0  # wall time

    def table(self) -> pl.DataFrame:
        return rows_table(self.rows)


def rows_table(rows: Sequence[GraspVision]) -> pl.DataFrame:
    """The derived table: one row per grasp, columns :data:`TABLE_SCHEMA`."""
    data = {k: [getattr(r, k) for r in rows] for k in TABLE_SCHEMA}
    return pl.DataFrame(data, schema=TABLE_SCHEMA).sort("grasp_id")


@dataclass
class Accuracy:
    correct: int
    n: int
    ci: tuple[float, float]

    @property
    def value(self) -> float:
        return self.correct / self.n if self.n else float("nan")

    @classmethod
    def of(cls, correct: int, n: int) -> Accuracy:
        return cls(int(correct), int(n), wilson_interval(int(correct), int(n)))


@dataclass
class VisionReport:
    """What ``grasplog vision SESSION`` prints (and saves as ``report.json``)."""

    session_id: str
    grasps: int
    damaged: int
    confusion_012: list[list[int]]  # rows truth 0, 1, 2+; columns vision 0, 1, 2+
    confusion_234: list[list[int]]  # rows truth 2, 3, 4+; columns vision 0-1, 2, 3, 4+
    accuracy_012: Accuracy
    accuracy_234: Accuracy
    paper_012: Accuracy
    paper_234: Accuracy
    pose_n: int  # grasps where truth and vision both say one marker
    position_mm: tuple[float, float]  # median, 95th percentile
    axis_deg: tuple[float, float]
    plane_mm: tuple[float, float]  # error of the plane assumption alone (single markers)
    plane_all_mm: tuple[float, float]  # the same over every held marker
    confident_share: float  # grasps with confidence >= 0.5
    accuracy_012_confident: Accuracy
    accuracy_012_unsure: Accuracy
    failures: dict[str, list[int]]  # kind -> grasp ids (wrong {0, 1, 2+} class first)
    failures_012: list[int]
    frames_per_second: float

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("accuracy_012", "accuracy_234", "paper_012", "paper_234"):
            d[k]["value"] = getattr(self, k).value
        return d
