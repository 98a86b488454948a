"""Choosing the action ``a_p`` or aborting (post-grasp paper, Sec. II-C, Eq. 3).

``P(a_p = 1|z) = sum_x phi(x - p) P(x|z) dx`` for every grid action ``p``; the belief
rule takes its argmax, the most-likely rule (the paper's baseline) acts on the mode of
the belief. :data:`RULES` names the two rules once.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
from grasplog.analytics.postgrasp.config import THRESHOLD
from grasplog.analytics.postgrasp.grid import StateGrid
from grasplog.analytics.postgrasp.requirement import TaskRequirement, requirement_matrix
from grasplog.schemas.ground.errors import DataError

BELIEF = "belief"
MOST_LIKELY = "most-likely"
RULES = (BELIEF, MOST_LIKELY)
"""The decision rules, as trial kinds, validation folders and report lines name them."""


@dataclass(frozen=True)
class Decision:
    """Outcome of the action choice for one grasp.

    Attributes
    ----------
    p_best : array, shape (d,)
        Chosen action parameter (a grid state).
    probability : float
        Success probability the decision rule claims for ``p_best``.
    abort : bool
        ``probability < threshold``: do not execute the task.
    probabilities : array, shape (G,)
        ``P(a_p = 1|z)`` of Eq. 3 for every grid action ``p``.
    index : int
        Grid index of ``p_best``.
    """

    p_best: np.ndarray
    probability: float
    abort: bool
    probabilities: np.ndarray
    index: int

    @property
    def belief_probability(self) -> float:
        """Eq. 3 probability of ``p_best`` under the full belief."""
        return float(self.probabilities[self.index])


Requirement = TaskRequirement | np.ndarray | Callable[[np.ndarray], np.ndarray]


def _matrix_of(requirement: Requirement, grid: StateGrid) -> np.ndarray:
    if isinstance(requirement, TaskRequirement):
        return requirement.matrix(grid)
    if callable(requirement):
        return requirement_matrix(requirement, grid)
    m = np.asarray(requirement)
    if m.dtype != np.float32:  # our own matrices are float32: use them as they are, no copy
        m = m.astype(float)
    if m.shape != (grid.size, grid.size):
        raise DataError(f"requirement matrix must be ({grid.size}, {grid.size}), got {m.shape}")
    return m


def _check_posterior(posterior: np.ndarray, grid: StateGrid) -> np.ndarray:
    post = np.asarray(posterior, dtype=float)
    if post.shape[-1:] != (grid.size,):
        raise DataError(
            f"posterior must have one value per grid cell ({grid.size}), got {post.shape}"
        )
    if not np.all(np.isfinite(post)) or np.any(post < 0):
        raise DataError("posterior must be finite and non-negative")
    return post


def success_probabilities(
    posterior: np.ndarray, requirement: Requirement, grid: StateGrid
) -> np.ndarray:
    """Post-grasp paper, Eq. 3: ``P(a_p = 1|z) = sum_g phi(x_g - p) P(x_g|z) dx`` per grid ``p``.

    Parameters
    ----------
    posterior : array, shape (G,) or (B, G)
        Posterior density on the grid (as from :meth:`SensingModel.posterior`).
    requirement : TaskRequirement, callable ``phi(errors)`` or (G, G) matrix
    grid : StateGrid

    Returns
    -------
    array, shape (G,) or (B, G)
    """
    post = _check_posterior(posterior, grid)
    matrix = _matrix_of(requirement, grid)
    out = post.astype(matrix.dtype, copy=False) @ matrix  # float32 keeps (G, G) uncopied
    return np.clip(out.astype(float) * grid.cell_volume, 0.0, 1.0)


def _check_threshold(threshold: float) -> float:
    if not 0.0 <= threshold <= 1.0:
        raise DataError(f"abort threshold must be a probability in [0, 1], got {threshold}")
    return float(threshold)


def decide(
    posterior: np.ndarray,
    requirement: Requirement,
    grid: StateGrid,
    threshold: float = THRESHOLD,
    probabilities: np.ndarray | None = None,
    rule: str = BELIEF,
) -> Decision:
    """Choose the action ``a_p`` by one of the :data:`RULES`, or abort (post-grasp paper, Eq. 3).

    ``BELIEF``: ``p_best = argmax_p P(a_p = 1|z)``, claiming that probability.
    ``MOST_LIKELY``, the baseline of the paper's comparison: act on the most likely pose
    ``p = argmax_x P(x|z)`` alone, claiming ``phi(0)`` (a point estimate believes it is
    exactly right); the Eq. 3 probability of that action under the full belief is
    ``Decision.belief_probability``.  Either rule aborts when its claimed probability is
    below ``threshold``.  ``probabilities``: Eq. 3 for this posterior if already computed
    (:func:`success_probabilities`), so that both rules can share it.
    """
    threshold = _check_threshold(threshold)
    if rule not in RULES:
        raise DataError(f"unknown decision rule {rule!r}: choose from {', '.join(RULES)}")
    if rule == BELIEF:
        probs = _eq3(posterior, requirement, grid, probabilities)
        best = int(np.argmax(probs))
        claimed = float(probs[best])
    else:
        post = _check_posterior(posterior, grid).reshape(-1)
        matrix = _matrix_of(requirement, grid)
        best = int(np.argmax(post))
        claimed = float(matrix[best, best])  # phi(x_g - x_g) = phi(0)
        probs = _eq3(post, matrix, grid, probabilities)
    return Decision(
        p_best=grid.point(best),
        probability=claimed,
        abort=bool(claimed < threshold),
        probabilities=probs,
        index=best,
    )


most_likely_decision = partial(decide, rule=MOST_LIKELY)
"""The baseline rule: :func:`decide` with ``rule=MOST_LIKELY``."""


def _eq3(posterior, requirement, grid: StateGrid, probabilities) -> np.ndarray:
    """Eq. 3 of one posterior: the given ``probabilities`` (checked) or computed."""
    if probabilities is None:
        post = _check_posterior(posterior, grid).reshape(-1)
        return success_probabilities(post, requirement, grid)
    probs = np.asarray(probabilities, dtype=float)
    if probs.shape != (grid.size,):
        raise DataError(f"probabilities must have one value per grid cell ({grid.size})")
    return probs


@dataclass
class GraspDecision:
    """What :func:`decide_grasp` says for one grasp and one task."""

    task: str
    p_best: np.ndarray
    probability: float
    abort: bool
    most_likely: np.ndarray
    most_likely_probability: float


def decide_grasp(
    models: dict, z: np.ndarray, threshold: float = THRESHOLD, tasks: Sequence[str] | None = None
) -> dict[str, GraspDecision]:
    """Eq. 3 for one end-of-grasp reading ``z``: per task (all, or ``tasks``) the best ``p``,
    its success probability, abort or not; and the most likely pose with its Eq. 3
    probability."""
    grid, sensing = models["grid"], models["sensing"]
    post = sensing.posterior(np.asarray(z, dtype=float))
    out = {}
    for task, req in models["requirements"].items():
        if tasks is not None and task not in tasks:
            continue
        probs = success_probabilities(post, req, grid)
        d = decide(post, req, grid, threshold, probs)
        m = most_likely_decision(post, req, grid, threshold, probs)
        out[task] = GraspDecision(
            task, d.p_best, d.probability, d.abort, m.p_best, m.belief_probability
        )
    return out
