"""The study's pruner: stop a trial whose first grasps already show a much worse motion.

Early abort one level up.  A trial reports after every chunk of grasps the running
estimate of its objective from its success rate so far -- T/f, the seconds of motion per
success without aborting (``--objective time``), or f itself (``success``).  The pruner
stops it when even the optimistic end of the 95% Wilson interval of its f gives a worse
value than the best trial finished so far measured on all its grasps: at 95% confidence
the motion succeeds less often per second than the best one did.

Why not Optuna's ``MedianPruner`` or ``PercentilePruner``: they compare point estimates,
and the point estimate of f after 50 grasps is f +- 0.13 (95%, at f = 0.3); a median rule
would stop half of all trials on binomial noise and teach TPE from values that noise
made bad.  ``WilcoxonPruner`` needs paired evaluations on the same instances, which
motions recorded on different seeds are not.  The rule here is a one-sided confidence
test against the best finished trial, so a trial is stopped only for a real gap.

It compares rates without abort; the final objective is the time with abort.  Aborting
saves a share of the failures' time (the paper's Table I: up to about 27%), so a motion
pruned here could in principle have been rescued by a much better abort: the pruner's
savings are measured against that risk in ``bench/bench_study.py``.
"""

from __future__ import annotations

import math

import optuna
from grasplog.analytics.stats import wilson_interval


def running_value(objective: str, T: float, successes: int, grasps: int) -> float:
    """The running estimate of a trial's objective: T/f (seconds per success without
    abort; inf before the first success) or f."""
    f = successes / grasps if grasps else 0.0
    if objective == "success":
        return f
    return T / f if f > 0 else math.inf


def optimistic_value(objective: str, T: float, successes: int, grasps: int) -> float:
    """:func:`running_value` at the upper end of the 95% Wilson interval of f."""
    _, f_hi = wilson_interval(successes, grasps)
    if objective == "success":
        return f_hi
    return T / f_hi if f_hi > 0 else math.inf


class SuccessRatePruner(optuna.pruners.BasePruner):
    """Prune a trial whose optimistic running value is worse than the best finished trial's
    final running value (module docstring), once ``startup_trials`` trials have finished.

    Reads the trial's user attributes ``objective``, ``T``, ``successes`` and
    ``grasps_done`` (set by the study before each report) and each finished trial's
    ``running_value``.
    """

    def __init__(self, startup_trials: int = 5) -> None:
        self.startup_trials = startup_trials

    def prune(self, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> bool:
        attrs = trial.user_attrs
        if "successes" not in attrs:
            return False
        finished = [
            t.user_attrs["running_value"]
            for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            if "running_value" in t.user_attrs
        ]
        if len(finished) < max(1, self.startup_trials):
            return False
        objective = attrs["objective"]
        mine = optimistic_value(objective, attrs["T"], attrs["successes"], attrs["grasps_done"])
        if objective == "success":
            return mine < max(finished)
        return mine > min(finished)
