"""The session overview of ``grasplog view``: outcomes per grasp, the histogram, Table I
of the abort paper (tau vs n, from ``derived/replay/table.json``) and the session summary.
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr
from grasplog.analytics.view import paths
from grasplog.analytics.view.sources import GraspView, ViewPlan
from grasplog.analytics.view.style import (
    ABORT_COLOUR,
    CUTOFF_COLOUR,
    P_COLOUR,
    TRUTH_COLOUR,
    VISION_COLOUR,
)
from grasplog.analytics.view.timelines import indexes
from grasplog.schemas.ground.text import INFINITY, number
from grasplog.schemas.recording.layout import grasp_files


def log_outcome_styles(rec) -> None:
    """Names and markers of the per-grasp outcome series (static, once)."""
    outcome_styles = {
        paths.HELD: rr.SeriesPoints(
            colors=TRUTH_COLOUR, names="markers held (truth)", marker_sizes=3
        ),
        paths.VISION_COUNT: rr.SeriesPoints(
            colors=VISION_COLOUR, names="vision count", markers="Cross", marker_sizes=3
        ),
    }
    for entity, style in outcome_styles.items():
        rr.log(entity, style, static=True, recording=rec)


def log_outcomes(views: list[GraspView], vision: dict[int, int], counts: list[int], rec) -> None:
    """Per-grasp outcome series: markers held (ground truth) and the vision count."""
    ids = np.array([v.grasp_id for v in views])
    st = np.array([v.start for v in views])
    held = np.array([v.record.n_markers for v in views], dtype=float)
    counts.extend(int(h) for h in held)
    rr.send_columns(
        paths.HELD,
        indexes=indexes(ids, None, st),
        columns=rr.Scalars.columns(scalars=held),
        recording=rec,
    )
    seen = [i for i, v in enumerate(views) if v.grasp_id in vision]
    if seen:
        rr.send_columns(
            paths.VISION_COUNT,
            indexes=indexes(ids[seen], None, st[seen]),
            columns=rr.Scalars.columns(scalars=[float(vision[views[i].grasp_id]) for i in seen]),
            recording=rec,
        )


def log_histogram(counts: list[int], rec) -> None:
    """Grasps by number of markers held (0, 1, 2, ... 5+), static."""
    bins = np.bincount(np.minimum(np.asarray(counts, dtype=int), 5), minlength=6)
    rr.log(
        paths.OUTCOME_HISTOGRAM,
        # a bar starts at its abscissa: shift by half a bar to centre it on the count
        rr.BarChart(
            bins.astype(np.int64),
            abscissa=np.arange(6) - 0.4,
            widths=np.full(6, 0.8),
            color=TRUTH_COLOUR,
        ),
        static=True,
        recording=rec,
    )


def value(row: dict, key: str) -> float:
    """A number of the replay table; missing or null is NaN (JSON may hold Infinity/NaN)."""
    v = row.get(key)
    return float("nan") if v is None else float(v)


def log_tau(table: dict, rec) -> None:
    """tau vs n from replay (tuned and held-out thresholds) as grouped bars and a table.

    Bars stand at log2 n, so n = 1, 2, 4, 8, 16 are evenly spaced.  A tau that is infinite
    (with those cut-offs no grasp reaches success; ``null`` in ``table.json``) is a red bar
    to the top of the plot, named ``<set>_infinite``, and ∞ in the table.
    """
    rows = table["rows"]
    x = np.log2(np.array([r["n"] for r in rows], dtype=float))  # n = 1, 2, 4 .. evenly apart
    width = 0.35
    finite = [
        v for r in rows for k in ("tau_tuned", "tau_holdout") if np.isfinite(v := value(r, k))
    ]
    top = 1.15 * max(finite, default=1.0)
    for name, key, shift, colour in (
        ("tuned", "tau_tuned", -width, P_COLOUR),  # a bar starts at its abscissa
        ("holdout", "tau_holdout", 0.0, CUTOFF_COLOUR),
    ):
        tau = np.array([value(r, key) for r in rows])
        ok = np.isfinite(tau)
        rr.log(
            paths.tau_bars(name),
            rr.BarChart(
                tau[ok], abscissa=(x + shift)[ok], widths=np.full(ok.sum(), width), color=colour
            ),
            static=True,
            recording=rec,
        )
        # tau = inf (null in table.json: no grasp reaches success): a red bar to the top
        inf = np.array([math.isinf(_tau(r, key)) for r in rows])
        if inf.any():
            rr.log(
                paths.tau_bars(f"{name}_infinite"),
                rr.BarChart(
                    np.full(inf.sum(), top),
                    abscissa=(x + shift)[inf],
                    widths=np.full(inf.sum(), width),
                    color=ABORT_COLOUR,
                ),
                static=True,
                recording=rec,
            )
    rr.log(
        paths.TAU_TABLE,
        rr.TextDocument(tau_markdown(table), media_type="text/markdown"),
        static=True,
        recording=rec,
    )


def fmt(x: float, spec: str = ".2f") -> str:
    return number(x, spec, infinity=INFINITY)


def _percent(fraction: float) -> str:
    """A fraction as ``12.5%``; a dash when unknown."""
    shown = fmt(100 * fraction, ".1f")
    return shown + "%" if math.isfinite(fraction) else shown


def _tau(row: dict, key: str) -> float:
    """A tau of the replay table: ``null`` there is infinite (no grasp reaches success,
    see the file's ``null_values``); a key that is absent is NaN (not evaluated)."""
    if key not in row:
        return float("nan")
    return float("inf") if row[key] is None else float(row[key])


def tau_markdown(table: dict) -> str:
    """The tau-vs-n table (Table I style) as markdown; tau in units of T."""
    out = [
        "| n | τ tuned | τ held-out | held-out 95% CI | improvement tuned | held-out |",
        "|---|---|---|---|---|---|",
    ]
    for r in table["rows"]:
        ci = list(r.get("tau_holdout_ci") or [None, None])
        lo, hi = (float("nan") if c is None else float(c) for c in ci[:2])
        if math.isinf(_tau(r, "tau_holdout")):
            hi = float("inf")
        out.append(
            f"| {r['n']} | {fmt(_tau(r, 'tau_tuned'))} | {fmt(_tau(r, 'tau_holdout'))} | "
            f"{fmt(lo)}–{fmt(hi)} | {_percent(value(r, 'improvement_tuned'))} | "
            f"{_percent(value(r, 'improvement_holdout'))} |"
        )
    if "baseline_tau" in table:
        out += ["", f"No early abort (τ = T/f): {fmt(value(table, 'baseline_tau'))}"]
    if any(math.isinf(_tau(r, k)) for r in table["rows"] for k in ("tau_tuned", "tau_holdout")):
        out += [
            "",
            "∞ (red bar): with these cut-offs no grasp reaches success (all aborted or failed).",
        ]
    return "\n".join(out)


def log_summary(plan: ViewPlan, skipped: int, notes: list[str], counts: list[int], rec) -> None:
    """The session: what is shown, from which results, and the notes on what is not."""
    s = plan.session
    k = len(counts)
    f = sum(c == 1 for c in counts) / k if k else float("nan")
    lines = [
        f"### Session {s.get('session_id', '?')} (seed {s.get('seed', '?')})",
        "",
        f"{plan.session_dir}",
        "",
        f"- grasps shown: {k} of {len(grasp_files(plan.session_dir))}; success rate f = {f:.2f}",
        f"- session_time: one grasp every {plan.slot:g} s (grasp g starts at g × {plan.slot:g} s)",
    ]
    if plan.has_probability:
        lines.append(f"- replay: p(t) at n = {plan.abort_points} abort points")
    if plan.postgrasp is not None:
        lines.append(f"- post-grasp: {', '.join(plan.postgrasp.tasks)} (tab 'Post-grasp')")
    if skipped:
        lines.append(f"- {skipped} grasp file(s) skipped (damaged or incomplete)")
    if notes:
        lines += ["", "**Notes**", ""] + [f"- {n}" for n in notes]
    rr.log(
        paths.SUMMARY,
        rr.TextDocument("\n".join(lines), media_type="text/markdown"),
        static=True,
        recording=rec,
    )
