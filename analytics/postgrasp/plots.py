"""Figures of the post-grasp evaluation (post-grasp paper, Figs. 2-4) as PNG files.

:func:`write_plots` reads what ``grasplog postgrasp run`` saved (checked by
:func:`grasplog.analytics.postgrasp.files.read_postgrasp_results`) and draws ``prior.png``,
``posterior_example.png`` (Fig. 2), ``requirement_<task>.png`` (Fig. 3) and
``calibration.png`` (Fig. 4) into ``<out>/plots/`` (docs/postgrasp.md lists what each
shows). Pure plotting on Matplotlib's Agg canvas; lengths in mm, angles in degrees;
``theta`` is the in-hand axis angle of :mod:`grasplog.schemas.ground.inhand` and ``r`` the paper's
axis offset (:func:`~grasplog.schemas.ground.inhand.perpendicular_offset`), not the polar
coordinates ``HeldMarker.r`` / ``HeldMarker.theta`` of the recording.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
from grasplog.analytics.figure import new_figure, save_png
from grasplog.analytics.postgrasp.decision import BELIEF, MOST_LIKELY
from grasplog.analytics.postgrasp.files import (
    ERROR_INDEX,
    PHI_SLICES,
    POSTGRASP_RULES,
    RULE_KEY,
    RULE_LABELS,
    PostgraspResults,
    calibration_points,
    read_postgrasp_results,
    rejection_points,
)
from grasplog.schemas.ground.inhand import perpendicular_offset
from grasplog.schemas.ground.text import number
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.figure import Figure

PLOTS_DIR = "plots"
MM = 1e3  # metres to millimetres
RULE_COLOURS = {RULE_KEY[BELIEF]: "#1f77b4", RULE_KEY[MOST_LIKELY]: "#e6550d"}
SUCCESS_COLOUR = "#08306b"  # dark: successes (Fig. 3 left)
FAILURE_COLOUR = "#9ecae1"  # light: failures
TRUTH_COLOUR = "#d62728"  # the example's true state
MODE_COLOUR = "#f032e6"  # its most likely cell, or the chosen action p
CMAP = "viridis"  # densities and probabilities
NO_DATA_COLOUR = "#d9d9d9"  # cells without data (phi outside the trials' errors)
THIN_DATA = 50  # fewer sensing grasps than this: the figures say the prior is rough
ERROR_LABELS = {
    "axial": "axial error (mm)",
    "lateral": "lateral error (mm)",
    "tilt": "tilt error (deg)",
}


def _display(axis: str, values: np.ndarray) -> np.ndarray:
    """Errors for display: metres to mm, radians (``tilt``) to degrees."""
    values = np.asarray(values, dtype=float)
    return np.degrees(values) if axis == "tilt" else MM * values


def _new_figure(width: float, height: float, constrained: bool = True) -> Figure:
    """:func:`grasplog.analytics.figure.new_figure`, with room between a colour bar and
    the next panel."""
    fig = new_figure(width, height, constrained)
    if constrained:
        fig.get_layout_engine().set(wspace=0.06)
    return fig


def _cell_mass(density: np.ndarray, axis) -> np.ndarray:
    """Probability per grid cell of a density's marginal (summed over ``axis``; sums to 1)."""
    m = np.clip(np.nan_to_num(np.asarray(density, dtype=float)), 0.0, None).sum(axis=axis)
    total = m.sum()
    return m / total if total > 0 else m


def _heatmap(fig: Figure, ax: Axes, x, y, values, label: str, vmax: float | None = None) -> None:
    """``values[i_x, i_y]`` on centres ``x``, ``y`` with a colour bar; NaN cells (no data)
    are light grey."""
    mesh = ax.pcolormesh(
        x,
        y,
        np.ma.masked_invalid(np.asarray(values, dtype=float).T),
        shading="nearest",
        cmap=colormaps[CMAP].with_extremes(bad=NO_DATA_COLOUR),
        vmin=0.0,
        vmax=vmax,
    )
    fig.colorbar(mesh, ax=ax, label=label)


def _palm_map(fig: Figure, ax: Axes, res: PostgraspResults, values, label: str, **kw) -> None:
    xc, yc, _ = res.centres()
    _heatmap(fig, ax, MM * xc, MM * yc, values, label, **kw)
    ax.set_xlabel("x_palm (mm)")
    ax.set_ylabel("y_palm (mm)")
    ax.set_aspect("equal")


