"""The figures of ``grasplog report``, each with the numbers it draws (matplotlib, Agg).

Every function takes what :mod:`grasplog.analytics.report.data` read and returns a
:class:`Panel`: a figure and the table of its numbers, so the report prints both side by
side.  Pure plotting: nothing is fitted here.  Times are in seconds of the grasp;
tau is in units of T as in Table I of *Abort and Retry in Grasping*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import polars as pl
from grasplog.analytics.figure import new_figure
from grasplog.analytics.report.settled import settled_fraction
from grasplog.replay.protocol import information_n
from grasplog.schemas.ground.text import DASH, INFINITY, number
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, MaxNLocator, NullLocator

SUCCESS = "#1f77b4"
FAILURE = "#d62728"
TUNED = "#1f77b4"
HOLDOUT = "#e6550d"
CUTOFF = "#2ca02c"
GREY = "#555555"
FAN_LINES = 150  # individual p(t) traces drawn under the bands, at most, per panel


@dataclass
class Panel:
    """One figure of the report and the numbers behind it."""

    title: str
    figure: Figure
    columns: list[str]
    rows: list[list[str]]
    caption: str = ""
    notes: list[str] = field(default_factory=list)  # warnings about the data


def fmt(x, spec: str = ".3f") -> str:
    """A number for a table: ``–`` when unknown, ``∞`` when infinite."""
    return number(x, spec, infinity=INFINITY)


def _num(x) -> float:
    """A number of a JSON artefact (``null`` is NaN; an infinite tau is stored as null)."""
    return float("nan") if x is None else float(x)


# --------------------------------------------------------------------------- outcomes


def bin_panel(states: list[dict], grasp_ids: np.ndarray, outcomes: np.ndarray) -> Panel:
    """A sequential bin: success by markers left at the start, and after a success or a
    failure of the same bin chain (:func:`grasplog.replay.dependent.dependence`)."""
    from grasplog.replay.dependent import dependence

    left = np.array([s["markers_left"] for s in states])
    chain = np.array([s["chain"] for s in states])
    dep = dependence(outcomes == 1, chain, grasp_ids, left)

    def rate(won: int, k: int) -> str:
        return fmt(100 * won / k, ".1f") if k else DASH

    rows = [["all grasps", str(dep.overall[1]), rate(*dep.overall)]]
    rows += [
        ["after a success", str(dep.after_success[1]), rate(*dep.after_success)],
        ["after a failure", str(dep.after_failure[1]), rate(*dep.after_failure)],
    ]
    rows += [[f"{a}-{b} markers left", str(k), rate(w, k)] for a, b, w, k in dep.by_left]
    fig = new_figure(5.6, 3.2)
    ax = fig.add_subplot()
    labels = [f"{a}-{b}" for a, b, _, _ in dep.by_left]
    shares = [100 * w / k for _, _, w, k in dep.by_left]
    ax.bar(np.arange(len(shares)), shares, color=SUCCESS, width=0.7)
    ax.set_xticks(np.arange(len(shares)), labels)
    ax.set_xlabel("markers left in the bin when the grasp started")
    ax.set_ylabel("success %")
    rule = states[0]["refill"]
    ax.set_title(f"Sequential bin (refill {rule['kind']}:{rule['value']:g})")
    ax.grid(axis="y", alpha=0.3)
    return Panel(
        "Sequential bin: success by bin state", fig, ["grasps", "count", "success %"], rows
    )


def outcome_panel(outcomes: np.ndarray) -> Panel:
    """Grasps by markers held, 0 .. 5+, one tick per count; success is exactly one."""
    counts = np.bincount(np.minimum(outcomes, 5), minlength=6)
    labels = ["0", "1", "2", "3", "4", "5+"]
    k = len(outcomes)
    fig = new_figure(5.6, 3.4)
    ax = fig.add_subplot()
    colours = [SUCCESS if i == 1 else "#9e9e9e" for i in range(6)]
    bars = ax.bar(np.arange(6), counts, color=colours, width=0.75)
    ax.bar_label(bars, labels=[str(c) for c in counts], padding=2, fontsize=9)
    ax.set_xticks(np.arange(6), labels)
    ax.set_xlabel("markers held after the grasp")
    ax.set_ylabel("grasps")
    ax.set_ylim(0, max(1, counts.max()) * 1.15)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"Outcomes of {k} grasps (success = exactly one, blue)")
    ax.grid(axis="y", alpha=0.3)
    rows = [[lab, str(c), fmt(100 * c / k, ".1f")] for lab, c in zip(labels, counts, strict=True)]
    return Panel("Outcome histogram", fig, ["markers held", "grasps", "%"], rows)


# --------------------------------------------------------------------------- information


def _curve(info: dict, n: int, part: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_i / T, value) of one curve of ``information.json``."""
    points = (info.get("curves", {}).get(str(n)) or {}).get(part) or []
    t = np.array([_num(p["t"]) for p in points])
    v = np.array([_num(p.get(key)) for p in points])
    return t, v


