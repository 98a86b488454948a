"""Live abort and retry in the simulator: the robot of Sec. IV, measured instead of predicted.

At each abort point t_i the replay's model M_i gives p_i from the signature so far and
rule (1) of the abort paper aborts when p_i < pi_i; the time of an attempt is charged as in
Prop. 1 (abort paper), so total time / successes measures what Prop. 1 predicts.  With a
post-grasp task a successful grasp is followed by the decision of Eq. 3 (post-grasp paper).
Every attempt is one MCAP file in ``OUT/grasps/``.  Time accounting, bins, tasks and the
pool: docs/replay.md, "Live abort and retry".
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn, Protocol, runtime_checkable

import numpy as np
from grasplog.recorder.bin import BinState, RefillRule, SequentialBin
from grasplog.recorder.config import (
    RECORDABLE_VERSIONS,
    SCENE_VERSION,
    SceneParams,
    session_scene_version,
)
from grasplog.recorder.grasp import T_ABORT_BACK, T_ABORT_OPEN
from grasplog.recorder.session import (
    bin_pool_for,
    session_header,
    session_to_resume,
    simulator,
    start_session,
)
from grasplog.replay.config import BOOTSTRAP, RunConfig
from grasplog.schemas.ground.errors import ConfigError, DataError, SessionError
from grasplog.schemas.ground.files import atomic_json
from grasplog.schemas.ground.stats import percentile_interval
from grasplog.schemas.ground.text import ASCII_DASH, number
from grasplog.schemas.provenance import check_resume
from grasplog.schemas.recording.decisions import LiveTaskDecision
from grasplog.schemas.recording.layout import (
    SESSION_FILE,
    clear_partials,
    grasp_path,
)

ABORT_COST = T_ABORT_BACK + T_ABORT_OPEN  # seconds


class AbortRule:
    """Rule (1) of the abort paper with a replay run's models M_i and cut-offs pi_i for
    ``n`` abort points: abort at t_i when p_i < pi_i."""

    def __init__(self, models, n: int, cutoffs: np.ndarray):
        self.models = models
        self.n = int(n)
        self.cutoffs = np.asarray(cutoffs, dtype=float)
        self.checkpoints = tuple(models.check(self.n))  # samples of g([0, t_i])

    def decide(self, i: int, prefix: np.ndarray) -> tuple[float, float]:
        """``(p_i, pi_i)`` for the encoded signature so far ``prefix`` (1, L, C)."""
        return float(self.models.predict_abort_point(prefix)[0]), float(self.cutoffs[i])


@dataclass(frozen=True)
class RunPolicy:
    """What ``grasplog run --policy`` runs, resolved once.

    ``rule`` is what the simulator calls at the abort points (None: never abort, no model
    calls); ``record`` is what ``session.json`` keeps of it (``--resume`` must match it);
    ``replay`` is the loaded replay run (:class:`grasplog.replay.artifacts.Policy`, None for
    ``never``) whose held-out grasps give Prop. 1's prediction.
    """

    rule: AbortRule | None
    record: dict
    scene: SceneParams
    n: int  # abort points (1: never abort)
    replay: object | None = None
    scene_version: int = SCENE_VERSION  # the simulation its models were trained on

    @property
    def never(self) -> bool:
        return self.record.get("kind") == "never"

    @property
    def name(self) -> str:
        """How the closing lines name it: "never abort" or "n = 16, stopping"."""
        if self.never:
            return "never abort"
        return f"n = {self.n}, {self.record.get('name') or 'cut-offs'}"


NEVER = RunPolicy(None, {"kind": "never"}, SceneParams(), 1)


@runtime_checkable
class TaskStage(Protocol):
    """What the live loop needs of a post-grasp stage (``grasplog run --task``); the
    implementation is :class:`grasplog.analytics.postgrasp.task_stage.TaskStage`, a layer up."""

    task: str  # its trials go to OUT/trials/<task>/

    def describe(self) -> dict:
        """What ``session.json`` records of the stage (``--resume`` must match it)."""
        ...

    def act(
        self, trace, attempt: int, seed: int, session_id: str
    ) -> tuple[LiveTaskDecision, object | None]:
        """The post-grasp decision for a successful grasp ``trace`` and, when the task was
        executed, the trial to :meth:`write` (no I/O)."""
        ...

    def write(self, trial, directory: Path, versions: dict) -> Path:
        """Write an executed trial of :meth:`act` into ``directory``."""
        ...


def resolve_policy(replay, abort_points: int | None) -> RunPolicy:
    """The :class:`RunPolicy` of a loaded replay run (:class:`grasplog.replay.artifacts.Policy`)
    with ``abort_points`` (None: the n the replay recommends).

    All-zero cut-offs never abort and get no rule (no model calls). The run simulates the
    scene version the models were trained on; models of a version this grasplog does not
    simulate, or of another T, are refused.
    """
    layout = replay.layout
    scene = SceneParams.from_dict(replay.saved.get("scene") or SceneParams().to_dict())
    if layout.scene_version not in RECORDABLE_VERSIONS:
        known = ", ".join(str(v) for v in RECORDABLE_VERSIONS)
        raise DataError(
            f"{replay.path}: its models were trained on grasps of scene version "
            f"{layout.scene_version}, this grasplog simulates scene versions {known}; "
            "record a session with this grasplog and run 'grasplog replay' on it"
        )
    if abs(layout.grasp_duration - scene.grasp_duration) > 1e-9:
        raise DataError(f"{replay.path}: its models expect T = {layout.grasp_duration} s")
    n = abort_points if abort_points is not None else (replay.recommended or {}).get("n")
    if n is None:
        raise ConfigError("abort_points", f"is needed: {replay.path} recommends no n")
    if n not in replay.cutoffs:
        raise ConfigError(
            "abort_points",
            f"{n} has no cut-offs in {replay.path}; it has n = "
            f"{', '.join(map(str, sorted(replay.cutoffs)))}",
        )
    cutoffs = replay.cutoffs[n]
    rule = AbortRule(replay.saved["models"], n, cutoffs) if np.any(cutoffs > 0) else None
    record = {
        "kind": "models" if rule is not None else "never",
        "path": str(replay.path),
        "models_sha256": replay.sha256,
        "n": int(n),
        "cutoffs": [float(c) for c in cutoffs],
        "name": replay.policies.get(n, ""),
    }
    return RunPolicy(rule, record, scene, int(n), replay, layout.scene_version)


def load_run_policy(policy: str | Path, abort_points: int | None) -> RunPolicy:
    """What ``grasplog run --policy`` runs: ``"never"`` or a replay run (its directory or
    its cutoffs.json), with ``abort_points`` (None: the n the replay recommends)."""
    from grasplog.replay.artifacts import load_policy

    if str(policy) == "never":
        if abort_points not in (None, 1):
            raise ConfigError(
                "abort_points", "has nothing to choose: the policy never has no abort points"
            )
        return NEVER
    return resolve_policy(load_policy(Path(policy)), abort_points)


def refuse_parallel_sequential() -> NoReturn:
    """Raise the one refusal of a sequential bin on more than one worker or on Ray."""
    raise ConfigError(
        "bin",
        "sequential runs one attempt after the other (each starts from the bin "
        "the last one left); run it with one local worker",
    )


def attempt_backend(
    bin_mode: str, workers: int | None, backend: str, address: str | None, attempts: int = 0
):  # fmt: skip
    """Where the attempts of a run go (:mod:`grasplog.schemas.ground.pool`): None for a
    sequential bin (:func:`run_live` runs it here); on ``backend`` ``"local"``, what
    ``Backend.for_items`` chooses for at least ``attempts`` attempts on ``workers`` (None
    or 0: one per core); else a Ray cluster."""
    from grasplog.recorder.session import GRASP_SECONDS
    from grasplog.schemas.ground.pool import Backend, make_backend

    if bin_mode == "sequential":
        if (workers not in (None, 1)) or backend != "local":
            refuse_parallel_sequential()
        return None
    if backend == "local" and not address:
        return Backend.for_items(max(1, attempts), workers, GRASP_SECONDS)
    return make_backend(backend, workers or 0, address)


def holdout_probabilities(policy, n: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The replay's held-out ``(p (K, n), success (K,))`` for ``n`` abort points, or None."""
    from grasplog.replay.artifacts import read_probabilities

    try:
        frame = read_probabilities(policy.path.parent, n=n, split="holdout")
    except FileNotFoundError:
        return None
    if frame.is_empty():
        return None
    frame = frame.sort("session_id", "grasp_id", "abort_point")
    p = frame["p"].to_numpy().reshape(-1, n)
    return p, frame["success"].to_numpy().reshape(-1, n)[:, 0]