def _theta_curve(ax: Axes, res: PostgraspResults, values, label: str, **kw) -> None:
    _, _, tc = res.centres()
    ax.plot(np.degrees(tc), values, drawstyle="steps-mid", **kw)
    lo, hi = res.grids["grid_lower"][2], res.grids["grid_upper"][2]
    ax.set_xlim(np.degrees(lo), np.degrees(hi))
    ax.set_xlabel("θ, marker axis in the palm plane (deg)")
    ax.set_ylabel(label)
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)


def _state_marginals(fig: Figure, axes, res: PostgraspResults, density, name: str) -> None:
    """A density on the grid as its (x_palm, y_palm) and theta marginals, per grid cell."""
    cell = res.spacing()
    _palm_map(fig, axes[0], res, _cell_mass(density, 2), f"{name} per cell")
    axes[0].set_title(
        f"{name} over the palm plane (summed over θ)\n"
        f"cells {MM * cell[0]:.1f} × {MM * cell[1]:.1f} mm"
    )
    _theta_curve(axes[1], res, _cell_mass(density, (0, 1)), f"{name} per cell", color="k")
    axes[1].set_title(
        f"{name} over θ (summed over the palm plane)\ncells {np.degrees(cell[2]):.1f}°"
    )


def _mark_state(axes, state, label: str, marker: str, colour: str) -> None:
    """A state on the (x_palm, y_palm) map and on the theta curve (filled, black edge)."""
    axes[0].plot(MM * state[0], MM * state[1], marker, mfc=colour, mec="k", ms=13, label=label)
    axes[1].axvline(np.degrees(state[2]), color=colour, ls="--", lw=1.5, label=label)


def prior_figure(res: PostgraspResults) -> Figure:
    """Fig. 2 left and centre: sensing states in the paper's (theta, r) plane (axis angle,
    axis offset) and the prior ``P(x)``."""
    fig = _new_figure(16, 4.8)
    axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.1, 1.1, 1.0]})
    states = np.asarray(res.grids["sensing_states"], dtype=float)
    r = perpendicular_offset(states)
    axes[0].scatter(np.degrees(states[:, 2]), MM * r, s=6, color=SUCCESS_COLOUR, alpha=0.5, lw=0)
    axes[0].set_xlabel("θ, marker axis in the palm plane (deg)")
    axes[0].set_ylabel("r, axis offset from the palm centre (mm)")
    axes[0].set_title(f"Sensing states ({len(states)} grasps) in the (θ, r) plane")
    if len(states) < THIN_DATA:
        fig.suptitle(
            f"warning: the prior is estimated from only {len(states)} grasps; "
            "record more for a smooth density",
            color="#b35900",
        )
    axes[0].set_xlim(np.degrees(res.grids["grid_lower"][2]), np.degrees(res.grids["grid_upper"][2]))
    axes[0].grid(alpha=0.3)
    _state_marginals(fig, axes[1:], res, res.grids["prior"], "prior P(x)")
    return fig


def posterior_figure(res: PostgraspResults) -> Figure:
    """Fig. 2 right: ``P(x|z)`` of the example grasp with its true state and its mode."""
    fig = _new_figure(12, 4.8)
    axes = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.1, 1.0]})
    posterior = np.asarray(res.grids["example_posterior"], dtype=float)
    _state_marginals(fig, axes, res, posterior, "P(x|z)")
    mode = np.unravel_index(np.nanargmax(posterior), posterior.shape)
    most_likely = [c[i] for c, i in zip(res.centres(), mode, strict=True)]
    _mark_state(axes, res.grids["example_truth"], "true state", "X", TRUTH_COLOUR)
    _mark_state(axes, most_likely, "most likely cell", "P", MODE_COLOUR)
    for ax in axes:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    fig.suptitle(f"Posterior of the example, {res.example_name}")
    return fig


def _trial_scatter(ax: Axes, errors: np.ndarray, outcomes: np.ndarray, a: str, b: str) -> None:
    """Perturbed trials projected on two error axes: failures light, successes dark on top."""
    k = ERROR_INDEX
    x, y = _display(a, errors[:, k[a]]), _display(b, errors[:, k[b]])
    for keep, colour, word in (
        (~outcomes, FAILURE_COLOUR, "failure"),
        (outcomes, SUCCESS_COLOUR, "success"),
    ):
        ax.scatter(x[keep], y[keep], s=9, color=colour, lw=0, label=f"{word} ({keep.sum()})")
    ax.set_xlabel(ERROR_LABELS[a])
    ax.set_ylabel(ERROR_LABELS[b])
    ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    ax.grid(alpha=0.3)


