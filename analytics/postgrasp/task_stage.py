"""The post-grasp stage of a live attempt (``grasplog run --task``) and its expected time.

Post-grasp paper, Sec. II-C: after a grasp that passed every abort point and holds one
marker, Eq. 3 gives every action ``a_p`` a success probability from the belief ``P(x|z)``
(Eq. 2); the best action is executed on the marker's true state, or the task is aborted.
The expected time to a finished task, ``tau_task = (tau_g + a D + (1 - a) R) / (a s)``
with ``tau_g`` from the abort paper (Prop. 1), is derived in docs/postgrasp.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from grasplog.analytics.postgrasp.config import check_probability
from grasplog.schemas.ground.errors import ConfigError, DataError
from grasplog.schemas.ground.stats import percentile_interval

TASK_SEED_TAG = 0x7A5C  # mixes the run seed and the attempt into a trial's release seed


@dataclass
class TaskStage:
    """The post-grasp models of one task, with the threshold below which it is aborted."""

    task: str
    threshold: float
    models: dict  # analytics.postgrasp.files.load_models(...)
    directory: Path  # the post-grasp run (models.pkl, postgrasp.json)
    sha256: str  # of models.pkl
    params: object  # recorder.tasks.TaskParams

    def describe(self) -> dict:
        """What session.json records of the stage (``--resume`` must match it)."""
        return {
            "task": self.task,
            "threshold": self.threshold,
            "postgrasp": str(self.directory),
            "models_sha256": self.sha256,
        }

    def decide(self, z: np.ndarray):
        """Eq. 3 for the end-of-grasp encoders ``z``: a ``GraspDecision`` of this task."""
        from grasplog.analytics.postgrasp.decision import decide_grasp

        return decide_grasp(self.models, z, self.threshold, tasks=(self.task,))[self.task]

    def act(self, trace, attempt: int, seed: int, session_id: str):
        """Decide for the attempt ``trace`` (one marker held) and execute the action on the
        marker's true in-hand state (no I/O).

        Returns ``(LiveTaskDecision, trial)``: ``trial`` is ``(TrialSpec, TrialResult)`` for
        :meth:`write`, or None when the task was aborted.
        """
        from grasplog.analytics.postgrasp.decision import BELIEF
        from grasplog.analytics.postgrasp.states import inhand_state
        from grasplog.analytics.postgrasp.trials import trial_spec
        from grasplog.recorder.trials import execute
        from grasplog.schemas.recording.decisions import LiveTaskDecision

        d = self.decide(trace.position[-1])
        action = tuple(float(v) for v in d.p_best)
        trial_seed = int(
            np.random.default_rng([seed, TASK_SEED_TAG, attempt]).integers(0, 2**31 - 1)
        )
        if d.abort:
            decision = LiveTaskDecision(
                self.task, action, d.probability, self.threshold, False, False, trial_seed, 0.0
            )
            return decision, None
        spec = trial_spec(
            attempt,
            self.task,
            BELIEF,
            inhand_state(trace.held[0]),
            action,
            trial_seed,
            (session_id, attempt),
            predicted=d.probability,
            belief_probability=d.probability,
        )
        result = execute(spec, self.params)
        duration = float(result.trajectory[-1, 0]) if len(result.trajectory) else 0.0
        decision = LiveTaskDecision(
            self.task,
            action,
            d.probability,
            self.threshold,
            True,
            bool(result.success),
            trial_seed,
            duration,
        )
        return decision, (spec, result)

    def write(self, trial, directory: Path, versions: dict) -> Path:
        """Write an executed trial of :meth:`act` as ``directory/trial_<attempt>.mcap``."""
        from grasplog.recorder.trials import write_trial

        spec, result = trial
        return write_trial(spec, result, Path(directory), self.params, versions)


def load_task_stage(directory: Path, task: str, threshold: float) -> TaskStage:
    """The models of a ``grasplog postgrasp run`` directory for ``task``; clear errors
    (also for a sensing model that reads another number of encoders than the hand has)."""
    import hashlib

    from grasplog.analytics.postgrasp.files import MODELS_FILE, load_models
    from grasplog.recorder.config import check_task
    from grasplog.recorder.scene import SIGNATURE_JOINTS
    from grasplog.recorder.tasks import TaskParams

    check_task(task)
    check_probability("task_threshold", threshold)
    directory = Path(directory)
    models = load_models(directory)
    if task not in models["requirements"]:
        raise DataError(
            f"{directory} has post-grasp models for {', '.join(models['requirements'])}, not "
            f"for {task}; run 'grasplog postgrasp run SESSION --tasks {task}'"
        )
    m = models["sensing"].n_sensors
    if m != len(SIGNATURE_JOINTS):
        raise DataError(
            f"{directory}: its sensing model reads {m} sensors, the hand has "
            f"{len(SIGNATURE_JOINTS)} encoders"
        )
    sha = hashlib.sha256((directory / MODELS_FILE).read_bytes()).hexdigest()
    return TaskStage(task, float(threshold), models, directory, sha, TaskParams())


def expected_task_time(tau_g, accept, success, D: float, R: float):
    """``tau_task = (tau_g + a D + (1 - a) R) / (a s)`` (docs/postgrasp.md); units of T.

    Vectorised; ``inf`` where ``a s = 0``.
    """
    tau_g, a, s = (np.asarray(v, dtype=float) for v in (tau_g, accept, success))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = (tau_g + a * D + (1.0 - a) * R) / (a * s)
    out = np.where(a * s > 0, out, np.inf)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class TaskPrediction:
    """Predicted time to a finished task and the parts it is made of (units of T)."""

    tau: float
    tau_ci: tuple[float, float]
    accept: float  # a: share of successful grasps whose task is executed
    success: float  # s: success rate of executed tasks
    n_validation: int


def predicted_task_tau(
    stage: TaskStage,
    tau_g: float,
    tau_g_boot: np.ndarray,
    T: float,
    R: float,
    seed: int = 0,
) -> TaskPrediction | None:
    """:func:`expected_task_time` with ``a`` and ``s`` from the validation grasps at the
    stage's threshold and ``tau_g`` from the replay's held-out grasps; a 95% CI from
    resampling both sets of grasps (``tau_g_boot``: the replay's bootstrap of ``tau_g``)."""
    from grasplog.analytics.postgrasp.files import read_validation

    # the belief rule's predicted probabilities and outcomes on the validation grasps
    got = read_validation(stage.directory, stage.task)
    if got is None or not len(got[0]):
        return None
    predicted, outcomes = got
    keep = predicted >= stage.threshold
    D = stage.params.motion_time(stage.task) / T

    def parts(k, o):
        a = k.mean(axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (o & k).sum(axis=-1) / k.sum(axis=-1)
        return a, np.nan_to_num(s)

    a, s = parts(keep, outcomes)
    tau = expected_task_time(tau_g, a, s, D, R)
    lo = hi = float("nan")
    B = len(tau_g_boot)
    if B:
        rng = np.random.default_rng([seed, 0xB8])
        idx = rng.integers(0, len(keep), size=(B, len(keep)))
        boot = expected_task_time(tau_g_boot, *parts(keep[idx], outcomes[idx]), D, R)
        lo, hi = percentile_interval(boot)
    return TaskPrediction(float(tau), (lo, hi), float(a), float(s), len(keep))


def stage_for_run(task: str, threshold: float, directory: Path | None, policy) -> TaskStage:
    """The task stage of a live run: its models from ``directory``, or from the
    ``postgrasp`` folder beside the replay run of ``policy`` (a :class:`grasplog.replay.artifacts.Policy`).

    Raises
    ------
    ConfigError
        No ``directory`` and no replay run to find the models beside.
    """
    from grasplog.analytics.postgrasp.files import POSTGRASP_DIR

    if directory is None:
        if policy is None:
            raise ConfigError(
                "postgrasp",
                "DIR (post-grasp models) is needed with a task when the policy is never",
            )
        directory = policy.path.parent.parent / POSTGRASP_DIR.name
    return load_task_stage(directory, task, threshold)


@dataclass(frozen=True)
class TaskRunReport:
    """A live run with a task, measured, and predicted where its policy allows."""

    attempts: int
    aborted_grasps: int  # rule (1) stopped the grasp
    succeeded_grasps: int  # one marker held: the task stage decided
    executed: int  # tasks executed (the others aborted below the threshold)
    tau: float  # measured tau/T and its 95% CI
    tau_ci: tuple[float, float]
    won: int  # executed tasks that succeeded, with the Wilson 95% CI of the rate
    won_ci: tuple[float, float]
    claimed: float  # mean Eq. 3 probability of the executed actions (NaN if none)
    tau_g: float | None  # Prop. 1 (abort paper) on the replay's held-out grasps
    prediction: TaskPrediction | None


def task_run_report(attempts, stage: TaskStage, policy, n: int, T: float, R: float,
                    bootstrap: int, seed: int) -> TaskRunReport:  # fmt: skip
    """Measured and predicted time to a finished task of a live run's ``attempts``.

    ``policy`` (the replay run, or None for never aborting) and ``n`` give the held-out
    grasps of the prediction; ``T`` the grasp duration, ``R`` the abort cost in units of T.
    """
    from grasplog.analytics.stats import wilson_interval
    from grasplog.replay.live import ABORT_COST, holdout_probabilities, measured_tau
    from grasplog.replay.protocol import evaluate_cutoffs, tau_bootstrap

    tasks = [a.task for a in attempts if a.task is not None]
    executed = [t for t in tasks if t.execute]
    tau, tau_ci = measured_tau(attempts, T, ABORT_COST, bootstrap, seed)
    won = sum(t.success for t in executed)
    won_ci = wilson_interval(won, len(executed)) if executed else (float("nan"),) * 2
    claimed = float(np.mean([t.probability for t in executed])) if executed else float("nan")
    got = holdout_probabilities(policy, n) if policy is not None else None
    tau_g = prediction = None
    if got is not None:
        cutoffs = policy.cutoffs[n]
        tau_g = evaluate_cutoffs(*got, cutoffs, R, bootstrap=0).tau
        boot = tau_bootstrap(*got, cutoffs, R, bootstrap, seed) if bootstrap else np.zeros(0)
        prediction = predicted_task_tau(stage, tau_g, boot, T, R, seed)
    return TaskRunReport(
        attempts=len(attempts),
        aborted_grasps=sum(a.aborted_at is not None for a in attempts),
        succeeded_grasps=len(tasks),
        executed=len(executed),
        tau=tau,
        tau_ci=tuple(tau_ci),
        won=won,
        won_ci=tuple(won_ci),
        claimed=claimed,
        tau_g=tau_g,
        prediction=prediction,
    )