def predicted_tau(policy, n: int, R: float, bootstrap: int):
    """Prop. 1 of the abort paper from the replay's held-out p_i with the live abort cost ``R``
    (units of T), as a :class:`grasplog.replay.protocol.Evaluation`; None without held-out grasps."""
    from grasplog.replay.protocol import evaluate_cutoffs

    got = holdout_probabilities(policy, n)
    if got is None:
        return None
    return evaluate_cutoffs(*got, policy.cutoffs[n], R, bootstrap)


@dataclass
class Attempt:
    """One attempt as the loop accounts for it."""

    attempt: int
    duration: float  # simulated seconds of the attempt file
    aborted_at: float | None
    success: bool
    n_held: int
    task_mode: bool = False  # the run has a post-grasp task: it counts finished tasks
    task: LiveTaskDecision | None = None  # the post-grasp decision of a successful grasp

    def cost(self, T: float, R: float) -> float:
        """Seconds charged by Prop. 1 (abort paper): T for a success, t_i + R aborted,
        T + R failed; a post-grasp task adds its motion D when executed and R when aborted."""
        if self.success:
            if self.task is None:
                return T
            return T + (self.task.duration if self.task.execute else R)
        if self.aborted_at is not None:
            return self.aborted_at + R
        return T + R

    @property
    def finished(self) -> bool:
        """A success of the run: the grasp, or with a task the executed task."""
        if not self.task_mode:
            return self.success
        return self.task is not None and bool(self.task.success)