def information_panel(info: dict, settled: np.ndarray, T: float, config: dict | None) -> Panel:
    """When the outcome is settled (share of grasps) next to the information curve.

    Top: share of grasps whose marker count is already final at t (from the recorded
    marker poses).  Below: held-out and cross-fitted AUC of p_i at the abort points of
    n (16 when evaluated), and the ECE (calibration) of the cross-fitted p_i.
    """
    points = sorted(int(k) for k in info.get("curves", {}))
    n = information_n((config or {}).get("abort_points") or points)
    n = n if str(n) in info.get("curves", {}) else points[-1]
    fig = new_figure(7.2, 5.4)
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1, 1.3]})
    grid = np.linspace(0.0, T, 200)
    known = int(np.count_nonzero(~np.isnan(settled)))
    if known:
        top.plot(grid, 100 * settled_fraction(settled, grid), color=GREY, lw=2)
    top.set_ylabel("outcome settled (% of grasps)")
    top.set_ylim(0, 102)
    top.set_title(
        f"When is the outcome settled? ({known} grasps, marker poses)"
        if known
        else "When is the outcome settled? (unknown: no marker poses, an imported session)"
    )
    top.grid(alpha=0.3)
    rows = []
    t_c, auc_c = _curve(info, n, "crossfit", "auc")
    t_h, auc_h = _curve(info, n, "holdout", "auc")
    _, ece_c = _curve(info, n, "crossfit", "ece")
    _, brier_c = _curve(info, n, "crossfit", "brier")
    if len(t_h):
        bottom.plot(T * t_h, auc_h, "o-", color=HOLDOUT, label="AUC, held-out", ms=4)
    if len(t_c):
        bottom.plot(T * t_c, auc_c, "s-", color=TUNED, label="AUC, cross-fitted", ms=4)
        bottom.plot(T * t_c, ece_c, "^--", color=GREY, label="ECE, cross-fitted", ms=4)
    comp = info.get("compare_curves", {}).get(str(n), {}).get("holdout") or []
    if comp:
        t_r = np.array([_num(p["t"]) for p in comp])
        bottom.plot(
            T * t_r,
            [_num(p["auc"]) for p in comp],
            ":",
            color="k",
            label=f"AUC, held-out, {info.get('compare') or 'reference'}",
        )
    bottom.axhline(0.5, color="#bbbbbb", lw=1)
    bottom.set_ylim(0, 1.02)
    bottom.set_xlim(0, T * 1.01)
    bottom.set_xlabel(f"t, seconds into the grasp (T = {T:.1f} s)")
    bottom.set_ylabel("AUC / ECE of p_i")
    bottom.set_title(
        f"Information curve: how well p_i tells success at the abort points of n = {n}"
    )
    bottom.legend(loc="lower right", fontsize=8)
    bottom.grid(alpha=0.3)
    by_t = {round(t, 9): (a, b, e) for t, a, b, e in zip(t_c, auc_c, brier_c, ece_c, strict=True)}
    for t, a in zip(t_h, auc_h, strict=True):
        ac, bc, ec = by_t.get(round(t, 9), (np.nan, np.nan, np.nan))
        share = settled_fraction(settled, [T * t])[0]
        rows.append(
            [
                fmt(t, ".4g"),
                fmt(T * t, ".3f"),
                fmt(a),
                fmt(ac),
                fmt(bc),
                fmt(ec),
                fmt(100 * share if known else np.nan, ".1f"),
            ]
        )
    columns = [
        "t_i / T",
        "t_i (s)",
        "AUC held-out",
        "AUC cross-fit",
        "Brier cross-fit",
        "ECE cross-fit",
    ]
    return Panel(
        "When is the outcome settled, and the information curve",
        fig,
        columns + ["settled %"],
        rows,
        caption=f"Abort points of n = {n}; a model at t_i cannot know an outcome not yet settled.",
    )


