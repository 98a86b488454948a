"""Per-grasp plots for Rerun: the signature and p(t) of one grasp as 2D drawings.

A Rerun time-series plot queries a *range* of its timeline, so on a session laid end to
end it shows whatever falls in its window, often the end of one grasp and the start of
the next, while images show the latest frame.  These plots are instead one row per grasp,
logged at the same index as the grasp's frame and annotations: every panel is a
latest-at query, so at any time on any timeline they all show the same grasp.  The x axis
is time within the grasp, 0..T, with the abort points t_i = i T / n marked (abort paper,
Fig. 4); axes, ticks and titles are drawn once (static).

Coordinates: ``PX_PER_S`` pixels per second to the right, ``HEIGHT`` pixels up for the
value range (image y points down, so values are flipped).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import rerun as rr
from grasplog.analytics.view.paths import PROBABILITY_PLOT, SIGNATURE_PLOT

PX_PER_S = 100.0  # pixels per second of grasp time
HEIGHT = 200.0  # pixels of the value range
STRIP_RATE = 50.0  # Hz: the signature drawn at 50 of its 100 samples per second
AXIS_COLOUR = (140, 140, 140)
GRID_COLOUR = (90, 90, 90)


@dataclass(frozen=True)
class PlotFrame:
    """A plot box: x in seconds 0..duration, y in values lo..hi."""

    duration: float
    lo: float
    hi: float

    def xy(self, t, v) -> np.ndarray:
        t, v = np.asarray(t, dtype=float), np.asarray(v, dtype=float)
        y = HEIGHT * (1.0 - (v - self.lo) / (self.hi - self.lo))
        return np.column_stack([PX_PER_S * t, y]).astype(np.float32)


def signature_frame(duration: float, values: np.ndarray) -> PlotFrame:
    """A frame for encoder angles: the range of ``values`` rounded out to 0.5 rad."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    lo = math.floor(2 * float(finite.min(initial=0.0))) / 2 if finite.size else 0.0
    hi = math.ceil(2 * float(finite.max(initial=1.0))) / 2 if finite.size else 1.0
    return PlotFrame(duration, lo, hi if hi > lo else lo + 1.0)


def _ticks(lo: float, hi: float) -> np.ndarray:
    """Round tick values in [lo, hi], four to eight of them."""
    for step in (0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0):
        if (hi - lo) / step <= 7:
            break
    first = math.ceil(lo / step - 1e-9) * step
    return np.arange(first, hi + 1e-9, step)


def log_axes(
    entity: str,
    frame: PlotFrame,
    y_label: str,
    abort_times: np.ndarray | None,
    rec,
    legend: list[tuple[str, tuple[int, int, int]]] = (),
) -> None:
    """Box, grid, tick labels, axis titles, abort-point lines and a legend (static)."""
    w, h = PX_PER_S * frame.duration, HEIGHT
    xt = np.arange(0.0, frame.duration + 1e-9, 0.5)
    yt = _ticks(frame.lo, frame.hi)
    box = [[[0, 0], [w, 0], [w, h], [0, h], [0, 0]]]
    grid = [[[0, y], [w, y]] for y in frame.xy(np.zeros_like(yt), yt)[:, 1]]
    rr.log(
        f"{entity}/axes",
        rr.LineStrips2D(box, colors=AXIS_COLOUR, radii=0.6),
        static=True,
        recording=rec,
    )
    rr.log(
        f"{entity}/grid",
        rr.LineStrips2D(grid, colors=GRID_COLOUR, radii=0.25, draw_order=1.0),
        static=True,
        recording=rec,
    )
    labels = [f"{t:g}" for t in xt] + [f"{v:g}" for v in yt] + ["t within the grasp (s)", y_label]
    pos = [[PX_PER_S * t, h + 10] for t in xt] + [
        [-18, y] for y in frame.xy(np.zeros_like(yt), yt)[:, 1]
    ]
    pos += [[w / 2, h + 26], [-18, -14]]
    rr.log(
        f"{entity}/labels",
        rr.Points2D(pos, radii=0.01, colors=AXIS_COLOUR, labels=labels, show_labels=True),
        static=True,
        recording=rec,
    )
    if abort_times is not None and len(abort_times):
        lines = [[[PX_PER_S * t, 0], [PX_PER_S * t, h]] for t in abort_times]
        names = [f"t{i + 1}" if len(abort_times) <= 16 else "" for i in range(len(abort_times))]
        rr.log(
            f"{entity}/abort_points",
            rr.LineStrips2D(lines, colors=(120, 120, 170), radii=0.35, draw_order=2.0),
            rr.Points2D(
                [[PX_PER_S * t, -6] for t in abort_times],
                radii=0.01,
                labels=names,
                show_labels=True,
                colors=(120, 120, 170),
            ),
            static=True,
            recording=rec,
        )
    if legend:
        rr.log(
            f"{entity}/legend",
            rr.Points2D(
                [[w + 75, 14 + 18 * k] for k in range(len(legend))],
                colors=[c for _, c in legend],
                radii=4.0,
                labels=[name for name, _ in legend],
                show_labels=True,
            ),
            static=True,
            recording=rec,
        )


