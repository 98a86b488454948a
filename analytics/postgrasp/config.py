"""Settings of a post-grasp evaluation: :class:`EvalConfig` holds every default.

Light on purpose (standard library only at import): the CLI reads its defaults.

Post-grasp paper, Sec. II-B (the perturbation ``eps`` of the task trials) and Sec. III
(sizes of the sensing, trial and validation sets); the choices are in docs/postgrasp.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from grasplog.recorder.config import TASKS, check_task
from grasplog.schemas.ground.errors import ConfigError, DataError

DEFAULT_EPS = {
    "place": (0.02, 0.02, 0.35),
    "drop": (0.02, 0.02, 0.35),
    "insert": (0.02, 0.005, 0.07),
}
"""Half widths of the uniform perturbation per task: axial m, lateral m, tilt rad."""

LABELS = ("truth", "vision")
"""What labels the states the models learn from: the simulator, or the vision system."""

QUICK = {"n_trials": 200, "n_validation": 60, "n_sensing": 200}
"""The sizes of a quick run (``grasplog postgrasp run --quick``)."""

MIN_SAMPLES = 5
"""The fewest samples any model of the framework is fitted to."""

MIN_GP_SAMPLES = 5
"""The fewest samples a Gaussian-process fit of the sensing model may be given."""


#: abort a post-grasp task when its best action's Eq. 3 success probability is below this
THRESHOLD = 0.5


@dataclass
class EvalConfig:
    """Sizes and seeds of an evaluation: the one place of their defaults.

    See :func:`grasplog.analytics.postgrasp.evaluation.evaluate_states`.
    """

    tasks: tuple[str, ...] = TASKS
    n_sensing: int = 2000
    n_trials: int = 1000
    n_validation: int = 500
    threshold: float = THRESHOLD
    seed: int = 0
    eps_half_width: dict = field(default_factory=lambda: dict(DEFAULT_EPS))
    grid_shape: tuple[int, ...] = (16, 16, 24)
    bins: int = 10
    labels: str = "truth"
    max_gp_samples: int = 1000

    def __post_init__(self) -> None:
        check_at_least("n_trials", self.n_trials, 1)
        check_at_least("n_validation", self.n_validation, 1)
        check_at_least("n_sensing", self.n_sensing, MIN_SAMPLES)
        check_at_least("max_gp_samples", self.max_gp_samples, MIN_GP_SAMPLES)
        check_probability("threshold", self.threshold)
        if not self.tasks:
            raise ConfigError("tasks", f"names no task; choose from {', '.join(TASKS)}")
        for task in self.tasks:
            task_eps(self.eps_half_width, task)  # an unknown task: check_task's error

    @classmethod
    def sized(cls, quick: bool = False, **settings) -> EvalConfig:
        """The config of ``settings``; sizes given as None take :data:`QUICK`'s (``quick``)
        or the defaults."""
        for name, size in QUICK.items():
            if settings.get(name) is None:
                settings.pop(name, None)
                if quick:
                    settings[name] = size
        return cls(**settings)


def check_at_least(option: str, value: int, least: int) -> None:
    """``ConfigError(option, "must be at least ...")`` below ``least``."""
    if value < least:
        raise ConfigError(option, f"must be at least {least} (got {value})")


def check_probability(option: str, value: float) -> float:
    """A threshold in [0, 1]; ``ConfigError(option, ...)`` otherwise."""
    if not 0.0 <= value <= 1.0:
        raise ConfigError(option, f"must be a probability in [0, 1] (got {value})")
    return float(value)


def check_eps(eps_half_width: Sequence[float]):
    """Three non-negative half widths (axial m, lateral m, tilt rad) as an array."""
    import numpy as np

    eps = np.asarray(eps_half_width, dtype=float).reshape(-1)
    if eps.shape != (3,) or not np.all(np.isfinite(eps)) or np.any(eps < 0):
        raise ConfigError(
            "eps_half_width",
            "takes three non-negative half widths (axial m, lateral m, tilt rad), "
            f"e.g. 0.02,0.02,0.35 (got {tuple(eps_half_width)})",
        )
    return eps


def task_eps(eps_half_width, task: str) -> tuple[float, float, float]:
    """The half widths for ``task`` from a per-task mapping or one triple for all tasks."""
    if isinstance(eps_half_width, dict):
        value = eps_half_width.get(task, DEFAULT_EPS.get(task))
    else:
        value = eps_half_width
    if value is None:
        check_task(task, "tasks")  # every task of the simulator has its DEFAULT_EPS
        raise ConfigError("eps_half_width", f"gives no half widths for {task!r}")
    return tuple(float(v) for v in check_eps(value))


def session_directories(session_dirs: Path | Sequence[Path]) -> list[Path]:
    """The sessions of an evaluation as a list; a clear error for one that is no directory."""
    dirs = [Path(session_dirs)] if isinstance(session_dirs, (str, Path)) else list(session_dirs)
    for d in dirs:
        if not Path(d).is_dir():
            raise DataError(f"{d}: no such session directory")
    return [Path(d) for d in dirs]


def config_dict(cfg: EvalConfig) -> dict:
    """The ``config`` of postgrasp.json and models.pkl: JSON types, eps per task."""
    d = asdict(cfg)
    d["tasks"] = list(cfg.tasks)
    d["eps_half_width"] = {t: list(task_eps(cfg.eps_half_width, t)) for t in cfg.tasks}
    d["grid_shape"] = [int(v) for v in cfg.grid_shape]
    return d