@dataclass
class RunSummary:
    attempts: list[Attempt] = field(default_factory=list)
    seconds: float = 0.0
    resumed: int = 0

    @property
    def successes(self) -> int:
        """Finished attempts: successful grasps, or finished tasks with ``--task``."""
        return sum(a.finished for a in self.attempts)


def _new_run(cfg: RunConfig) -> dict:
    return {
        **session_header(cfg.seed, 0, cfg.scene, cfg.scene_version),  # "grasps": attempts so far
        "kind": "run",
        "live": {
            "policy": cfg.policy,
            "bin": cfg.bin,
            "successes": cfg.successes,
            "abort_cost_seconds": ABORT_COST,
            **({"refill": cfg.refill_rule.to_dict()} if cfg.bin == "sequential" else {}),
            **({"task": cfg.task} if cfg.task is not None else {}),
        },
    }


def resumed_settings(out: Path) -> dict:
    """What resuming the run in ``out`` takes from it when not given again: its seed,
    bin and refill rule (``{}`` when ``out`` holds no run: :func:`prepare_run` says so)."""
    from grasplog.schemas.recording.layout import load_session

    if not (Path(out) / SESSION_FILE).is_file():
        return {}
    run = load_session(out)
    live = run.get("live")
    if run.get("kind") != "run" or not isinstance(live, dict):
        return {}
    kept = {"seed": run.get("seed"), "bin": live.get("bin")}
    if live.get("bin") == "sequential":
        kept["refill"] = str(run_refill(run))
    return kept


def prepare_run(cfg: RunConfig, resume: bool) -> dict:
    """Create the run directory, or check that ``--resume`` continues the same run."""
    out = Path(cfg.out)
    if not resume:
        return start_session(out, _new_run(cfg))
    run = session_to_resume(out)
    live = run.get("live")
    if run.get("kind") != "run" or not live:
        raise SessionError(f"{out} is a recorded session, not a run; use 'grasplog record'")
    differs = [
        name
        for name, was, now in (
            ("policy (its models or abort points)", live["policy"], cfg.policy),
            ("bin", live["bin"], cfg.bin),
            ("refill", str(run_refill(run)), str(cfg.refill_rule)),
            ("seed", run["seed"], cfg.seed),
            ("task (its threshold or post-grasp models)", live.get("task"), cfg.task),
        )
        if was != now
    ]
    if differs:
        raise SessionError(
            f"{out} was run with another {', '.join(differs)}; resuming continues it as "
            "it was, so give the same settings"
        )
    if cfg.successes != live["successes"]:
        live["successes"] = cfg.successes
        atomic_json(out / SESSION_FILE, run)
    return run


