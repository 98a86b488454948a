"""Settings of a post-grasp evaluation: :class:`EvalConfig` holds every default.

Post-grasp paper, Sec. II-B (the perturbation ``eps`` of the task trials) and Sec. III
(sizes of the sensing, trial and validation sets); the choices are in docs/postgrasp.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from schemas.ground.errors import DataError

DEFAULT_EPS = {
    "place": (0.02, 0.02, 0.35),
    "drop": (0.02, 0.02, 0.35),
    "insert": (0.02, 0.005, 0.07),
}
"""Half widths of the uniform perturbation per task: axial m, lateral m, tilt rad."""

LABELS = ("truth", "vision")
"""What labels the states the models learn from: the simulator, or the vision system."""


@dataclass
class EvalConfig:
    """Sizes and seeds of an evaluation: the one place of their defaults.

    See :func:`analytics.postgrasp.evaluation.evaluate_states`.
    """

    tasks: tuple[str, ...] = ("place", "drop", "insert")
    n_sensing: int = 2000
    n_trials: int = 1000
    n_validation: int = 500
    threshold: float = 0.5
    seed: int = 0
    eps_half_width: dict = field(default_factory=lambda: dict(DEFAULT_EPS))
    grid_shape: tuple[int, ...] = (16, 16, 24)
    bins: int = 10
    labels: str = "truth"
    max_gp_samples: int = 1000


def check_eps(eps_half_width: Sequence[float]) -> np.ndarray:
    """Three non-negative half widths (axial m, lateral m, tilt rad) as an array."""
    eps = np.asarray(eps_half_width, dtype=float).reshape(-1)
    if eps.shape != (3,) or not np.all(np.isfinite(eps)) or np.any(eps < 0):
        raise DataError(
            "--eps: give three non-negative half widths (axial m, lateral m, tilt rad), "
            f"e.g. 0.02,0.02,0.35 (got {tuple(eps_half_width)})"
        )
    return eps


def task_eps(eps_half_width, task: str) -> tuple[float, float, float]:
    """The half widths for ``task`` from a per-task mapping or one triple for all tasks."""
    if isinstance(eps_half_width, dict):
        value = eps_half_width.get(task, DEFAULT_EPS.get(task))
    else:
        value = eps_half_width
    return tuple(float(v) for v in check_eps(value))
