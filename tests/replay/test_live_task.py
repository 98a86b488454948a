"""Live abort and retry with a post-grasp task: decide by Eq. 3, execute or abort, count."""

from __future__ import annotations

import numpy as np
import pytest
from grasplog.analytics.postgrasp.config import EvalConfig
from grasplog.analytics.postgrasp.decision import decide_grasp
from grasplog.analytics.postgrasp.evaluation import evaluate_states
from grasplog.analytics.postgrasp.files import read_validation, save_evaluation, save_models
from grasplog.analytics.postgrasp.states import GraspStates, inhand_state
from grasplog.analytics.postgrasp.task_stage import (
    expected_task_time,
    load_task_stage,
    predicted_task_tau,
)
from grasplog.replay.config import RunConfig
from grasplog.replay.live import (
    ABORT_COST,
    TaskStage,
    _recorded_attempts,
    measured_tau,
    run_live,
)
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.recording.reader import read_grasp
from grasplog.schemas.recording.trials import read_trials, trial_path
from helpers import QUICK_SCENE, TINY_SEED, rerun_mcap_check, run_cli


@pytest.fixture(scope="module")
def drop_models(tmp_path_factory, tiny_session):
    """Post-grasp models of the drop task fitted on synthetic states whose sensors have the
    scale of the real encoders (the tiny session's end-of-grasp readings plus a map of x)."""
    out = tmp_path_factory.mktemp("postgrasp")
    z0 = np.array(
        [
            read_grasp(p, images=False).encoder_position[-1]
            for p in sorted((tiny_session / "grasps").glob("*.mcap"))
        ]
    )
    rng = np.random.default_rng(0)
    n = 40
    x = np.c_[rng.uniform(-0.02, 0.02, (n, 2)), rng.uniform(0, np.pi, n)]
    z = (
        z0[rng.integers(0, len(z0), n)]
        + 0.2
        * np.c_[x[:, 0] * 20, x[:, 1] * 20, np.cos(2 * x[:, 2]), np.sin(2 * x[:, 2]), x[:, 0] * 10]
    )
    states = GraspStates(x, x.copy(), z, [("synthetic", i) for i in range(n)])
    cfg = EvalConfig(tasks=("drop",), n_sensing=30, n_trials=60, n_validation=10, seed=1,
                     grid_shape=(8, 8, 6), bins=5)  # fmt: skip
    ev = evaluate_states(states, cfg, out=out)
    save_models(ev, out)
    save_evaluation(ev, out)
    return out


def _cfg(out, stage, **kw):
    base = dict(out=out, successes=99, seed=TINY_SEED, scene=QUICK_SCENE, policy={"kind": "test"})
    return RunConfig(**{**base, "task": stage.describe(), **kw})


@pytest.fixture(scope="module")
def never_abort_run(drop_models, tmp_path_factory):
    """One live run that never aborts the task (threshold 0, seed TINY_SEED, 6 attempts), read by
    the tests below: (stage, run directory, the error run_live raised or None)."""
    stage = load_task_stage(drop_models, "drop", 0.0)  # never abort the task
    assert isinstance(stage, TaskStage)  # the post-grasp stage is what the loop declares
    out = tmp_path_factory.mktemp("never_abort") / "run"
    try:
        run_live(_cfg(out, stage, max_attempts=6), None, stage=stage)
    except DataError as e:
        return stage, out, e
    return stage, out, None


def _raise(error: Exception | None) -> None:
    """Raise what the shared run raised (so ``pytest.raises`` checks it)."""
    if error is not None:
        raise error


def test_every_successful_grasp_is_followed_by_its_eq3_action(never_abort_run):
    """The executed action is Eq. 3's for the attempt file's own encoders; it acts on the
    file's true state; the trial and the decision are recorded; time adds D."""
    stage, out, error = never_abort_run
    with pytest.raises(DataError, match="6 attempts gave"):
        _raise(error)
    wins = 0
    for a in range(6):
        rec = read_grasp(out / "grasps" / f"grasp_{a:06d}.mcap", images=False)
        trial = trial_path(out / "trials" / "drop", a)
        if not rec.success:
            assert rec.task is None and not trial.exists()
            continue
        wins += 1
        d = decide_grasp(stage.models, rec.encoder_position[-1], 0.0)["drop"]
        assert rec.task.execute and rec.task.probability == d.probability
        np.testing.assert_array_equal(rec.task.action, d.p_best)
        (spec,) = [r.spec for r in read_trials(trial.parent) if r.spec.trial_id == a]
        np.testing.assert_array_equal(spec.state, inhand_state(rec.held[0]))
        np.testing.assert_array_equal(spec.action, d.p_best)
        assert rec.task.duration == pytest.approx(stage.params.motion_time("drop"), abs=0.02)
        assert rerun_mcap_check(rec.path).returncode == 0
    assert wins, "seeded: the run's 6 attempts hold a success (a regression if not)"