def _recorded_attempts(out: Path, task_mode: bool) -> tuple[list[Attempt], object]:
    """The attempts already on disk, in order (stopping at the first gap), and the last
    one's record (a sequential bin goes on from its marker poses and bin state)."""
    from grasplog.schemas.recording.reader import read_grasp

    attempts: list[Attempt] = []
    rec = None
    while (path := grasp_path(out, len(attempts))).exists():
        rec = read_grasp(path, images=False)
        if not rec.complete:
            raise SessionError(f"{path}: {rec.problem}; delete it and resume to run it again")
        attempts.append(
            Attempt(
                len(attempts),
                float(rec.encoder_t[-1]),
                rec.aborted_at,
                rec.success,
                rec.n_markers or 0,
                task_mode,
                rec.task,
            )
        )
    return attempts, rec


def run_refill(run: dict) -> RefillRule:
    """The refill rule of a sequential run (runs recorded before it was a choice: the
    default, the rule they ran under)."""
    return RefillRule.from_dict(run.get("live", {}).get("refill"))


def _attempt(
    sim, a: int, rule: AbortRule | None, stage: TaskStage | None, seed: int, session_id: str,
    keep_bin: bool = False,
):  # fmt: skip
    """One attempt: the grasp with rule (1), then the task stage if the grasp succeeded.

    Returns ``(trace, trial)``; ``trial`` is the executed task trial to write, or None."""
    decide = rule.decide if rule is not None else None
    checkpoints = rule.checkpoints if rule is not None else ()
    trace = sim.run(a, decide=decide, checkpoints=checkpoints, keep_bin=keep_bin)
    trial = None
    if stage is not None and trace.success:
        trace.task, trial = stage.act(trace, a, seed, session_id)
    return trace, trial


STAGED_DIR = ".staged"  # a run's finished attempts not yet taken in order (pool workers)


def _staged(out: Path, a: int) -> Path:
    return Path(out) / STAGED_DIR / f"grasp_{a:06d}.mcap"


def _setup_worker(out: str, run: dict, scene, pool, rule, stage) -> dict:
    """An attempt worker's context: the run's simulator, rule and task stage."""
    check_resume(f"run {run['session_id']}", run)  # a worker of another engine
    sim, K, calibration = simulator(scene, run["seed"], pool, session_scene_version(run))
    return {"out": Path(out), "run": run, "sim": sim, "K": K, "calibration": calibration,
            "rule": rule, "stage": stage}  # fmt: skip


def _worker_attempt(w: dict, a: int) -> tuple[int, Attempt, bool]:
    """A fresh-bin attempt in a worker (it depends only on the seed and ``a``), written
    complete to the run's staging folder; the loop takes it in attempt order."""
    from grasplog.recorder.grasp_file import write_grasp

    run, stage = w["run"], w["stage"]
    trace, trial = _attempt(w["sim"], a, w["rule"], stage, run["seed"], run["session_id"])
    if trial is not None:
        stage.write(trial, w["out"] / STAGED_DIR, run["versions"])
    write_grasp(_staged(w["out"], a), trace, run, w["calibration"], w["K"])
    return a, _attempt_record(a, trace, stage is not None), trial is not None


def _attempt_record(a: int, trace, task_mode: bool) -> Attempt:
    return Attempt(
        a, trace.duration, trace.aborted_at, trace.success, trace.n_held, task_mode, trace.task
    )


def _limit_error(cfg: RunConfig, summary: RunSummary, a: int) -> DataError:
    if cfg.task is not None:
        tasks = [x.task for x in summary.attempts if x.task is not None]
        executed = sum(t.execute for t in tasks)
        return DataError(
            f"{a} attempts gave {summary.successes} of {cfg.successes} finished tasks "
            f"({len(tasks)} successful grasps, {executed} tasks executed, "
            f"{len(tasks) - executed} aborted): the post-grasp models rarely succeed or "
            "abort (nearly) every task; check them, or resume with a higher max_attempts"
        )
    return DataError(
        f"{a} attempts gave {summary.successes} of {cfg.successes} successes "
        f"({sum(x.aborted_at is not None for x in summary.attempts)} aborted): the "
        "policy aborts (nearly) everything or the scene rarely succeeds; check the "
        "cut-offs, or resume with a higher max_attempts"
    )


