"""Joint streams of a real robot onto the signature grid: pure maths, no I/O.

A bag's joint samples come at the robot's rate, with jitter, sometimes out of order or
with gaps.  An imported grasp keeps its source samples (the grasp file holds them as
recorded, so the source rate is kept); the reader puts them on the signature grid
``t_k = k / rate, k = 1 .. T rate`` by linear interpolation between the two samples that
bracket each ``t_k`` (:func:`grasplog.schemas.recording.reader.signature_grid`).

Error bound of linear interpolation (the classical remainder of the two-point Lagrange
interpolant): for a joint angle ``q`` twice differentiable on a sample interval of length
``h``, ``|q(t) - L q(t)| <= h^2 / 8 * max |q''|``.  :func:`interpolation_bound` gives
that bound for a grasp, with ``h`` its largest sample spacing and ``max |q''|`` estimated
from the samples' second divided differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Stream:
    """Samples of the signature joints: ``t`` (N,) seconds increasing, ``position`` etc. (N, C)."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    out_of_order: int = 0  # samples that came before an earlier stamp (sorted here)
    duplicates: int = 0  # samples of a stamp already seen (the first kept)

    @property
    def rate(self) -> float:
        """The median sample rate, Hz (0 with fewer than two samples)."""
        if len(self.t) < 2:
            return 0.0
        return float(1.0 / np.median(np.diff(self.t)))


def ordered(t, position, velocity, effort) -> Stream:
    """The samples sorted by stamp, duplicates of a stamp dropped; counts of both kept."""
    t = np.asarray(t, dtype=float)
    out_of_order = int(np.sum(np.diff(t) < 0)) if len(t) > 1 else 0
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.concatenate(([True], np.diff(t) > 0)) if len(t) else np.zeros(0, bool)
    arrays = [np.asarray(a, dtype=float)[order][keep] for a in (position, velocity, effort)]
    return Stream(t[keep], *arrays, out_of_order, int(len(t) - keep.sum()))


def window(stream: Stream, start: float, duration: float, lead: float = 0.0) -> Stream | None:
    """The samples of ``[start + lead, start + duration]`` plus the one on each side that
    brackets it, with times from ``start``; None if the stream does not cover it (``lead``:
    the first grid time, one period, as the grid is ``(0, T]``)."""
    t = stream.t
    eps = 1e-9  # a sample within 1 ns of an end is on it (float seconds of ns stamps)
    first = int(np.searchsorted(t, start + lead + eps, side="right")) - 1
    last = int(np.searchsorted(t, start + duration - eps, side="left"))
    if first < 0 or last >= len(t):
        return None
    s = slice(first, last + 1)
    return Stream(t[s] - start, stream.position[s], stream.velocity[s], stream.effort[s], 0, 0)


def largest_gap(t: np.ndarray) -> tuple[float, float]:
    """``(gap, at)``: the longest spacing between consecutive samples and where it starts."""
    if len(t) < 2:
        return float("inf"), float(t[0]) if len(t) else 0.0
    d = np.diff(t)
    i = int(np.argmax(d))
    return float(d[i]), float(t[i])


def interpolation_bound(t: np.ndarray, position: np.ndarray) -> float:
    """``h^2 / 8 * max |q''|`` over the channels: the bound on the linear interpolation
    error of samples ``position`` (N, C) taken at ``t`` (N,), ``h`` the largest spacing and
    ``q''`` estimated by second divided differences (radians)."""
    if len(t) < 3:
        return float("inf")
    h = np.diff(t)
    slope = np.diff(position, axis=0) / h[:, None]
    second = 2.0 * np.diff(slope, axis=0) / (h[:-1] + h[1:])[:, None]
    return float(h.max() ** 2 / 8.0 * np.abs(second).max())