def requirement_figure(res: PostgraspResults, task: str) -> Figure:
    """Fig. 3 for one task: trials, slices of ``phi(e)``, and the example's ``P(a_p|z)``."""
    fig = _new_figure(16, 13, constrained=False)  # the biggest figure, laid out by hand
    grid = fig.add_gridspec(
        3, 3, left=0.045, right=0.975, bottom=0.045, top=0.965, wspace=0.3, hspace=0.3
    )
    errors = np.asarray(res.task(task, "trial_errors"), dtype=float)
    outcomes = res.task(task, "trial_outcomes")
    axes_e = res.error_axes()
    for row, (key, (a, b)) in enumerate(PHI_SLICES.items()):
        third = ({"axial", "lateral", "tilt"} - {a, b}).pop()
        scatter = fig.add_subplot(grid[row, 0])
        _trial_scatter(scatter, errors, outcomes, a, b)
        scatter.set_title(f"{task}: {len(errors)} perturbed trials (any {third} error)")
        phi = fig.add_subplot(grid[row, 1], sharex=scatter, sharey=scatter)
        x, y = _display(a, axes_e[a]), _display(b, axes_e[b])
        _heatmap(fig, phi, x, y, res.phi_measured(task, key), "φ = P(success | e)", vmax=1.0)
        phi.plot(0, 0, "+", color="w", ms=10)
        phi.set_xlabel(ERROR_LABELS[a])
        phi.set_ylabel(ERROR_LABELS[b])
        phi.set_title(f"{task}: requirement φ(e), {third} error = 0\ngrey: no trials there")
    probs = np.asarray(res.task(task, "example_probabilities"), dtype=float)
    best = res.task(task, "example_best")
    truth = res.grids["example_truth"]
    ax_map, ax_theta = fig.add_subplot(grid[0, 2]), fig.add_subplot(grid[1, 2])
    _palm_map(fig, ax_map, res, np.nanmax(probs, axis=2), "P(a_p = 1 | z), max over θ", vmax=1)
    ax_map.set_title(f"{task}: P(a_p|z) ∀p, max over θ\nexample: {res.example_name}")
    _theta_curve(ax_theta, res, np.nanmax(probs, axis=(0, 1)), "P(a_p = 1 | z)", color="k")
    ax_theta.set_ylim(0.0, 1.02)
    ax_theta.set_title(f"{task}: P(a_p|z), max over (x_palm, y_palm)")
    _mark_state((ax_map, ax_theta), best, "chosen p", "*", MODE_COLOUR)
    _mark_state((ax_map, ax_theta), truth, "true state", "X", TRUTH_COLOUR)
    for ax in (ax_map, ax_theta):
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    text = fig.add_subplot(grid[2, 2])
    text.axis("off")
    text.text(0.0, 1.0, _task_text(res, task), va="top", family="monospace", fontsize=10)
    return fig


def _task_text(res: PostgraspResults, task: str) -> str:
    """The numbers behind one requirement figure, as a few lines of text."""
    info = res.summary["tasks"].get(task, {})
    best, truth = res.task(task, "example_best"), res.grids["example_truth"]
    probs = np.asarray(res.task(task, "example_probabilities"), dtype=float)

    def state(x) -> str:
        return f"({MM * x[0]:+.1f} mm, {MM * x[1]:+.1f} mm, {np.degrees(x[2]):.0f}°)"

    lines = [
        f"task: {task}",
        f"trials: {len(res.task(task, 'trial_outcomes'))}, "
        f"success rate {np.mean(res.task(task, 'trial_outcomes')):.2f}",
        f"φ(0) = {_num(info.get('phi0'))}",
        "",
        f"example: {res.example_name}",
        f"true state  {state(truth)}",
        f"chosen p    {state(best)}",
        f"max P(a_p|z) = {np.nanmax(probs):.3f}",
    ]
    for rule in POSTGRASP_RULES:
        r = info.get(rule, {})
        lines += [
            "",
            f"{RULE_LABELS[rule]}: success {_num(r.get('success_rate'))}, ECE {_num(r.get('ece'))}",
        ]
    return "\n".join(lines)


def _num(v, spec: str = ".3f") -> str:
    return number(v, spec)