# --------------------------------------------------------------------------- p(t) fans


def fan_n(table: dict | None, probabilities: pl.DataFrame) -> int:
    """The n shown in the p(t) fans: the recommended one, else the largest up to 16."""
    have = sorted(int(n) for n in probabilities["n"].unique())
    rec = (table or {}).get("recommended_n")
    if rec in have and rec > 1:
        return int(rec)
    return information_n(have)


def _fan(ax, t: np.ndarray, p: np.ndarray, colour: str, rng: np.random.Generator) -> None:
    """Traces p(t) (rows of ``p``) as thin lines under 10-90% and 25-75% bands and the median."""
    t0 = np.append(0.0, t)
    show = p if len(p) <= FAN_LINES else p[rng.choice(len(p), FAN_LINES, replace=False)]
    for row in show:
        ax.plot(t, row, color=colour, lw=0.5, alpha=0.15)
    if len(p):
        q = np.nanpercentile(p, [10, 25, 50, 75, 90], axis=0)
        ax.fill_between(t, q[0], q[4], color=colour, alpha=0.18, lw=0, label="10–90%")
        ax.fill_between(t, q[1], q[3], color=colour, alpha=0.3, lw=0, label="25–75%")
        ax.plot(t, q[2], color=colour, lw=2.2, label="median")
    ax.set_xlim(0, t0[-1] * 1.01)


def fan_panel(probabilities: pl.DataFrame, n: int, T: float, table: dict | None) -> Panel:
    """p(t) of successes and of failures with the cut-off pi(t) (Fig. 4 of the paper)."""
    rows_n = probabilities.filter(pl.col("n") == n).sort(["grasp_id", "abort_point"])
    grasps = rows_n.group_by("grasp_id", maintain_order=True).agg(
        pl.col("p"), pl.col("success").first(), pl.col("aborted").any(), pl.col("split").first()
    )
    t = rows_n.filter(pl.col("grasp_id") == rows_n["grasp_id"][0])["t"].to_numpy()
    cutoff = rows_n.filter(pl.col("grasp_id") == rows_n["grasp_id"][0])["cutoff"].to_numpy()
    p = np.array(grasps["p"].to_list(), dtype=float).reshape(len(grasps), len(t))
    ok = grasps["success"].to_numpy().astype(bool)
    aborted = grasps["aborted"].to_numpy().astype(bool)
    fig = new_figure(10, 3.8)
    axes = fig.subplots(1, 2, sharey=True)
    rng = np.random.default_rng(0)
    policy = ""
    if table:
        row = next((r for r in table.get("rows", []) if r.get("n") == n), None)
        policy = f", policy {row.get('policy')}" if row and row.get("policy") else ""
    for ax, keep, colour, word in (
        (axes[0], ok, SUCCESS, "successes"),
        (axes[1], ~ok, FAILURE, "failures"),
    ):
        _fan(ax, t, p[keep], colour, rng)
        ax.step(
            np.append(0.0, t),
            np.append(cutoff[:1], cutoff),
            where="pre",
            color=CUTOFF,
            lw=2,
            label="cut-off π(t)",
        )
        ax.set_title(f"{word}: {keep.sum()} grasps, {np.count_nonzero(aborted & keep)} aborted")
        ax.set_xlabel("t, seconds into the grasp")
        ax.grid(alpha=0.3)
        ax.set_ylim(-0.02, 1.02)
    axes[0].set_ylabel("p(t) = P(success | g[0, t])")
    axes[0].legend(loc="upper left", fontsize=8)
    fig.suptitle(f"p(t) at the n = {n} abort points and the cut-off π(t){policy}")
    rows = []
    for i, ti in enumerate(t):
        ms = np.nanmedian(p[ok, i]) if ok.any() else np.nan
        mf = np.nanmedian(p[~ok, i]) if (~ok).any() else np.nan
        stop = rows_n.filter((pl.col("abort_point") == i + 1) & pl.col("aborted"))
        n_s = int(stop["success"].sum()) if stop.height else 0
        rows.append(
            [
                str(i + 1),
                fmt(ti),
                fmt(cutoff[i]),
                fmt(ms),
                fmt(mf),
                str(stop.height - n_s),
                str(n_s),
            ]
        )
    return Panel(
        "p(t) of successes and failures with the cut-offs (Fig. 4)",
        fig,
        [
            "i",
            "t_i (s)",
            "π_i",
            "median p succ.",
            "median p fail.",
            "aborted fail.",
            "aborted succ.",
        ],
        rows,
        caption=f"All {len(grasps)} grasps (tuned and held-out); bands are percentiles over grasps.",
    )