def test_the_rerun_annotation_tells_the_task_decision(never_abort_run):
    from grasplog.analytics.view.annotations import annotation
    from grasplog.analytics.view.sources import GraspView

    _, out, error = never_abort_run
    with pytest.raises(DataError):
        _raise(error)
    recs = [read_grasp(p) for p in sorted((out / "grasps").glob("*.mcap"))]
    assert any(rec.task is not None for rec in recs)  # TINY_SEED succeeds within 6 attempts
    for rec in recs:
        text = annotation(GraspView(rec, 0.0, None), None, None, None, None)
        if rec.task is None:
            assert "**Task" not in text
        else:
            outcome = "succeeded" if rec.task.success else "failed"
            assert "**Task drop** (Eq. 3): executed" in text and outcome in text
            assert f"P = {rec.task.probability:.2f}" in text


def test_a_threshold_of_one_aborts_every_task(drop_models, tmp_path):
    stage = load_task_stage(drop_models, "drop", 1.0)
    with pytest.raises(
        DataError,
        match=r"5 attempts gave 0 of 99 finished tasks \(\d+ successful grasps, 0 tasks executed",
    ):
        run_live(_cfg(tmp_path / "run", stage, max_attempts=5), None, stage=stage)
    assert not (tmp_path / "run" / "trials").exists()
    recs = [read_grasp(tmp_path / "run" / "grasps" / f"grasp_{a:06d}.mcap") for a in range(5)]
    tasks = [r.task for r in recs if r.success]
    assert all(t is not None and not t.execute for t in tasks)


def test_resume_restores_the_task_accounting(drop_models, tmp_path):
    stage = load_task_stage(drop_models, "drop", 0.0)
    with pytest.raises(DataError):
        run_live(_cfg(tmp_path / "full", stage, max_attempts=5), None, stage=stage)
    with pytest.raises(DataError):
        run_live(_cfg(tmp_path / "cut", stage, max_attempts=2), None, stage=stage)
    with pytest.raises(DataError):
        run_live(_cfg(tmp_path / "cut", stage, max_attempts=5), None, resume=True, stage=stage)
    T = QUICK_SCENE.grasp_duration
    costs = []
    for name in ("full", "cut"):
        attempts, _ = _recorded_attempts(tmp_path / name, True)
        assert len(attempts) == 5
        costs.append([(a.cost(T, ABORT_COST), a.finished) for a in attempts])
    assert costs[0] == costs[1]


def test_resume_with_another_task_threshold_is_refused(drop_models, tmp_path):
    stage = load_task_stage(drop_models, "drop", 0.0)
    with pytest.raises(DataError):
        run_live(_cfg(tmp_path / "run", stage, max_attempts=1), None, stage=stage)
    other = load_task_stage(drop_models, "drop", 0.5)
    with pytest.raises(Exception, match="another task \\(its threshold"):
        run_live(_cfg(tmp_path / "run", other, max_attempts=2), None, resume=True, stage=other)


def test_expected_task_time_matches_a_simulated_robot():
    """The renewal formula against a simulation of attempts: grasps succeed with f, tasks
    are executed with a and succeed with s (never aborting the grasp: tau_g = 1/f + R(1-f)/f)."""
    f, a, s, D, R = 0.3, 0.8, 0.7, 0.4, 0.2
    rng = np.random.default_rng(5)
    total, finished = 0.0, 0
    for _ in range(200_000):
        if rng.random() >= f:
            total += 1 + R
            continue
        if rng.random() >= a:
            total += 1 + R
            continue
        total += 1 + D
        finished += rng.random() < s
    tau_g = (f + (1 - f) * (1 + R)) / f
    assert expected_task_time(tau_g, a, s, D, R) == pytest.approx(total / finished, rel=0.01)
    assert expected_task_time(tau_g, 0.0, s, D, R) == np.inf