def _error_bars(y: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Matplotlib ``yerr`` (2, n) of an interval around ``y``; none where it is unknown."""
    return np.nan_to_num(np.abs(np.stack([y - low, high - y])))


def _count_labels(ax: Axes, x, y, counts, colour: str, below: bool) -> None:
    for xi, yi, n in zip(x, y, counts, strict=True):
        ax.annotate(
            f"n={n}",
            (xi, yi),
            textcoords="offset points",
            xytext=(6, -12 if below else 6),
            fontsize=7,
            color=colour,
        )


def _rule_curve(ax: Axes, k: int, rule: str, x, y: str, c: dict, count: str, **style) -> None:
    """One rule's points ``(x, c[y])`` with their 95% intervals and counts (Fig. 4)."""
    colour = RULE_COLOURS[rule]
    yerr = _error_bars(c[y], c["ci_low"], c["ci_high"])
    ax.errorbar(x, c[y], yerr=yerr, fmt="o-", color=colour, capsize=3, ms=5, **style)
    _count_labels(ax, x, c[y], c[count], colour, below=k > 0)


def _calibration_panel(ax: Axes, task: str, info: dict) -> None:
    """Observed vs predicted success per bin, Wilson intervals, counts (Fig. 4 centre)."""
    ax.plot([0, 1], [0, 1], color="#7f7f7f", ls="--", lw=1, label="perfect calibration")
    for k, rule in enumerate(POSTGRASP_RULES):
        c = calibration_points(info[rule])
        label = f"{RULE_LABELS[rule]}, ECE {_num(info[rule].get('ece'))}"
        _rule_curve(ax, k, rule, c["predicted"], "observed", c, "count", lw=1.2, label=label)
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.02, 1.08)
    ax.set_aspect("equal")
    ax.set_xlabel("predicted P(success), bin mean")
    ax.set_ylabel("observed success rate (Wilson 95% CI)")
    ax.set_title(f"{task}: calibration, belief vs most-likely rule")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    ax.grid(alpha=0.3)


def _rejection_panel(ax: Axes, task: str, info: dict) -> None:
    """Success rate of the accepted grasps vs the fraction rejected (Fig. 4 right)."""
    top = 0.0
    for k, rule in enumerate(POSTGRASP_RULES):
        c = rejection_points(info[rule])
        x = 100 * c["fraction"] + 0.6 * (k - 0.5)  # percent, the two rules' bars apart
        _rule_curve(ax, k, rule, x, "success_rate", c, "n_accepted", label=RULE_LABELS[rule])
        top = max(top, float(np.nanmax(x, initial=0.0)))
    ax.set_xlim(-3, (top or 100) + 8)
    ax.set_ylim(-0.02, 1.08)
    ax.set_xlabel("grasps rejected, lowest predicted first (%)")
    ax.set_ylabel("success rate of accepted grasps (95% CI)")
    ax.set_title(f"{task}: success vs rejection")
    ax.legend(loc="lower right", fontsize=8, framealpha=0.8)
    ax.grid(alpha=0.3)


def calibration_figure(res: PostgraspResults) -> Figure:
    """Fig. 4 centre and right, one row per task of ``postgrasp.json``."""
    tasks = list(res.summary["tasks"])
    fig = _new_figure(12, 5.2 * len(tasks))
    axes = fig.subplots(len(tasks), 2, squeeze=False, gridspec_kw={"width_ratios": [1, 1.15]})
    for row, task in zip(axes, tasks, strict=True):
        info = res.summary["tasks"][task]
        _calibration_panel(row[0], task, info)
        _rejection_panel(row[1], task, info)
    return fig


def write_plots(out_dir: Path) -> list[Path]:
    """Draw the post-grasp figures of an evaluation's output directory into ``plots/``.

    Parameters
    ----------
    out_dir : the directory ``grasplog postgrasp run`` wrote ``postgrasp.json`` and
        ``postgrasp_grids.npz`` into (by default ``SESSION/derived/postgrasp``).

    Returns
    -------
    list of Path
        ``prior.png``, ``posterior_example.png``, ``requirement_<task>.png`` per task of
        the grids file, ``calibration.png``, in that order.

    Raises
    ------
    DataError
        An artifact is missing, unreadable or lacks a key (the message names the file and
        the key and says to run ``grasplog postgrasp run SESSION`` first).
    """
    res = read_postgrasp_results(Path(out_dir))
    plots = Path(out_dir) / PLOTS_DIR
    plots.mkdir(parents=True, exist_ok=True)
    return [save_png(draw(res), plots / name) for name, draw in figures(res)]


def figures(res: PostgraspResults) -> list[tuple[str, Callable[[PostgraspResults], Figure]]]:
    """``(file name, figure factory)`` of every figure :func:`write_plots` draws, in order:
    one requirement figure per task of the grids file."""
    return [
        ("prior.png", prior_figure),
        ("posterior_example.png", posterior_figure),
        *((f"requirement_{t}.png", partial(requirement_figure, task=t)) for t in res.tasks),
        ("calibration.png", calibration_figure),
    ]