def signature_strips(frame: PlotFrame, t: np.ndarray, positions: np.ndarray) -> list[np.ndarray]:
    """One strip per channel of a grasp's encoder positions (S, C), at STRIP_RATE."""
    if len(t) < 2:
        return []
    step = max(1, int(round(1.0 / (STRIP_RATE * float(np.median(np.diff(t)))))))
    idx = np.arange(0, len(t), step)
    if idx[-1] != len(t) - 1:
        idx = np.append(idx, len(t) - 1)
    keep = t[idx] <= frame.duration + 1e-9
    idx = idx[keep]
    return [frame.xy(t[idx], positions[idx, c]) for c in range(positions.shape[1])]


def log_signature(frame: PlotFrame, t, positions, colours, rec) -> None:
    """The grasp's signature as coloured strips (at the current time of ``rec``)."""
    rr.log(
        SIGNATURE_PLOT,
        rr.LineStrips2D(
            signature_strips(frame, t, positions), colors=colours, radii=1.0, draw_order=10.0
        ),
        recording=rec,
    )


def log_probability(
    frame: PlotFrame,
    t: np.ndarray,
    p: np.ndarray,
    cutoff: np.ndarray,
    abort_at: tuple[float, float] | None,
    colours: dict[str, tuple[int, int, int]],
    rec,
) -> None:
    """p_i at the abort points, the cut-off pi(t) as a step line, the abort (red cross).

    Empty rows where a grasp has no p(t) or no abort clear the previous grasp's."""
    if len(t):
        steps_t = np.repeat(np.append(0.0, t), 2)[1:-1]
        steps_v = np.repeat(cutoff, 2)
        p_strip = [frame.xy(t, p)]
        cut_strip = [frame.xy(steps_t, steps_v)]
        points = frame.xy(t, p)
    else:
        p_strip, cut_strip, points = [], [], np.zeros((0, 2), np.float32)
    rr.log(
        f"{PROBABILITY_PLOT}/p",
        rr.LineStrips2D(p_strip, colors=colours["p"], radii=1.2, draw_order=10.0),
        recording=rec,
    )
    rr.log(
        f"{PROBABILITY_PLOT}/p_points",
        rr.Points2D(points, colors=colours["p"], radii=2.5, draw_order=11.0),
        recording=rec,
    )
    rr.log(
        f"{PROBABILITY_PLOT}/cutoff",
        rr.LineStrips2D(cut_strip, colors=colours["cutoff"], radii=1.2, draw_order=9.0),
        recording=rec,
    )
    abort = [] if abort_at is None else [frame.xy([abort_at[0]], [abort_at[1]])[0]]
    rr.log(
        f"{PROBABILITY_PLOT}/abort",
        rr.Points2D(
            abort,
            colors=colours["abort"],
            radii=6.0,
            labels=["abort"] * len(abort),
            show_labels=True,
            draw_order=12.0,
        ),
        recording=rec,
    )
