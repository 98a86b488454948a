"""The decisions of a live attempt: one set of types for the writer and the reader.

The simulator (:mod:`grasplog.recorder.grasp`) makes them, the grasp file
(``/grasp/abort_decision``, ``/grasp/task_decision``: ``AbortDecision`` and ``TaskDecision``
of ``grasplog.proto``) stores them field for field, and
:func:`grasplog.schemas.recording.reader.read_grasp` gives back the same types, so every
consumer reads ``decision.probability`` and ``task.execute``, never a position in a tuple or
a key of a dict.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple


class LiveDecision(NamedTuple):
    """Rule (1) of the abort paper at one abort point of a live attempt: abort at t_i if
    p_i < pi_i. (A named tuple: ``t, i, n, p, pi, abort = decision`` reads it too.)"""

    t: float  # seconds, t_i
    abort_point: int  # i, 1-based
    n_abort_points: int
    probability: float  # p_i
    cutoff: float  # pi_i
    abort: bool


@dataclass(frozen=True)
class LiveTaskDecision:
    """The post-grasp stage of a live attempt that held one marker (``grasplog run --task``).

    Post-grasp paper, Sec. II-C: the action ``p_best`` of Eq. 3 is executed, or the task is
    aborted when its success probability is below ``threshold``.
    """

    task: str
    action: tuple[float, float, float]  # p_best (x_palm m, y_palm m, theta rad)
    probability: float  # post-grasp paper, Eq. 3: success probability of p_best
    threshold: float
    execute: bool
    success: bool  # outcome of the executed action (False when aborted)
    trial_seed: int
    duration: float  # seconds of simulated task motion (0 when aborted)
