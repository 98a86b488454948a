"""Validation of the decision rules on held-out grasps (post-grasp paper, Sec. III, Fig. 4).

Every validation grasp is decided by both rules of :data:`~grasplog.analytics.postgrasp.decision.RULES`
(Eq. 3 of the post-grasp paper, and the most-likely-pose baseline), executed on its true
state, recorded, and each rule is scored with its own predicted probabilities.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from grasplog.analytics.postgrasp.calibration import (
    calibration_table,
    rejection_curve,
)
from grasplog.analytics.postgrasp.config import EvalConfig
from grasplog.analytics.postgrasp.decision import RULES, decide, success_probabilities
from grasplog.analytics.postgrasp.grid import StateGrid
from grasplog.analytics.postgrasp.requirement import TaskRequirement
from grasplog.analytics.postgrasp.results import RuleResult
from grasplog.analytics.postgrasp.states import GraspStates
from grasplog.analytics.postgrasp.trials import TrialRunner, trial_directory, trial_spec
from grasplog.schemas.ground.progress import Progress

REJECT_FRACTIONS = (0.0, 0.25, 0.5)
"""Fractions of the lowest-predicted validation grasps rejected (Fig. 4 right)."""


def score_rule(rule, predicted, belief_p, actions, outcomes, threshold, bins) -> RuleResult:
    return RuleResult(
        rule=rule,
        predicted=predicted,
        belief_probability=belief_p,
        actions=actions,
        outcomes=outcomes,
        aborted=predicted < threshold,
        calibration=calibration_table(predicted, outcomes, bins),
        rejection=rejection_curve(predicted, outcomes, REJECT_FRACTIONS),
    )


def validate_task(
    task: str,
    posteriors: np.ndarray,
    requirement: TaskRequirement,
    grid: StateGrid,
    validation: GraspStates,
    seed: int,
    threshold: float = EvalConfig.threshold,
    bins: int = EvalConfig.bins,
    runner: TrialRunner | None = None,
    progress: Progress | None = None,
    directory: Path | None = None,
) -> tuple[RuleResult, RuleResult]:
    """Choose, execute and record actions for validation grasps (Eq. 3; Sec. III, Fig. 4).

    For grasp ``i`` the belief rule executes ``decide(posteriors[i])`` and the baseline
    ``most_likely_decision(posteriors[i])``, both on the true state and with the same
    trial seed; trials go to ``directory/<rule>/trial_<i>.mcap``, simulated by ``runner``
    (default: ``TrialRunner()``).

    Returns
    -------
    belief, most_likely : RuleResult
    """
    from grasplog.recorder.config import TASKS

    runner = TrialRunner() if runner is None else runner
    n = len(validation)
    seeds = np.random.default_rng([int(seed), TASKS.index(task), 2]).integers(0, 2**31 - 1, n)
    # Eq. 3 once per grasp, shared by both rules (the baseline reports its action's value)
    by_rule: dict[str, list] = {rule: [] for rule in RULES}
    for i in range(n):
        probs = success_probabilities(posteriors[i], requirement, grid)
        for rule in RULES:
            by_rule[rule].append(decide(posteriors[i], requirement, grid, threshold, probs, rule))
    out = []
    with trial_directory(directory, "grasplog-validation-") as where:
        for rule_name, decisions in by_rule.items():
            specs = [
                trial_spec(
                    i,
                    task,
                    rule_name,
                    validation.x[i],
                    d.p_best,
                    seeds[i],
                    validation.ids[i],
                    predicted=d.probability,
                    belief_probability=d.belief_probability,
                )
                for i, d in enumerate(decisions)
            ]
            records = runner.record_and_read(
                where / rule_name, specs, progress, f"{task} val {rule_name}"
            )
            out.append(
                score_rule(
                    rule_name,
                    np.array([d.probability for d in decisions]),
                    np.array([d.belief_probability for d in decisions]),
                    np.array([d.p_best for d in decisions]).reshape(-1, grid.d),
                    np.array([r.success for r in records], dtype=bool),
                    threshold,
                    bins,
                )
            )
    return out[0], out[1]
