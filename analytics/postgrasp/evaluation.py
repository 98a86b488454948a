"""End-to-end validation of the post-grasp framework on recorded grasps (Sec. III, Fig. 4).

Paolini, Rodriguez, Srinivasa and Mason, "A Data-Driven Statistical Framework for
Post-Grasp Manipulation". This module wires the pure models of
:mod:`analytics.postgrasp.model` to recorded sessions (:mod:`schemas.recording.reader`) and to task
trials simulated in MuJoCo and recorded as MCAP (:mod:`recorder.trials`):

1. **States and sensors** (:func:`grasp_states`): for every grasp that holds exactly one
   marker, the state ``x = (x_palm, y_palm, theta)`` (:mod:`schemas.ground.inhand`) is the
   pose of that marker in the palm frame and ``z`` is the five hand encoders at the end
   of the grasp. The *label* of ``x`` the models learn from is the simulator's ground
   truth, or the vision system's estimate (``labels="vision"``, as the paper did); the
   task physics always acts on the true marker.
2. **Sensing model** (Sec. II-A, Eq. 2): a :class:`~analytics.postgrasp.model.SensingModel`
   fitted on a seeded *sensing* subset of those grasps.
3. **Task requirements** (Sec. II-B): per task, perturbed trials
   (:func:`run_task_trials`) execute ``a_p`` with ``p = x + eps`` on states drawn from the
   sensing subset; each trial is a MuJoCo run recorded as ``trial_*.mcap``; ``phi`` is
   fitted on the recorded errors and outcomes.
4. **Validation** (Sec. II-C, Eq. 3; Sec. III, Fig. 4): for every held-out *validation*
   grasp, the posterior from its ``z`` gives the action chosen from the full belief
   (:func:`~analytics.postgrasp.model.decide`) and the action of the most-likely-pose baseline
   (:func:`~analytics.postgrasp.model.most_likely_decision`); each is executed (and recorded)
   on the grasp's *true* state with the same trial seed. Each rule is scored with its
   own predicted probabilities: calibration table, ECE and success under rejection.

Output directory layout (default ``SESSION/derived/postgrasp``)::

    trials/<task>/perturbed/trial_*.mcap          Sec. II-B trials
    trials/<task>/validation/<rule>/trial_*.mcap  validation trials per rule
    models.pkl            grid, sensing model, requirements (grasplog postgrasp decide)
    postgrasp.json        the numbers of the report
    postgrasp_grids.npz   prior, an example posterior, phi slices (plots, Rerun)

Running again with the same settings re-uses every recorded trial (an interrupted run
resumes); different settings into the same directory are refused.

Choices (documented)
--------------------
* Perturbation ``eps`` is uniform over the box ``[-h, h]`` of the action-error
  components (axial, lateral, tilt: the box turns with the marker's axis, so ``p - x``
  is uniform over a box of the state space aligned with the marker), with half widths
  per task (:data:`DEFAULT_EPS`): placing and dropping (0.02 m, 0.02 m, 0.35 rad),
  insertion (0.02 m, 0.005 m, 0.07 rad). Each box is wider than the task's
  tolerance (placing: about 8 deg of tilt; dropping: about 12 mm sideways and 15 deg;
  insertion: about 3 mm and 3 deg) so that every task sees both outcomes, yet narrow
  enough that many trials land where ``phi`` changes. The paper samples eps uniformly
  over the state space; a box around the true state is the same up to its extent.
  Outside the box ``phi`` has no data and reverts to "fails" (zero-mean GP).
* ``phi`` is a function of the error of the true marker seen from the believed one
  (:func:`schemas.ground.inhand.action_error`): that is what the physics responds to.
* The validation subset gets at most half of the single-marker grasps
  (``min(n_validation, N // 2)``); the sensing subset gets up to ``n_sensing`` of the rest.
* The state grid spans the 1st-99th percentile of the sensing states' palm positions
  plus 10% of that range each side (a few grasps carry the marker far off the palm
  centre; they are left out of the sensing fit, and counted); the axis angle is periodic
  on ``[0, pi)``. Default 16 x 16 x 24 cells (about 4 mm and 7.5 deg).
* Executed actions are grid states; every validation grasp is executed by both rules
  (also when the rule would abort) so that each calibration bin has outcomes; the
  success rate among the not-aborted grasps at ``threshold`` is reported too.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analytics.postgrasp.files import RESULT_FILE, _config_dict
from analytics.postgrasp.model import (
    MIN_SAMPLES,
    CalibrationTable,
    RejectionCurve,
    SensingModel,
    StateGrid,
    TaskRequirement,
    calibration_table,
    decide,
    most_likely_decision,
    rejection_curve,
    success_probabilities,
)
from schemas.ground.errors import DataError
from schemas.ground.inhand import action_error, action_for_error, wrap_axis

DEFAULT_EPS = {
    "place": (0.02, 0.02, 0.35),
    "drop": (0.02, 0.02, 0.35),
    "insert": (0.02, 0.005, 0.07),
}
"""Half widths of the uniform perturbation per task: axial m, lateral m, tilt rad."""


def task_eps(eps_half_width, task: str) -> tuple[float, float, float]:
    """The half widths for ``task`` from a per-task mapping or one triple for all tasks."""
    if isinstance(eps_half_width, dict):
        value = eps_half_width.get(task, DEFAULT_EPS.get(task))
    else:
        value = eps_half_width
    return tuple(float(v) for v in _check_eps(value))


DEFAULT_GRID_SHAPE = (16, 16, 24)
REJECT_FRACTIONS = (0.0, 0.25, 0.5)
MIN_SINGLE_GRASPS = 2 * MIN_SAMPLES
RULES = ("belief", "most-likely")
LABELS = ("truth", "vision")

Progress = Callable[[str, int, int], None]
"""``progress(stage, done, total)``: called as trials and validation grasps finish."""

__all__ = [
    "DEFAULT_EPS",
    "EvalConfig",
    "GraspStates",
    "evaluate",
    "evaluate_states",
    "grasp_states",
    "run_task_trials",
    "wrap_axis",
]


def _tick(progress: Progress | None, stage: str, done: int, total: int) -> None:
    if progress is not None:
        progress(stage, done, total)


# ------------------------------------------------------------------ states and sensors


@dataclass
class GraspStates:
    """Single-marker grasps as states, labels and sensor readings (Sec. II-A).

    Attributes
    ----------
    x : array, shape (N, 3)
        True ``(x_palm, y_palm, theta)`` of the one held marker (simulator; palm frame;
        metres, metres, radians in ``[0, pi)``): what the task physics acts on.
    label : array, shape (N, 3)
        The state the models learn from: ``x`` itself, or the vision estimate.
    z : array, shape (N, m)
        End-of-grasp encoders.
    ids : list of (session_id, grasp_id)
    labels : {"truth", "vision"}
    notes : dict
        Counts of grasps left out while selecting (vision labels).
    """

    x: np.ndarray
    label: np.ndarray
    z: np.ndarray
    ids: list
    labels: str = "truth"
    notes: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.x)

    def subset(self, idx: np.ndarray) -> GraspStates:
        return GraspStates(
            self.x[idx], self.label[idx], self.z[idx], [self.ids[i] for i in idx], self.labels
        )


def inhand_state(held) -> np.ndarray:
    """The state ``x = (x_palm, y_palm, theta)`` of one held marker (a recorded
    ``HeldPose`` or the simulator's ``HeldMarker``): its centre in the palm plane and the
    direction of its axis there (:mod:`schemas.ground.inhand`)."""
    return np.array([held.position[0], held.position[1], held.axis_angle], dtype=float)


def _vision_poses(session_dirs: Sequence[Path]) -> dict[tuple[str, int], tuple[int, list]]:
    """(session_id, grasp_id) -> (vision count, [(x, y, axis angle), ...])."""
    from analytics.vision.files import load_vision_labels

    out = {}
    for d in session_dirs:
        # checks presence, the pose columns and that the table belongs to this recording
        frame = load_vision_labels(d, poses=True)
        for row in frame.iter_rows(named=True):
            poses = list(
                zip(row["marker_x"], row["marker_y"], row["marker_axis_angle"], strict=True)
            )
            out[(row["session_id"], int(row["grasp_id"]))] = (int(row["count"]), poses)
    return out


def grasp_states(
    session_data, labels: str = "truth", session_dirs: Sequence[Path] = ()
) -> GraspStates:
    """States ``x``, their labels and end-of-grasp encoders ``z`` of single-marker grasps.

    Parameters
    ----------
    session_data : schemas.recording.reader.SessionData
    labels : {"truth", "vision"}
        Label ``x`` with the simulator's pose, or with the vision system's estimate
        (``derived/vision/grasps.parquet`` of each session, from ``grasplog vision``).
        With vision labels a grasp is used when the vision system counts one marker
        *and* the hand truly holds one (the physics needs a real single marker); the
        grasps where the two disagree are counted in ``notes``.
    session_dirs : sequence of Path
        The sessions' directories (needed for vision labels).

    Raises
    ------
    DataError
        No grasp holds exactly one marker; vision labels missing.
    """
    if labels not in LABELS:
        raise DataError(f"--labels must be one of {', '.join(LABELS)} (got {labels!r})")
    rows = [r for r in session_data.records if r.n_markers == 1 and len(r.held) == 1]
    notes: dict = {}
    vision = None
    if labels == "vision":
        vision = _vision_poses(session_dirs)
        ids_all = {
            (str(r.metadata["session_id"]), int(r.grasp_id)): r for r in session_data.records
        }
        said_one = {k for k, (c, poses) in vision.items() if c == 1 and len(poses) == 1}
        notes["vision_one_but_not_truly_one"] = sum(
            1 for k in said_one if k in ids_all and ids_all[k].n_markers != 1
        )
        before = len(rows)
        rows = [r for r in rows if (str(r.metadata["session_id"]), int(r.grasp_id)) in said_one]
        notes["truly_one_but_vision_not_one"] = before - len(rows)
    if not rows:
        raise DataError("no single-marker grasps: record more grasps")
    x = np.array([inhand_state(r.held[0]) for r in rows], dtype=float)
    ids = [(str(r.metadata["session_id"]), int(r.grasp_id)) for r in rows]
    if vision is None:
        label = x.copy()
    else:
        label = np.array([vision[i][1][0] for i in ids], dtype=float)
        label[:, 2] %= np.pi
    z = np.array([np.asarray(r.encoder_position, dtype=float)[-1] for r in rows])
    return GraspStates(x, label, z, ids, labels, notes)


def state_grid(
    x: np.ndarray,
    shape: Sequence[int] = DEFAULT_GRID_SHAPE,
    margin: float = 0.1,
    coverage: tuple[float, float] = (1.0, 99.0),
) -> StateGrid:
    """State grid over the palm positions of ``x``: the ``coverage`` percentiles plus
    ``margin`` of that range each side; the axis angle periodic on ``[0, pi)``."""
    x = np.asarray(x, dtype=float)
    lo, hi = np.percentile(x[:, :2], coverage, axis=0)
    pad = np.maximum(margin * (hi - lo), 1e-3)
    return StateGrid(
        (lo[0] - pad[0], lo[1] - pad[1], 0.0),
        (hi[0] + pad[0], hi[1] + pad[1], np.pi),
        tuple(shape),
        (False, False, True),
    )


def inside_grid(x: np.ndarray, grid: StateGrid) -> np.ndarray:
    """Which states lie inside the grid's bounds (the periodic angle always does)."""
    lo, hi = np.asarray(grid.lower), np.asarray(grid.upper)
    return np.all((x[:, :2] >= lo[:2]) & (x[:, :2] <= hi[:2]), axis=1)


# ------------------------------------------------------------ task trials (Sec. II-B)


@dataclass
class TaskTrials:
    """Perturbed trials of one task: ``a_p`` with ``p = x + eps`` (Sec. II-B).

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


def _check_eps(eps_half_width: Sequence[float]) -> np.ndarray:
    eps = np.asarray(eps_half_width, dtype=float).reshape(-1)
    if eps.shape != (3,) or not np.all(np.isfinite(eps)) or np.any(eps < 0):
        raise DataError(
            "--eps: give three non-negative half widths (axial m, lateral m, tilt rad), "
            f"e.g. 0.02,0.02,0.35 (got {tuple(eps_half_width)})"
        )
    return eps


@contextmanager
def _trial_dir(directory: Path | None, prefix: str):
    """``directory`` itself, or a temporary one removed afterwards when it is None."""
    if directory is not None:
        yield Path(directory)
        return
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        yield Path(tmp)


def _record(
    directory: Path, specs, params, workers: int, progress, stage: str, backend=None
) -> list:
    """Record the trials (re-using identical ones already there) and read them back."""
    from recorder.trials import record_trials
    from schemas.recording.trials import read_trials

    record_trials(
        directory,
        specs,
        params,
        workers,
        None if progress is None else (lambda d, n: progress(stage, d, n)),
        backend=backend,
    )
    from schemas.recording.writer import remove_empty_partial

    remove_empty_partial(directory)
    by_id = {r.spec.trial_id: r for r in read_trials(directory, {s.trial_id for s in specs})}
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
    params=None,
    progress: Progress | None = None,
    directory: Path | None = None,
    workers: int = 0,
    backend=None,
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
    params : recorder.tasks.TaskParams, optional
    progress : callable, optional
        ``progress(task, done, n_trials)``.
    directory : Path, optional
        Where the trial files go (a temporary directory if not given).
    workers : int
        Processes for the simulation; 0 = one per core.
    backend : recorder.pool.Backend, optional
        Where the trials run (default: a local pool of ``workers``; Ray: ``--backend ray``).

    Returns
    -------
    TaskTrials
        Read back from the recorded files.
    """
    from recorder.tasks import TASKS, TaskParams
    from schemas.recording.trials import TrialSpec

    if task not in TASKS:
        raise DataError(f"unknown task {task!r}: choose from {', '.join(TASKS)}")
    if n_trials < 1:
        raise DataError(f"--trials must be at least 1 (got {n_trials})")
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
    params = TaskParams() if params is None else params
    specs = [
        TrialSpec(
            trial_id=i,
            task=task,
            kind="perturbed",
            state=tuple(float(v) for v in states.x[k]),
            action=tuple(float(v) for v in actions[i]),
            seed=int(seeds[i]),
            source_session=str(states.ids[k][0]),
            source_grasp=int(states.ids[k][1]),
        )
        for i, k in enumerate(pick)
    ]
    with _trial_dir(directory, "grasplog-trials-") as where:
        records = _record(where, specs, params, workers, progress, task, backend)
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
        raise DataError(
            f"all {n} trials of {trials.task} {how}; widen --eps or run more --trials so "
            "that phi sees both outcomes"
        )
    return TaskRequirement(grid, seed=seed, error_model="planar").fit(
        trials.errors, trials.outcomes
    )


# ------------------------------------------------------- validation (Sec. III, Fig. 4)


@dataclass
class RuleResult:
    """Validation of one decision rule on one task (Sec. III, Fig. 4).

    Attributes
    ----------
    rule : {"belief", "most-likely"}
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


def _score(rule, predicted, belief_p, actions, outcomes, threshold, bins) -> RuleResult:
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
    threshold: float = 0.5,
    bins: int = 10,
    params=None,
    progress: Progress | None = None,
    directory: Path | None = None,
    workers: int = 0,
    backend=None,
) -> tuple[RuleResult, RuleResult]:
    """Choose, execute and record actions for validation grasps (Eq. 3; Sec. III, Fig. 4).

    For grasp ``i`` the belief rule executes ``decide(posteriors[i])`` and the baseline
    ``most_likely_decision(posteriors[i])``, both on the true state and with the same
    trial seed; trials go to ``directory/<rule>/trial_<i>.mcap``.

    Returns
    -------
    belief, most_likely : RuleResult
    """
    from recorder.tasks import TASKS, TaskParams
    from schemas.recording.trials import TrialSpec

    params = TaskParams() if params is None else params
    n = len(validation)
    seeds = np.random.default_rng([int(seed), TASKS.index(task), 2]).integers(0, 2**31 - 1, n)
    # Eq. 3 once per grasp, shared by both rules (the baseline reports its action's value)
    by_rule: dict[str, list] = {"belief": [], "most-likely": []}
    for i in range(n):
        probs = success_probabilities(posteriors[i], requirement, grid)
        by_rule["belief"].append(decide(posteriors[i], requirement, grid, threshold, probs))
        by_rule["most-likely"].append(
            most_likely_decision(posteriors[i], requirement, grid, threshold, probs)
        )
    out = []
    with _trial_dir(directory, "grasplog-validation-") as where:
        for rule_name, decisions in by_rule.items():
            specs = [
                TrialSpec(
                    trial_id=i,
                    task=task,
                    kind=rule_name,
                    state=tuple(float(v) for v in validation.x[i]),
                    action=tuple(float(v) for v in d.p_best),
                    seed=int(seeds[i]),
                    source_session=str(validation.ids[i][0]),
                    source_grasp=int(validation.ids[i][1]),
                    predicted=float(d.probability),
                    belief_probability=float(d.belief_probability),
                )
                for i, d in enumerate(decisions)
            ]
            records = _record(
                where / rule_name,
                specs,
                params,
                workers,
                progress,
                f"{task} val {rule_name}",
                backend,
            )
            out.append(
                _score(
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


# -------------------------------------------------------------------- whole evaluation


@dataclass
class EvalConfig:
    """Sizes and seeds of an evaluation (see :func:`evaluate_states`)."""

    tasks: tuple[str, ...] = ("place", "drop", "insert")
    n_sensing: int = 2000
    n_trials: int = 1000
    n_validation: int = 500
    threshold: float = 0.5
    seed: int = 0
    eps_half_width: dict = field(default_factory=lambda: dict(DEFAULT_EPS))
    grid_shape: tuple[int, ...] = DEFAULT_GRID_SHAPE
    bins: int = 10
    labels: str = "truth"
    max_gp_samples: int = 1000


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


def split_indices(ids: Sequence, n_sensing: int, n_validation: int, seed: int):
    """Seeded disjoint sensing / validation indices (validation gets at most ``n // 2``).

    Each grasp's place in the order comes from a hash of the seed and its id, not from
    its position in the list: two runs over overlapping sets of grasps (truth labels and
    vision labels leave out different grasps) validate on the same grasps wherever both
    have them, so their results can be compared grasp for grasp.
    """
    n = len(ids)
    if n < MIN_SINGLE_GRASPS:
        raise DataError(
            f"{n} single-marker grasps are too few to fit the sensing model and validate "
            f"it; record grasps until at least {MIN_SINGLE_GRASPS} hold exactly one marker"
        )
    if n_sensing < MIN_SAMPLES or n_validation < 1:
        raise DataError(
            f"--sensing must be at least {MIN_SAMPLES} and --validation at least 1 "
            f"(got {n_sensing}, {n_validation})"
        )
    perm = np.argsort([_split_key(seed, i) for i in ids], kind="stable")
    n_val = min(n_validation, n // 2)
    n_sen = min(n_sensing, n - n_val)
    return np.sort(perm[n_val : n_val + n_sen]), np.sort(perm[:n_val])


def _split_key(seed: int, grasp_id) -> int:
    """A seeded pseudo-random rank for one grasp id (stable across runs and platforms)."""
    import hashlib

    text = (
        f"{int(seed)}:{grasp_id[0]}:{grasp_id[1]}"
        if isinstance(grasp_id, tuple)
        else (f"{int(seed)}:{grasp_id}")
    )
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "big")


def _check_out(out: Path | None, config: EvalConfig) -> None:
    """Refuse an output directory that holds another run's results."""
    if out is None:
        return
    path = Path(out) / RESULT_FILE
    if not path.is_file():
        return
    try:
        old = json.loads(path.read_text()).get("config", {})
    except (OSError, ValueError):
        return
    new = _config_dict(config)
    keys = ("n_sensing", "n_trials", "n_validation", "seed", "eps_half_width", "grid_shape",
            "labels", "max_gp_samples")  # fmt: skip
    changed = [k for k in keys if k in old and old[k] != new[k]]
    old_eps, new_eps = old.get("eps_half_width"), new["eps_half_width"]
    if "eps_half_width" in changed and isinstance(old_eps, dict) and isinstance(new_eps, dict):
        # trials are kept per task: only the tasks of this run must keep their eps
        if all(old_eps.get(t, new_eps[t]) == new_eps[t] for t in new_eps):
            changed.remove("eps_half_width")
    if changed:
        raise DataError(
            f"{out} holds a post-grasp run with other settings ({', '.join(changed)}); "
            "give another --out or delete that directory"
        )


def evaluate_states(
    states: GraspStates,
    config: EvalConfig | None = None,
    params=None,
    progress: Progress | None = None,
    out: Path | None = None,
    workers: int = 0,
    backend=None,
) -> PostgraspEvaluation:
    """Fit and validate the framework on single-marker grasps.

    Parameters
    ----------
    states : GraspStates
        From :func:`grasp_states`.
    config : EvalConfig, optional
        Default :class:`EvalConfig` (paper-sized).
    params : recorder.tasks.TaskParams, optional
    progress : callable, optional
    out : Path, optional
        Output directory; trial files go to ``out/trials`` (temporary if not given).
    workers : int
        Processes for the task simulations; 0 = one per core.
    backend : recorder.pool.Backend, optional
        Where the task trials run (default: a local pool of ``workers``).

    Returns
    -------
    PostgraspEvaluation

    Notes
    -----
    Sensing model: Sec. II-A, Eq. 2; requirements: Sec. II-B; decisions: Eq. 3;
    validation: Sec. III, Fig. 4.
    """
    from recorder.tasks import TASKS

    t0 = time.perf_counter()
    config = EvalConfig() if config is None else config
    bad = [t for t in config.tasks if t not in TASKS]
    if bad or not config.tasks:
        raise DataError(f"--tasks: unknown {bad or 'empty'}; choose from {', '.join(TASKS)}")
    x, z = np.asarray(states.x, dtype=float), np.asarray(states.z, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or z.ndim != 2 or len(z) != len(x):
        raise DataError(f"x must be (N, 3) and z (N, m) with the same N; got {x.shape}, {z.shape}")
    _check_out(out, config)
    sen, val = split_indices(states.ids, config.n_sensing, config.n_validation, config.seed)
    grid = state_grid(states.label[sen], config.grid_shape)
    keep = inside_grid(states.label[sen], grid)
    sensing_set = states.subset(sen[keep])
    validation = states.subset(val)
    timings = {}
    t = time.perf_counter()
    _tick(progress, "fit sensing model", 0, 1)
    sensing = SensingModel(grid, max_gp_samples=config.max_gp_samples, seed=config.seed).fit(
        sensing_set.label, sensing_set.z
    )
    _tick(progress, "fit sensing model", 1, 1)
    timings["fit_sensing_s"] = time.perf_counter() - t
    posteriors = sensing.posterior(validation.z)
    trials_dir = None if out is None else Path(out) / "trials"
    results = {}
    for task in config.tasks:
        t = time.perf_counter()
        trials = run_task_trials(
            task, sensing_set, config.seed, config.n_trials, config.eps_half_width, params,
            progress, None if trials_dir is None else trials_dir / task / "perturbed", workers,
            backend,
        )  # fmt: skip
        timings[f"{task}_trials_s"] = time.perf_counter() - t
        t = time.perf_counter()
        req = fit_requirement(trials, grid, config.seed)
        timings[f"{task}_fit_requirement_s"] = time.perf_counter() - t
        t = time.perf_counter()
        req.matrix(grid)
        timings[f"{task}_requirement_matrix_s"] = time.perf_counter() - t
        t = time.perf_counter()
        belief, ml = validate_task(
            task, posteriors, req, grid, validation, config.seed,
            threshold=config.threshold, bins=config.bins, params=params, progress=progress,
            directory=None if trials_dir is None else trials_dir / task / "validation",
            workers=workers, backend=backend,
        )  # fmt: skip
        timings[f"{task}_validation_s"] = time.perf_counter() - t
        results[task] = TaskEvaluation(
            task, trials, float(req.phi(np.zeros((1, 3)))[0]), belief, ml, req
        )
    return PostgraspEvaluation(
        config=config,
        grid=grid,
        n_single=len(x),
        sensing_ids=sensing_set.ids,
        validation_ids=validation.ids,
        tasks=results,
        sensing=sensing,
        validation=validation,
        posteriors=posteriors,
        sensing_states=sensing_set.label,
        n_outside_grid=int((~keep).sum()),
        notes=dict(states.notes),
        seconds=time.perf_counter() - t0,
        timings=timings,
    )


def evaluate(
    session_dirs: Path | Sequence[Path],
    config: EvalConfig | None = None,
    progress: Progress | None = None,
    out: Path | None = None,
    workers: int = 0,
    backend=None,
) -> PostgraspEvaluation:
    """Evaluate the post-grasp framework on recorded sessions (Sec. II, Sec. III / Fig. 4).

    Reads the sessions, keeps the single-marker grasps (:func:`grasp_states`) and runs
    :func:`evaluate_states`; see there and the module notes for the procedure.
    """
    from schemas.recording.reader import read_session

    t0 = time.perf_counter()
    config = EvalConfig() if config is None else config
    for task in config.tasks:
        task_eps(config.eps_half_width, task)
    dirs = [Path(session_dirs)] if isinstance(session_dirs, (str, Path)) else list(session_dirs)
    data = read_session(dirs, progress=lambda d, n: _tick(progress, "read grasps", d, n))
    states = grasp_states(data, config.labels, dirs)
    result = evaluate_states(
        states, config, progress=progress, out=out, workers=workers, backend=backend
    )
    result.sessions = [str(d) for d in dirs]
    result.damaged = data.damaged
    result.seconds = time.perf_counter() - t0
    return result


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
    models: dict, z: np.ndarray, threshold: float = 0.5, tasks: Sequence[str] | None = None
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


def _f(v: float, spec: str = ".3f") -> str:
    return format(v, spec) if math.isfinite(v) else "-"


def _render_rule(r: RuleResult, threshold: float) -> list[str]:
    c, rc = r.calibration, r.rejection
    lines = [
        f"  {r.rule}: success {_f(r.success_rate)} executing all, "
        f"{_f(r.accepted_success_rate)} of {int((~r.aborted).sum())} not aborted at "
        f"{threshold}; ECE {_f(c.ece)}",
        "    bin          n   predicted  observed [95% CI]",
    ]
    for b in np.flatnonzero(c.count):
        lines.append(
            f"    {c.edges[b]:.1f}-{c.edges[b + 1]:.1f}  {int(c.count[b]):5d}   "
            f"{c.mean_predicted[b]:.3f}      {c.observed_rate[b]:.3f} "
            f"[{c.ci_low[b]:.2f}, {c.ci_high[b]:.2f}]"
        )
    lines.append(
        "    success rejecting "
        + ", ".join(
            f"{int(100 * f)}%: {_f(s)} (n={int(n)})"
            for f, s, n in zip(rc.fractions, rc.success_rate, rc.n_accepted, strict=True)
        )
    )
    return lines


def render_report(ev: PostgraspEvaluation) -> str:
    """Plain-text report: per task, both rules' calibration (Fig. 4 centre) and rejection
    curve (Fig. 4 right), each scored with its own predicted probabilities."""
    cfg = ev.config
    lines = [
        f"post-grasp evaluation: {ev.n_single} single-marker grasps, "
        f"{len(ev.sensing_ids)} sensing, {len(ev.validation_ids)} validation; "
        f"{cfg.n_trials} trials/task, grid {cfg.grid_shape}, "
        f"seed {cfg.seed}, {cfg.labels} labels, {ev.seconds:.1f} s",
        f"  grid {tuple(round(v, 4) for v in ev.grid.lower)} .. "
        f"{tuple(round(v, 4) for v in ev.grid.upper)}; {ev.n_outside_grid} sensing grasps "
        "outside the grid left out of the fit",
    ]
    if ev.notes:
        lines.append("  " + ", ".join(f"{k.replace('_', ' ')}: {v}" for k, v in ev.notes.items()))
    if ev.timings:
        lines.append(
            "  timings: " + ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in ev.timings.items())
        )
    for task, te in ev.tasks.items():
        lines.append(
            f"{task}: {len(te.trials.outcomes)} trials with eps +-"
            f"{task_eps(cfg.eps_half_width, task)} succeeded {te.trials.success_rate:.3f}, "
            f"phi(0) = {te.phi0:.3f}"
        )
        lines += _render_rule(te.belief, cfg.threshold)
        lines += _render_rule(te.most_likely, cfg.threshold)
        lines.append(
            "    most-likely action, Eq. 3 belief probability: mean "
            f"{_f(float(np.mean(te.most_likely.belief_probability)))} "
            f"(belief rule: {_f(float(np.mean(te.belief.predicted)))})"
        )
    return "\n".join(lines)
