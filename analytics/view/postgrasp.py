"""Post-grasp results in ``grasplog view`` (static): the prior and the example's posterior
(post-grasp paper, Fig. 2), per task phi(e) and P(a_p|z) (Fig. 3), calibration (Fig. 4)
and the decision table, from ``derived/postgrasp/``.
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr
from grasplog.analytics.postgrasp.files import (
    POSTGRASP_RULES,
    RULE_LABELS,
    PostgraspResults,
    calibration_points,
    rejection_points,
)
from grasplog.analytics.view import paths
from grasplog.analytics.view.images import colormap, grid_image, grid_pixel
from grasplog.analytics.view.overview import fmt, value
from grasplog.analytics.view.style import (
    ABORT_COLOUR,
    AXES_COLOUR,
    CALIBRATION_SCALE,
    RULE_COLOURS,
    TRUTH_COLOUR,
)
from grasplog.schemas.ground.text import DASH


def _log_grid_map(entity: str, values: np.ndarray, vmax: float | None, rec) -> None:
    """A map ``values[i_right, i_up]`` as a colour-mapped image (one pixel per cell)."""
    rr.log(
        entity,
        rr.Image(colormap(grid_image(values), vmax=vmax), magnification_filter="Nearest"),
        static=True,
        recording=rec,
    )


def _log_state_mark(entity: str, res: PostgraspResults, state, label: str, colour, rec) -> None:
    """A state on an (x_palm, y_palm) map of the grid, in its pixels."""
    g = res.grids
    uv = grid_pixel(state, g["grid_lower"][:2], g["grid_upper"][:2], g["grid_shape"][:2])
    rr.log(
        entity,
        rr.Points2D([uv], colors=colour, radii=0.3, labels=[label], draw_order=20.0),
        static=True,
        recording=rec,
    )


def _calibration_xy(predicted: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Calibration plot positions: percent, observed up (image y points down)."""
    return CALIBRATION_SCALE * np.column_stack([predicted, 1.0 - np.asarray(observed)])


def _log_calibration(task: str, info: dict, rec) -> None:
    """Observed vs predicted success per bin, both rules, with Wilson intervals (post-grasp paper, Fig. 4)."""
    base = paths.calibration_plot(task)
    s = CALIBRATION_SCALE
    rr.log(
        f"{base}/axes",
        rr.LineStrips2D(
            [[[0, 0], [s, 0], [s, s], [0, s], [0, 0]], [[0, s], [s, 0]]],
            colors=AXES_COLOUR,
            radii=0.3,
            labels=["", "perfect calibration"],
        ),
        rr.Points2D(
            [
                [0, 1.05 * s],
                [s, 1.05 * s],
                [-0.05 * s, 0],
                [0.5 * s, 1.05 * s],
                [-0.05 * s, 0.5 * s],
            ],
            radii=0.1,
            colors=AXES_COLOUR,
            labels=["0", "predicted 100%", "observed 100%", "50%", "50%"],
        ),
        static=True,
        recording=rec,
    )
    # one legend entry per rule (top left) instead of the rule's name at every bin
    rr.log(
        f"{base}/legend",
        rr.Points2D(
            [[0.05 * s, 0.1 * s * (k + 1)] for k in range(len(POSTGRASP_RULES))],
            colors=[RULE_COLOURS[r] for r in POSTGRASP_RULES],
            radii=1.2,
            labels=[RULE_LABELS[r] for r in POSTGRASP_RULES],
        ),
        static=True,
        recording=rec,
    )
    for rule in POSTGRASP_RULES:
        c = calibration_points(info[rule])
        colour = RULE_COLOURS[rule]
        xy = _calibration_xy(c["predicted"], c["observed"])
        rr.log(
            f"{base}/{rule}",
            rr.Points2D(
                xy,
                colors=colour,
                radii=1.2,
                labels=[f"n={n}" for n in c["count"]],
            ),
            static=True,
            recording=rec,
        )
        known = np.isfinite(c["ci_low"]) & np.isfinite(c["ci_high"])
        low = _calibration_xy(c["predicted"][known], c["ci_low"][known])
        high = _calibration_xy(c["predicted"][known], c["ci_high"][known])
        rr.log(
            f"{base}/{rule}/ci",
            rr.LineStrips2D(
                [xy] + [np.stack(pair) for pair in zip(low, high, strict=True)],
                colors=colour,
                radii=0.3,
            ),
            static=True,
            recording=rec,
        )