@dataclass
class _Loop:
    """What both ways of running attempts share: the run directory, its session.json, the
    policy's rule and the task stage."""

    cfg: RunConfig
    run: dict
    out: Path
    pool: object  # the settled bin pool
    rule: AbortRule | None
    stage: TaskStage | None


def _sequential_attempts(loop: _Loop, start: int, last) -> Iterator[Attempt]:
    """Attempts one after the other in this process, the bin carried from one to the next;
    each is yielded once its files are in place."""
    from grasplog.recorder.grasp_file import write_grasp

    cfg, run, out, stage = loop.cfg, loop.run, loop.out, loop.stage
    sim, K, calibration = simulator(cfg.scene, cfg.seed, loop.pool, session_scene_version(run))
    try:
        bin_ = SequentialBin(sim, run_refill(run), cfg.seed)
        if last is not None:  # a free joint's qpos is its world pose
            state = last.metadata.get("bin")  # runs before bin states were recorded: none
            state = BinState.from_dict(json.loads(state)) if state else BinState(0, 0, 0, 0)
            bin_.resume_from(state, last.final_marker_poses, start - 1)
        for a in range(start, cfg.attempt_limit):
            state = bin_.state
            trace, trial = _attempt(sim, a, loop.rule, stage, cfg.seed, run["session_id"], True)
            trace.bin = {"mode": "sequential", "refill": bin_.rule.to_dict(), **state.to_dict()}
            if trial is not None:  # the trial first: an attempt is done once its file exists
                stage.write(trial, out / "trials" / stage.task, run["versions"])
            write_grasp(grasp_path(out, a), trace, run, calibration, K)
            yield _attempt_record(a, trace, stage is not None)
            # go on from the poses the file recorded (at rest), so that a resumed run
            # continues exactly where an uninterrupted one would
            bin_.after_grasp(a)
    finally:
        sim.close()


def _pooled_attempts(loop: _Loop, start: int, backend) -> Iterator[Attempt]:
    """Fresh-bin attempts on ``backend``, taken in attempt order: each is moved from the
    staging folder into place and yielded. Closing the generator cancels the attempts not
    started and drops those in flight."""
    from grasplog.schemas.ground.pool import WorkerJob
    from grasplog.schemas.recording.trials import trial_path

    out, stage = loop.out, loop.stage
    staged = out / STAGED_DIR
    shutil.rmtree(staged, ignore_errors=True)  # attempts a killed run had not taken
    job = WorkerJob(
        _worker_attempt,
        _setup_worker,
        (str(out), loop.run, loop.cfg.scene, loop.pool, loop.rule, stage),
    )
    results = backend.run(job, range(start, loop.cfg.attempt_limit), ordered=True)
    try:
        for i, attempt, has_trial in results:
            if has_trial:  # the trial first: an attempt is done once its file exists
                where = out / "trials" / stage.task
                where.mkdir(parents=True, exist_ok=True)
                os.replace(trial_path(staged, i), trial_path(where, i))
            os.replace(_staged(out, i), grasp_path(out, i))
            yield attempt
    finally:
        getattr(results, "close", lambda: None)()
        shutil.rmtree(staged, ignore_errors=True)


