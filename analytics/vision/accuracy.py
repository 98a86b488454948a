"""The vision system's report (abort paper, Sec. VI-B): the confusion matrices for {0, 1, 2+}
and {2, 3, 4+}, their accuracies with Wilson 95% intervals beside the paper's 265/266 and
126/133, the pose errors of single-marker grasps, and the failures by cause."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from grasplog.analytics.vision.params import (
    PLANE_HEIGHT,
)
from grasplog.analytics.vision.results import (
    PAPER_012,
    PAPER_234,
    Accuracy,
    GraspVision,
    SessionVision,
    VisionReport,
)
from grasplog.analytics.vision.truth import _class012, _class234


def _pct(values: list[float]) -> tuple[float, float]:
    if not values:
        return float("nan"), float("nan")
    return float(np.median(values)), float(np.percentile(values, 95))


def pose_errors(rows: Sequence[GraspVision]) -> tuple[list[float], list[float]]:
    """Position (mm) and axis-angle (deg) errors where truth and vision both say one."""
    pos, ang = [], []
    for r in rows:
        if r.truth_count == 1 and r.count == 1 and r.truth:
            t = r.truth[0]
            pos.append(
                1e3 * float(np.hypot(r.marker_x[0] - t.position[0], r.marker_y[0] - t.position[1]))
            )
            d = abs(r.marker_axis_angle[0] - t.axis_angle) % np.pi
            ang.append(float(np.degrees(min(d, np.pi - d))))
    return pos, ang


def build_report(result: SessionVision) -> VisionReport:
    """Confusion matrices, accuracies with Wilson 95% CIs, pose errors, failures."""
    rows = [r for r in result.rows if r.truth_count >= 0]
    c012 = np.zeros((3, 3), int)
    c234 = np.zeros((3, 4), int)
    for r in rows:
        c012[_class012(r.truth_count), _class012(r.count)] += 1
        if r.truth_count >= 2:
            c234[_class234(r.truth_count) - 1, _class234(r.count)] += 1
    pos, ang = pose_errors(rows)
    plane = [e for r in rows if r.truth_count == 1 for e in r.plane_error_mm]
    plane_all = [e for r in rows for e in r.plane_error_mm]
    sure = [r for r in rows if r.confidence >= 0.5]
    unsure = [r for r in rows if r.confidence < 0.5]

    def acc012(rs):
        return Accuracy.of(sum(_class012(r.count) == _class012(r.truth_count) for r in rs), len(rs))

    failures: dict[str, list[int]] = {}
    for r in rows:
        if r.failure:
            failures.setdefault(r.failure, []).append(r.grasp_id)
    secs = sum(r.seconds for r in result.rows)
    return VisionReport(
        session_id=result.session_id,
        grasps=len(rows),
        damaged=len(result.damaged),
        confusion_012=c012.tolist(),
        confusion_234=c234.tolist(),
        accuracy_012=Accuracy.of(np.trace(c012), c012.sum()),
        accuracy_234=Accuracy.of(c234[0, 1] + c234[1, 2] + c234[2, 3], c234.sum()),
        paper_012=Accuracy.of(*PAPER_012),
        paper_234=Accuracy.of(*PAPER_234),
        pose_n=len(pos),
        position_mm=_pct(pos),
        axis_deg=_pct(ang),
        plane_mm=_pct(plane),
        plane_all_mm=_pct(plane_all),
        confident_share=len(sure) / len(rows) if rows else float("nan"),
        accuracy_012_confident=acc012(sure),
        accuracy_012_unsure=acc012(unsure),
        failures=failures,
        failures_012=[r.grasp_id for r in rows if _class012(r.count) != _class012(r.truth_count)],
        frames_per_second=len(result.rows) / secs if secs > 0 else float("nan"),
    )


def _matrix(title: str, rows: list[str], cols: list[str], m: list[list[int]]) -> list[str]:
    width = max(6, *(len(c) for c in cols)) + 1
    head = f"  {title:<12}" + "".join(f"{c:>{width}}" for c in cols)
    out = [head]
    for name, row in zip(rows, m, strict=True):
        out.append(f"  {'truth ' + name:<12}" + "".join(f"{v:>{width}}" for v in row))
    return out


def _acc(a: Accuracy) -> str:
    return f"{100 * a.value:6.2f}% ({a.correct}/{a.n}, 95% CI {100 * a.ci[0]:.1f}-{100 * a.ci[1]:.1f}%)"


def _ids(ids: list[int], limit: int = 12) -> str:
    shown = ", ".join(str(i) for i in ids[:limit])
    return shown + (f", ... ({len(ids)} in all)" if len(ids) > limit else "")


def render_report(report: VisionReport) -> str:
    """The report as text (what ``grasplog vision SESSION`` prints)."""
    r = report
    lines = [
        f"vision system (Sec. VI-B) on session {r.session_id}: {r.grasps} grasps"
        + (f", {r.damaged} damaged file(s) left out" if r.damaged else ""),
        "",
        "count {0, 1, 2+} (rows: simulator, columns: vision)",
        *_matrix("", ["0", "1", "2+"], ["0", "1", "2+"], r.confusion_012),
        f"  accuracy   {_acc(r.accuracy_012)}",
        f"  paper      {_acc(r.paper_012)}",
        "",
        "within multiple markers {2, 3, 4+}",
        *_matrix("", ["2", "3", "4+"], ["0-1", "2", "3", "4+"], r.confusion_234),
        f"  accuracy   {_acc(r.accuracy_234)}",
        f"  paper      {_acc(r.paper_234)}",
        "",
        f"pose of single markers ({r.pose_n} grasps where simulator and vision both say 1)",
        f"  position error   median {r.position_mm[0]:.1f} mm, 95th pct {r.position_mm[1]:.1f} mm",
        f"  axis angle error median {r.axis_deg[0]:.1f} deg, 95th pct {r.axis_deg[1]:.1f} deg",
        f"  error of the palm-plane assumption alone (z = {1e3 * PLANE_HEIGHT:.0f} mm): "
        f"single markers median {r.plane_mm[0]:.1f} mm, 95th pct {r.plane_mm[1]:.1f} mm; "
        f"all held markers median {r.plane_all_mm[0]:.1f} mm, 95th pct {r.plane_all_mm[1]:.1f} mm",
        "",
        f"confidence >= 0.5 on {100 * r.confident_share:.0f}% of grasps: {{0, 1, 2+}} accuracy "
        f"{_acc(r.accuracy_012_confident)}; below: {_acc(r.accuracy_012_unsure)}",
        f"pipeline speed: {r.frames_per_second:.1f} frames/s (one process)",
    ]
    if r.failures:
        lines += ["", "wrong class ({0, 1, 2+} or {2, 3, 4+}) by likely cause (grasp ids)"]
        for kind, ids in sorted(r.failures.items(), key=lambda kv: -len(kv[1])):
            lines.append(f"  {kind:<11} {len(ids):4d}: {_ids(ids)}")
        if r.failures_012:
            lines.append(f"  wrong {{0, 1, 2+}} class: {_ids(r.failures_012, 20)}")
    return "\n".join(lines)