def log_postgrasp(res: PostgraspResults, rec) -> None:
    """Post-grasp results, static: prior, example posterior, per task phi, P(a_p|z), calibration."""
    g = res.grids
    _log_grid_map(paths.PRIOR, g["prior"].sum(axis=2), None, rec)
    _log_grid_map(paths.POSTERIOR, g["example_posterior"].sum(axis=2), None, rec)
    _log_state_mark(
        f"{paths.POSTERIOR}/truth", res, g["example_truth"], "true state", TRUTH_COLOUR, rec
    )
    for t in res.tasks:
        for pair, _ in paths.phi_slices():
            phi = res.phi_measured(t, f"phi_{pair}")  # NaN (grey): outside the trials
            _log_grid_map(paths.phi(t, pair), phi, 1.0, rec)
        probs = res.task(t, "example_probabilities")
        _log_grid_map(paths.example(t), np.nanmax(probs, axis=2), 1.0, rec)
        best = res.task(t, "example_best")
        _log_state_mark(f"{paths.example(t)}/best", res, best, "chosen p", ABORT_COLOUR, rec)
        _log_calibration(t, res.summary["tasks"][t], rec)
    rr.log(
        paths.POSTGRASP_TABLE,
        rr.TextDocument(postgrasp_markdown(res), media_type="text/markdown"),
        static=True,
        recording=rec,
    )


def postgrasp_markdown(res: PostgraspResults) -> str:
    """Per task and decision rule: ECE and success rate at each rejected fraction."""
    fractions = sorted(
        {
            float(f)
            for t in res.tasks
            for rule in POSTGRASP_RULES
            for f in rejection_points(res.summary["tasks"][t][rule])["fraction"]
        }
    )
    threshold = value(res.summary.get("config", {}), "threshold")
    out = [
        "### Post-grasp decisions (Eq. 3 belief vs most-likely pose)",
        "",
        f"Example: {res.example_name}. Success rate of the validation grasps when the "
        "lowest-predicted fraction is rejected (n accepted).",
        "",
        "| task | rule | ECE | "
        + " | ".join(f"rejecting {100 * f:.0f}%" for f in fractions)
        + f" | not aborted at {fmt(threshold)} |",
        "|---|---|---|" + "---|" * (len(fractions) + 1),
    ]
    for t in res.tasks:
        for rule in POSTGRASP_RULES:
            r = res.summary["tasks"][t][rule]
            curve = rejection_points(r)
            at = {f: i for i, f in enumerate(curve["fraction"])}
            cells = [
                f"{fmt(curve['success_rate'][at[f]])} (n={curve['n_accepted'][at[f]]})"
                if f in at
                else DASH
                for f in fractions
            ]
            out.append(
                f"| {t} | {RULE_LABELS[rule]} | {fmt(value(r, 'ece'), '.3f')} | "
                + " | ".join(cells)
                + f" | {fmt(value(r, 'accepted_success_rate'))} |"
            )
    out += [
        "",
        "Images: viridis, one pixel per grid cell; prior and posterior scaled to their "
        "maximum, φ and P(a_p|z) on 0–1; grey φ cells lie outside the trials' errors "
        "(no data: φ is taken as 0 there). Maps: x_palm →, y_palm ↑; φ slices: first "
        "error →, second ↑. " + _extent_line(res),
    ]
    return "\n".join(out)


def _extent_line(res: PostgraspResults) -> str:
    """The extents of the post-grasp images, in mm and degrees."""
    g, e = res.grids, res.error_axes()
    lo, hi = g["grid_lower"], g["grid_upper"]

    def span(values, scale, unit) -> str:
        return f"{scale * np.min(values):+.0f}..{scale * np.max(values):+.0f} {unit}"

    return (
        f"Grid: x_palm {span([lo[0], hi[0]], 1e3, 'mm')}, y_palm {span([lo[1], hi[1]], 1e3, 'mm')}; "
        f"errors: axial {span(e['axial'], 1e3, 'mm')}, lateral {span(e['lateral'], 1e3, 'mm')}, "
        f"tilt {span(e['tilt'], 180 / math.pi, '°')}."
    )