def test_measured_tau_counts_finished_tasks():
    from grasplog.replay.live import Attempt
    from grasplog.schemas.recording.decisions import LiveTaskDecision

    T, R = 3.4, ABORT_COST

    def decision(execute: bool, success: bool, duration: float) -> LiveTaskDecision:
        return LiveTaskDecision("drop", (0.0, 0.0, 0.0), 0.9, 0.5, execute, success, 0, duration)

    done, failed = decision(True, True, 0.8), decision(True, False, 0.8)
    put_back = decision(False, False, 0.0)
    attempts = [
        Attempt(0, T, None, True, 1, True, failed),
        Attempt(1, 1.0, 1.0 - R, False, 0, True),
        Attempt(2, T, None, True, 1, True, put_back),
        Attempt(3, T, None, True, 1, True, done),
    ]
    tau, _ = measured_tau(attempts, T, R, bootstrap=0)
    assert tau == pytest.approx((T + 0.8 + 1.0 + T + R + T + 0.8) / T)


def test_prediction_uses_the_validation_grasps_at_the_threshold(drop_models):
    stage = load_task_stage(drop_models, "drop", 0.5)
    p, o = read_validation(drop_models, "drop")
    keep = p >= 0.5
    pred = predicted_task_tau(stage, 3.0, np.full(50, 3.0), 3.4, 0.2)
    assert pred.accept == pytest.approx(keep.mean())
    if keep.any():
        assert pred.success == pytest.approx(o[keep].mean())
    assert pred.tau_ci[0] <= pred.tau <= pred.tau_ci[1] or not np.isfinite(pred.tau)


def test_cli_task_errors_are_one_line(drop_models, tmp_path):
    out = run_cli("run", "--policy", "never", "--task", "place", "--out", str(tmp_path / "r"))
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--postgrasp DIR" in lines[0]
    out = run_cli("run", "--policy", "never", "--task", "place", "--postgrasp", str(drop_models),
                  "--out", str(tmp_path / "r"))  # fmt: skip
    lines = out.stderr.strip().splitlines()
    assert out.returncode != 0 and len(lines) == 1 and "not for place" in lines[0]
    out = run_cli("run", "--policy", "never", "--task", "drop", "--postgrasp", str(drop_models),
                  "--task-threshold", "2", "--out", str(tmp_path / "r"))  # fmt: skip
    lines = out.stderr.strip().splitlines()
    assert out.returncode != 0 and len(lines) == 1 and "[0, 1]" in lines[0]
    assert not (tmp_path / "r").exists()


def _run_caught(cfg, stage, backend=None):
    try:
        return run_live(cfg, None, stage=stage, backend=backend).attempts
    except DataError:
        return _recorded_attempts(cfg.out, stage is not None)[0]


@pytest.mark.parametrize("task", [False, True])
def test_attempts_on_two_workers_are_the_attempts_of_one_process(drop_models, tmp_path, task):
    """Fresh-bin attempts on a pool come back in order and are written by the loop: the
    same files as one process, nothing of the attempts still in flight at the target."""
    from grasplog.schemas.ground.pool import LocalBackend

    stage = load_task_stage(drop_models, "drop", 0.0) if task else None
    runs = {}
    for name, backend in (("one", None), ("two", LocalBackend(2))):
        base = dict(out=tmp_path / name, successes=2, seed=TINY_SEED, scene=QUICK_SCENE,
                    policy={"kind": "test"}, max_attempts=10)  # fmt: skip
        cfg = RunConfig(**base, task=stage.describe() if task else None)
        runs[name] = _run_caught(cfg, stage, backend)
    assert len(runs["one"]) == len(runs["two"]) > 0
    T = QUICK_SCENE.grasp_duration
    assert [(a.cost(T, ABORT_COST), a.finished) for a in runs["one"]] == [
        (a.cost(T, ABORT_COST), a.finished) for a in runs["two"]
    ]
    for name in ("one", "two"):
        files = sorted(p.name for p in (tmp_path / name / "grasps").glob("*.mcap"))
        assert files == [f"grasp_{a:06d}.mcap" for a in range(len(runs["one"]))]
        assert not (tmp_path / name / ".staged").exists()  # in-flight attempts dropped
    for a in range(len(runs["one"])):
        one, two = (read_grasp(tmp_path / n / "grasps" / f"grasp_{a:06d}.mcap") for n in runs)
        np.testing.assert_array_equal(one.encoder_position, two.encoder_position)
        assert one.task == two.task
    if task:
        trials = [sorted(p.name for p in (tmp_path / n).rglob("trial_*.mcap")) for n in runs]
        assert trials[0] == trials[1]