# --------------------------------------------------------------------------- Table I


def tau_panel(table: dict) -> Panel:
    """Table I as a plot: tau/T vs n (log scale), tuned and held-out with 95% CIs.

    A tau that is infinite (with those cut-offs no grasp reaches success; ``null`` in
    ``table.json``) is drawn as an arrow at the top, labelled ∞, never left out.
    """
    rows = table["rows"]
    n = np.array([r["n"] for r in rows], dtype=float)
    fig = new_figure(7.2, 4.2)
    ax = fig.add_subplot()
    finite = []
    for key, colour, shift, label in (
        ("tuned", TUNED, 0.94, "tuned (cross-validated)"),
        ("holdout", HOLDOUT, 1.06, "held-out"),
    ):
        tau = np.array([_num(r.get(f"tau_{key}")) for r in rows])
        present = np.array([f"tau_{key}" in r for r in rows])
        ci = np.array([[_num(c) for c in (r.get(f"tau_{key}_ci") or [None, None])] for r in rows])
        x = n * shift
        ok = np.isfinite(tau)
        finite += list(tau[ok]) + list(ci[ok].ravel())
        if ok.any():
            err = np.abs(np.stack([tau[ok] - ci[ok, 0], ci[ok, 1] - tau[ok]]))
            ax.errorbar(
                x[ok],
                tau[ok],
                yerr=np.nan_to_num(err),
                fmt="o",
                color=colour,
                capsize=4,
                label=label,
            )
        inf = present & ~ok
        if inf.any():
            ax.plot(
                x[inf],
                np.full(inf.sum(), 1.0),
                "^",
                color=colour,
                ms=10,
                transform=ax.get_xaxis_transform(),
                clip_on=False,
                label=f"{label}: τ = ∞",
            )
    base = _num(table.get("baseline_tau"))
    if math.isfinite(base):
        ax.axhline(base, color=GREY, ls="--", lw=1.2, label=f"never abort, τ = T/f = {base:.2f}")
        finite.append(base)
    ax.set_xscale("log", base=2)
    ax.xaxis.set_major_locator(FixedLocator(n))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xticklabels([str(int(v)) for v in n])
    ax.set_xlim(n.min() / 1.5, n.max() * 1.5)
    finite = [v for v in finite if math.isfinite(v)]
    if finite:
        lo, hi = min(finite), max(finite)
        pad = 0.08 * (hi - lo or 1.0)
        ax.set_ylim(max(0.0, lo - pad), hi + pad)
    ax.set_xlabel("n, abort points (log scale)")
    ax.set_ylabel("τ / T, expected time to a success")
    ax.set_title("Table I: expected time to success vs number of abort points")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    out = []
    rec = table.get("recommended_n")
    for r in rows:
        ci_t = r.get("tau_tuned_ci") or [None, None]
        ci_h = r.get("tau_holdout_ci") or [None, None]
        out.append(
            [
                f"{r['n']}{' *' if r['n'] == rec else ''}",
                str(r.get("policy") or "–"),
                _tau(r, "tau_tuned"),
                f"{fmt(ci_t[0])}–{fmt(ci_t[1])}",
                _tau(r, "tau_holdout"),
                f"{fmt(ci_h[0])}–{fmt(ci_h[1])}",
                fmt(100 * _num(r.get("improvement_holdout")), ".1f"),
            ]
        )
    return Panel(
        "Table I: expected time to success τ vs n",
        fig,
        ["n", "policy", "τ tuned", "95% CI", "τ held-out", "95% CI", "held-out gain %"],
        out,
        caption="τ in units of T; * = recommended n; ∞ = with these cut-offs no grasp reaches success.",
    )


def _tau(row: dict, key: str) -> str:
    """A tau cell: ∞ where the artefact stores null for an infinite value."""
    if key not in row:
        return "–"
    return fmt(row[key]) if row[key] is not None else "∞"


# --------------------------------------------------------------------------- vision


