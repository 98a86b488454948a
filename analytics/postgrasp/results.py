"""What a post-grasp evaluation holds (Paolini et al., Sec. III, Fig. 4): the validation of
each decision rule on each task, a task's trials and requirement, and the whole run. Plain
data, shared by the evaluation that fills it and the files that store it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from grasplog.analytics.postgrasp.calibration import CalibrationTable, RejectionCurve
from grasplog.analytics.postgrasp.config import EvalConfig
from grasplog.analytics.postgrasp.grid import StateGrid
from grasplog.analytics.postgrasp.requirement import TaskRequirement
from grasplog.analytics.postgrasp.sensing import SensingModel
from grasplog.analytics.postgrasp.states import GraspStates
from grasplog.analytics.postgrasp.trials import TaskTrials


@dataclass
class RuleResult:
    """Validation of one decision rule on one task (post-grasp paper, Sec. III, Fig. 4).

    Attributes
    ----------
    rule : str
        One of :data:`~grasplog.analytics.postgrasp.decision.RULES`.
    predicted : array, shape (n,)
        The success probability the rule claims for its action (Eq. 3 for ``belief``,
        ``phi(0)`` for ``most-likely``).
    belief_probability : array, shape (n,)
        Eq. 3 probability of the chosen action under the full belief.
    actions : array, shape (n, 3)
    outcomes, aborted : array of bool, shape (n,)
    calibration : CalibrationTable
    rejection : RejectionCurve
    """

    rule: str
    predicted: np.ndarray
    belief_probability: np.ndarray
    actions: np.ndarray
    outcomes: np.ndarray
    aborted: np.ndarray
    calibration: CalibrationTable
    rejection: RejectionCurve

    @property
    def success_rate(self) -> float:
        """Success rate executing every validation grasp (no rejection)."""
        return float(np.mean(self.outcomes))

    @property
    def accepted_success_rate(self) -> float:
        """Success rate of the grasps the rule does not abort at the threshold (NaN: none)."""
        keep = ~self.aborted
        return float(np.mean(self.outcomes[keep])) if keep.any() else math.nan


@dataclass
class TaskEvaluation:
    """Trials, requirement and validation of one task."""

    task: str
    trials: TaskTrials
    phi0: float
    belief: RuleResult
    most_likely: RuleResult
    requirement: TaskRequirement | None = None


@dataclass
class PostgraspEvaluation:
    """Result of :func:`evaluate` / :func:`evaluate_states`."""

    config: EvalConfig
    grid: StateGrid
    n_single: int
    sensing_ids: list
    validation_ids: list
    tasks: dict[str, TaskEvaluation]
    sensing: SensingModel | None = None
    validation: GraspStates | None = None
    posteriors: np.ndarray | None = None
    sensing_states: np.ndarray | None = None
    n_outside_grid: int = 0
    notes: dict = field(default_factory=dict)
    sessions: list[str] = field(default_factory=list)
    seconds: float = 0.0
    timings: dict = field(default_factory=dict)
    #: grasp files left out as damaged: (path, why)
    damaged: list = field(default_factory=list)
