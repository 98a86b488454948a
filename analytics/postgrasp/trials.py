"""The perturbed task trials and the fit of ``phi`` on them (post-grasp paper, Sec. II-B).

Each trial executes ``a_p`` with ``p = x + eps`` on a state drawn from the sensing
grasps, in MuJoCo (:mod:`grasplog.recorder.trials`), recorded as ``trial_*.mcap``; identical
trials already recorded are re-used (docs/postgrasp.md: the perturbation box).
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from grasplog.analytics.postgrasp.config import DEFAULT_EPS, task_eps
from grasplog.analytics.postgrasp.grid import StateGrid
from grasplog.analytics.postgrasp.requirement import TaskRequirement
from grasplog.analytics.postgrasp.states import GraspStates
from grasplog.schemas.ground.errors import ConfigError, DataError
from grasplog.schemas.ground.inhand import action_error, action_for_error
from grasplog.schemas.ground.progress import Progress, in_stage

PERTURBED = "perturbed"
"""The kind of the recorded Sec. II-B trials (beside the validation rules' kinds)."""


@dataclass
class TaskTrials:
    """Perturbed trials of one task: ``a_p`` with ``p = x + eps`` (post-grasp paper, Sec. II-B).

    Attributes
    ----------
    task : str
    states : array, shape (n, 3)
        True states ``x`` the physics acted on.
    labels : array, shape (n, 3)
        The labelled states ``p`` was perturbed from (``states`` for truth labels).
    actions : array, shape (n, 3)
        Executed action parameters ``p`` (axis angle in [0, pi)).
    errors : array, shape (n, 3)
        ``e = action_error(label, p)``: the error as the learner sees it (``phi``'s
        input); equals the physical error for truth labels.
    outcomes : array of bool, shape (n,)
    seeds : array of int, shape (n,)
    directory : Path or None
        Where the trial files are.
    """

    task: str
    states: np.ndarray
    labels: np.ndarray
    actions: np.ndarray
    errors: np.ndarray
    outcomes: np.ndarray
    seeds: np.ndarray
    directory: Path | None = None

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.outcomes))


def trial_spec(trial_id, task: str, kind: str, state, action, seed, grasp_id, **probabilities):
    """The :class:`~grasplog.schemas.recording.trials.TrialSpec` of one trial: ``action`` executed on
    the true ``state`` of grasp ``grasp_id = (session id, grasp id)``; ``probabilities``:
    ``predicted`` and ``belief_probability`` of a validation trial."""
    from grasplog.schemas.recording.trials import TrialSpec

    return TrialSpec(
        trial_id=int(trial_id),
        task=task,
        kind=kind,
        state=tuple(float(v) for v in state),
        action=tuple(float(v) for v in action),
        seed=int(seed),
        source_session=str(grasp_id[0]),
        source_grasp=int(grasp_id[1]),
        **{k: float(v) for k, v in probabilities.items()},
    )


@contextmanager
def trial_directory(directory: Path | None, prefix: str):
    """``directory`` itself, or a temporary one removed afterwards when it is None."""
    if directory is not None:
        yield Path(directory)
        return
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        yield Path(tmp)


@dataclass(frozen=True)
class TrialRunner:
    """How the task trials are simulated: the task physics and where they run.

    Attributes
    ----------
    params : recorder.tasks.TaskParams, optional
        The task scene (default: ``TaskParams()``).
    workers : int
        Processes for the simulation; 0 = one per core.
    backend : schemas.ground.pool.Backend, optional
        Where the trials run (default: a local pool of ``workers``; or Ray).
    """

    params: object = None
    workers: int = 0
    backend: object = None

    def record_and_read(self, directory: Path, specs, progress, stage: str) -> list:
        """Record the trials (re-using identical ones already there) and read them back;
        ``progress(done, total, stage)`` as they finish."""
        from grasplog.recorder.trials import record_trials
        from grasplog.schemas.recording.trials import read_trials
        from grasplog.schemas.recording.writer import remove_empty_partial

        record_trials(
            directory,
            specs,
            self.params,
            self.workers,
            in_stage(progress, stage),
            backend=self.backend,
        )
        remove_empty_partial(directory)
        wanted = {s.trial_id for s in specs}
        by_id = {r.spec.trial_id: r for r in read_trials(directory, wanted)}
        missing = [s.trial_id for s in specs if s.trial_id not in by_id]
        if missing:
            raise DataError(f"{directory}: trial files {missing[:5]} missing after recording")
        return [by_id[s.trial_id] for s in specs]