def run_live(
    cfg: RunConfig,
    rule: AbortRule | None,
    resume: bool = False,
    on_attempt: Callable[[RunSummary], None] | None = None,
    run: dict | None = None,
    stage: TaskStage | None = None,
    backend=None,
) -> RunSummary:
    """Attempt grasps with ``rule`` (None: never abort) until ``cfg.successes`` succeed.

    ``on_attempt(summary)`` is called at the start and after every attempt counted.
    ``stage``: a :class:`TaskStage` (``cfg.task`` describes it); then every successful
    grasp is followed by its task and ``cfg.successes`` counts finished tasks. ``backend``
    (:mod:`grasplog.schemas.ground.pool`) runs fresh-bin attempts in parallel: they come
    back in attempt order and are counted here, so the run is the one a single process
    makes; attempts still in flight at the target are dropped. A sequential bin runs in
    this process, one attempt after the other. Both feed the same accounting: an attempt
    counts once its files are in place, and ``session.json`` says how many there are.

    Raises :class:`DataError` when ``cfg.attempt_limit`` attempts did not reach the target
    (every attempt written so far is kept; resuming with a higher limit goes on).
    """
    from contextlib import closing

    from grasplog.schemas.ground.pool import InProcessBackend

    sequential = cfg.bin == "sequential"
    if sequential and backend is not None and backend.workers > 1:
        refuse_parallel_sequential()
    task_mode = stage is not None
    if task_mode != (cfg.task is not None):
        raise ValueError("run_live: pass the task stage that cfg.task describes")
    run = run or prepare_run(cfg, resume)
    out = Path(cfg.out)
    clear_partials(out)
    done, last = _recorded_attempts(out, task_mode) if resume else ([], None)
    summary = RunSummary(attempts=done, resumed=len(done))
    loop = _Loop(cfg, run, out, bin_pool_for(out, run), rule, stage)
    t0 = time.perf_counter()
    if on_attempt:
        on_attempt(summary)
    if summary.successes < cfg.successes:
        attempts = (
            _sequential_attempts(loop, len(done), last)
            if sequential
            else _pooled_attempts(loop, len(done), backend or InProcessBackend())
        )
        with closing(attempts):
            for attempt in attempts:
                summary.attempts.append(attempt)
                run["grasps"] = attempt.attempt + 1
                atomic_json(out / SESSION_FILE, run)
                if on_attempt:
                    on_attempt(summary)
                if summary.successes >= cfg.successes:
                    break
        if summary.successes < cfg.successes:
            raise _limit_error(cfg, summary, len(summary.attempts))
    summary.seconds = time.perf_counter() - t0
    return summary


def measured_tau(
    attempts: list[Attempt], T: float, R: float, bootstrap: int = BOOTSTRAP, seed: int = 0
) -> tuple[float, tuple[float, float]]:
    """Total time / successes (finished tasks with ``--task``) in units of T, with a
    bootstrap 95% CI over attempts."""
    cost = np.array([a.cost(T, R) for a in attempts]) / T
    wins = np.array([a.finished for a in attempts], dtype=float)
    tau = float(cost.sum() / wins.sum()) if wins.sum() else float("inf")
    if not bootstrap or not len(attempts):
        return tau, (float("nan"), float("nan"))
    rng = np.random.default_rng([seed, 0xB7])
    idx = rng.integers(0, len(attempts), size=(bootstrap, len(attempts)))
    with np.errstate(divide="ignore", invalid="ignore"):
        boot = cost[idx].sum(axis=1) / wins[idx].sum(axis=1)
    boot = np.where(np.isfinite(boot), boot, np.inf)  # a resample without a success: inf
    return tau, percentile_interval(boot)


def describe(summary: RunSummary, T: float, R: float) -> str:
    """One progress line: successes, attempts, aborts, running tau."""
    n = len(summary.attempts)
    aborted = sum(a.aborted_at is not None for a in summary.attempts)
    tau, _ = measured_tau(summary.attempts, T, R, bootstrap=0)
    shown = number(tau, dash=ASCII_DASH)
    tasks = [a.task for a in summary.attempts if a.task is not None]
    if not any(a.task_mode for a in summary.attempts):
        return f"{n} attempts, {aborted} aborted, tau/T {shown}"
    executed = sum(t.execute for t in tasks)
    return (
        f"{n} attempts, {aborted} aborted, {executed} tasks executed, "
        f"{len(tasks) - executed} aborted, tau/T {shown}"
    )


__all__ = [
    "ABORT_COST",
    "NEVER",
    "AbortRule",
    "Attempt",
    "RunPolicy",
    "TaskStage",
    "RunSummary",
    "attempt_backend",
    "describe",
    "holdout_probabilities",
    "load_run_policy",
    "measured_tau",
    "predicted_tau",
    "prepare_run",
    "resolve_policy",
    "resumed_settings",
    "run_live",
]
