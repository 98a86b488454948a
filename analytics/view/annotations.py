"""The per-grasp annotation of ``grasplog view``: markdown for one grasp (no Rerun).

Outcome, counts and poses (ground truth, vision), the rule (1) abort decision of the
abort paper and, for a live attempt with a task, the post-grasp decision (post-grasp
paper, Eq. 3).
"""

from __future__ import annotations

import math

import polars as pl
from grasplog.analytics.view.sources import GraspView, vision_poses
from grasplog.analytics.view.vision_steps import VisionRun
from grasplog.schemas.recording.decisions import LiveTaskDecision


def _pose_row(label: str, x: float, y: float, angle: float) -> str:
    return f"| {label} | {1000 * x:+.1f} | {1000 * y:+.1f} | {math.degrees(angle):+.0f}° |"


def _outcome_word(n: int | None) -> str:
    if n is None:
        return "unknown"
    return "success (singulated)" if n == 1 else f"failure ({n} markers)"


def _vision_source(vision_row: dict | None, run: VisionRun | None):
    """(label, count, confidence, poses) from the vision results file, else the live run."""
    if vision_row is not None:
        poses = list(vision_poses(vision_row))
        return "vision", vision_row["count"], vision_row.get("confidence"), poses
    if run is not None:
        return "vision (live)", run.count, run.confidence, run.markers
    return None


def _abort_line(prob: pl.DataFrame | None, n: int | None) -> str:
    """The rule (1) decision of one grasp at the shown n (abort paper, Fig. 4)."""
    if prob is None or not prob.height:
        return ""
    split = prob["split"][0] if "split" in prob.columns else "?"
    head = f"**Early abort** (n = {n}, {split} set): "
    ab = prob.filter(pl.col("aborted"))
    if ab.height:
        a = ab.row(0, named=True)
        return head + (
            f"aborted at abort point {a['abort_point']}, t = {a['t']:.2f} s: "
            f"p = {a['p']:.2f} < π = {a['cutoff']:.2f}"
        )
    return head + f"not aborted; final p = {prob['p'][-1]:.2f}"


def _task_line(task: LiveTaskDecision | None) -> str:
    """The post-grasp decision of a live attempt with a task (``grasplog run --task``)."""
    if task is None:
        return ""
    x, y, axis = task.action
    head = f"**Task {task.task}** (Eq. 3): "
    if not task.execute:
        return head + f"aborted, P = {task.probability:.2f} < {task.threshold:.2f}"
    result = "succeeded" if task.success else "failed"
    return head + (
        f"executed p = ({1000 * x:.1f} mm, {1000 * y:.1f} mm, {math.degrees(axis):.0f}°) "
        f"with P = {task.probability:.2f}: {result}"
    )


def annotation(
    view: GraspView,
    prob: pl.DataFrame | None,
    n: int | None,
    vision_row: dict | None,
    run: VisionRun | None,
) -> str:
    """Markdown for one grasp: outcome, counts and poses (truth, vision), abort decision."""
    r = view.record
    lines = [f"### Grasp {r.grasp_id}: {_outcome_word(r.n_markers)}", ""]
    abort = _abort_line(prob, n)
    lines += [abort, ""] if abort else []
    task = _task_line(r.task)
    lines += [task, ""] if task else []
    counts = [f"| ground truth | {r.n_markers} | |"]
    poses = [
        _pose_row(f"truth {i + 1}", *h.position[:2], h.axis_angle) for i, h in enumerate(r.held)
    ]
    source = _vision_source(vision_row, run)
    if source is not None:
        label, count, conf, found = source
        conf_s = "" if conf is None or math.isnan(conf) else f"{conf:.2f}"
        counts.append(f"| {label} | {count} | {conf_s} |")
        poses += [_pose_row(f"vision {i + 1}", *p) for i, p in enumerate(found)]
    lines += ["| | count | confidence |", "|---|---|---|", *counts, ""]
    if poses:
        lines += ["| marker (palm frame) | x mm | y mm | axis |", "|---|---|---|---|", *poses]
    return "\n".join(lines)