def run_task_trials(
    task: str,
    states: GraspStates | np.ndarray,
    seed: int,
    n_trials: int,
    eps_half_width: Sequence[float] | dict | None = None,
    runner: TrialRunner | None = None,
    progress: Progress | None = None,
    directory: Path | None = None,
) -> TaskTrials:
    """Run and record the paper's perturbed task trials (Sec. II-B).

    States are drawn from ``states`` with replacement; each trial executes ``a_p`` with
    ``p = label + eps``, ``eps ~ U([-h, h]^3)`` (``h = eps_half_width``), on the true
    state, and is recorded to ``directory/trial_<i>.mcap``.

    Parameters
    ----------
    task : {"place", "drop", "insert"}
    states : GraspStates or array (N, 3)
        Candidate states (an array means true states labelled by themselves).
    seed : int
        Seeds the state draw, the perturbations and the trial seeds: same seed, same trials.
    n_trials : int
    eps_half_width : sequence of 3 float or dict task -> 3 floats, optional
        Metres, metres, radians (default: the task's :data:`DEFAULT_EPS`).
    runner : TrialRunner, optional
        The task scene and where the trials run (default: ``TrialRunner()``).
    progress : callable, optional
        ``progress(done, n_trials, task)`` (:mod:`grasplog.schemas.ground.progress`).
    directory : Path, optional
        Where the trial files go (a temporary directory if not given).

    Returns
    -------
    TaskTrials
        Read back from the recorded files.
    """
    from grasplog.recorder.config import TASKS, check_task

    check_task(task)
    if n_trials < 1:
        raise ConfigError("n_trials", f"must be at least 1 (got {n_trials})")
    if not isinstance(states, GraspStates):
        x = np.asarray(states, dtype=float)
        if x.ndim != 2 or x.shape[1] != 3 or len(x) == 0:
            raise DataError(f"states must have shape (N, 3) with N >= 1, got {x.shape}")
        states = GraspStates(x, x.copy(), np.zeros((len(x), 0)), [("", -1)] * len(x))
    eps = np.array(task_eps(DEFAULT_EPS if eps_half_width is None else eps_half_width, task))
    rng = np.random.default_rng([int(seed), TASKS.index(task), 1])
    pick = rng.integers(0, len(states), n_trials)
    # eps is drawn in the believed marker's frame (axial, lateral, tilt); p = x + eps is
    # then uniform over a box of the state space turned with the marker's axis
    actions = action_for_error(states.label[pick], -rng.uniform(-1.0, 1.0, (n_trials, 3)) * eps)
    seeds = rng.integers(0, 2**31 - 1, n_trials)
    runner = TrialRunner() if runner is None else runner
    specs = [
        trial_spec(i, task, PERTURBED, states.x[k], actions[i], seeds[i], states.ids[k])
        for i, k in enumerate(pick)
    ]
    with trial_directory(directory, "grasplog-trials-") as where:
        records = runner.record_and_read(where, specs, progress, task)
    outcomes = np.array([r.success for r in records], dtype=bool)
    labels = states.label[pick]
    return TaskTrials(
        task,
        states.x[pick],
        labels,
        actions,
        action_error(labels, actions),
        outcomes,
        seeds,
        None if directory is None else Path(directory),
    )


def fit_requirement(trials: TaskTrials, grid: StateGrid, seed: int = 0) -> TaskRequirement:
    """Fit ``phi(e)`` on the trials (Sec. II-B); a clear error if one class only."""
    n, k = len(trials.outcomes), int(np.sum(trials.outcomes))
    if k in (0, n):
        how = "succeeded" if k == n else "failed"
        raise ConfigError(
            "eps_half_width",
            f"leaves phi one outcome: all {n} trials of {trials.task} {how}; widen it, or "
            "run more trials, so that phi sees both outcomes",
        )
    return TaskRequirement(grid, seed=seed, error_model="planar").fit(
        trials.errors, trials.outcomes
    )