def _matrix(ax, m: np.ndarray, rows: list[str], cols: list[str], title: str) -> None:
    total = m.sum(axis=1, keepdims=True)
    share = np.divide(m, total, out=np.zeros_like(m, dtype=float), where=total > 0)
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            ax.text(
                j,
                i,
                str(m[i, j]),
                ha="center",
                va="center",
                color="w" if share[i, j] > 0.6 else "k",
                fontsize=11,
            )
    ax.set_xticks(range(len(cols)), cols)
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel("vision count")
    ax.set_ylabel("simulator (truth)")
    ax.set_title(title, fontsize=10)


def _acc(a: dict) -> str:
    return f"{100 * _num(a.get('value')):.2f}% ({a['correct']}/{a['n']})"


def vision_panel(report: dict) -> Panel:
    """The {0, 1, 2+} and {2, 3, 4+} confusion matrices of Sec. VI-B with the paper's rates."""
    fig = new_figure(8.4, 3.6)
    a, b = fig.subplots(1, 2, gridspec_kw={"width_ratios": [3, 4]})
    m012 = np.array(report["confusion_012"], dtype=int)
    m234 = np.array(report["confusion_234"], dtype=int).reshape(3, 4)
    _matrix(
        a,
        m012,
        ["0", "1", "2+"],
        ["0", "1", "2+"],
        f"{{0, 1, 2+}}: {_acc(report['accuracy_012'])}\npaper {_acc(report['paper_012'])}",
    )
    _matrix(
        b,
        m234,
        ["2", "3", "4+"],
        ["0-1", "2", "3", "4+"],
        f"{{2, 3, 4+}}: {_acc(report['accuracy_234'])}\npaper {_acc(report['paper_234'])}",
    )
    rows = []
    for name in ("012", "234"):
        ours, paper = report[f"accuracy_{name}"], report[f"paper_{name}"]
        ci = ours.get("ci") or [None, None]
        rows.append(
            [
                "{0, 1, 2+}" if name == "012" else "{2, 3, 4+}",
                fmt(100 * _num(ours["value"]), ".2f"),
                f"{ours['correct']}/{ours['n']}",
                f"{fmt(100 * _num(ci[0]), '.1f')}–{fmt(100 * _num(ci[1]), '.1f')}",
                fmt(100 * _num(paper["value"]), ".2f"),
            ]
        )
    pos = report.get("position_mm") or [None, None]
    notes = []
    if m234.sum() < 30:
        notes.append(
            f"only {m234.sum()} grasps held two or more markers: the {{2, 3, 4+}} rate is rough"
        )
    return Panel(
        "Vision: counting markers in the palm frame (Sec. VI-B)",
        fig,
        ["classes", "accuracy %", "correct", "95% CI %", "paper %"],
        rows,
        caption=f"Single-marker position error: median {fmt(pos[0], '.1f')} mm, "
        f"95th percentile {fmt(pos[1], '.1f')} mm ({report.get('pose_n', 0)} grasps).",
        notes=notes,
    )


# --------------------------------------------------------------------------- post-grasp


def postgrasp_panel(res) -> Panel:
    """Calibration and success-vs-rejection per task and rule (post-grasp paper, Fig. 4)."""
    from grasplog.analytics.postgrasp.files import POSTGRASP_RULES, RULE_LABELS, rejection_points
    from grasplog.analytics.postgrasp.plots import calibration_figure

    fig = calibration_figure(res)
    rows = []
    for task, info in res.summary["tasks"].items():
        for rule in POSTGRASP_RULES:
            r = info[rule]
            curve = rejection_points(r)
            cells = [
                f"{fmt(100 * f, '.0f')}%: {fmt(s)} (n={k})"
                for f, s, k in zip(
                    curve["fraction"], curve["success_rate"], curve["n_accepted"], strict=True
                )
            ]
            rows.append([task, RULE_LABELS[rule], fmt(r.get("ece")), "; ".join(cells)])
    notes = []
    n_sensing = len(res.grids["sensing_states"])
    if n_sensing < 50:
        notes.append(
            f"the sensing model and prior were fitted on only {n_sensing} grasps: "
            "densities and calibration are rough"
        )
    return Panel(
        "Post-grasp: calibration and rejection per task",
        fig,
        ["task", "rule", "ECE", "success of accepted, by share rejected"],
        rows,
        caption=f"Example: {res.example_name}; Wilson 95% intervals in the figure.",
        notes=notes,
    )
