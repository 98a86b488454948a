"""Live abort and retry: the loop reproduces recordings, aborts for real, resumes, refuses."""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest
from grasplog.recorder.config import RecordConfig, SceneParams
from grasplog.recorder.grasp import T_ABORT_BACK, T_ABORT_OPEN
from grasplog.recorder.session import record_session
from grasplog.replay.config import RunConfig
from grasplog.replay.live import ABORT_COST, measured_tau, run_live
from grasplog.schemas.ground.errors import ConfigError, DataError
from grasplog.schemas.recording.reader import read_grasp, read_session
from helpers import (
    CLI_SEED,
    QUICK_SCENE,
    TINY_SEED,
    rerun_mcap_check,
    run_cli,
    start_cli,
    wait_for_grasp_files,
)


class FixedPolicy:
    """A policy with fixed p and pi at every abort point (records what it was shown)."""

    def __init__(self, checkpoints, p, cutoff):
        self.checkpoints = tuple(checkpoints)
        self.p, self.cutoff = p, cutoff
        self.seen = []

    def decide(self, i, prefix):
        self.seen.append(prefix.copy())
        return self.p, self.cutoff


def _cfg(out, **kw):
    base = dict(out=out, successes=1, seed=TINY_SEED, scene=QUICK_SCENE, policy={"kind": "test"})
    return RunConfig(**{**base, **kw})


def test_a_policy_that_never_aborts_reproduces_the_recording(tiny_session, tmp_path):
    """Attempt a is grasp a of the same seed: same encoders bit for bit, same outcome; the
    policy saw exactly the prefix the file holds."""
    recorded = [
        read_grasp(p, images=False) for p in sorted((tiny_session / "grasps").glob("*.mcap"))
    ]
    wins = [r.success for r in recorded]
    assert any(wins), "the tiny session (TINY_SEED) holds a success to stop at"
    policy = FixedPolicy((34, 170, 340), 0.5, 0.0)
    summary = run_live(_cfg(tmp_path / "run"), policy)
    assert len(summary.attempts) == wins.index(True) + 1
    for a, attempt in enumerate(summary.attempts):
        live = read_grasp(tmp_path / "run" / "grasps" / f"grasp_{a:06d}.mcap", images=False)
        assert live.n_markers == recorded[a].n_markers and attempt.aborted_at is None
        np.testing.assert_array_equal(live.encoder_position, recorded[a].encoder_position)
        assert [d[5] for d in live.decisions] == [False] * 3
    np.testing.assert_array_equal(policy.seen[1][0], recorded[0].signature[:170])


def test_a_run_of_a_version_4_policy_simulates_version_4(tmp_path):
    """A run simulates the scene version its policy was trained on: with version 4, a
    never-aborting attempt is bit for bit grasp 0 of ``record --scene-version 4``."""
    cfg = RecordConfig(out=tmp_path / "rec", grasps=1, seed=TINY_SEED, workers=1,
                       scene=QUICK_SCENE, scene_version=4)  # fmt: skip
    record_session(cfg)
    with pytest.raises(DataError):  # one attempt, however it ends: then compare
        run_live(_cfg(tmp_path / "run", successes=99, max_attempts=1, scene_version=4), None)
    assert json.loads((tmp_path / "run" / "session.json").read_text())["scene_version"] == 4
    live = read_grasp(tmp_path / "run" / "grasps" / "grasp_000000.mcap", images=False)
    rec = read_grasp(tmp_path / "rec" / "grasps" / "grasp_000000.mcap", images=False)
    assert live.metadata["scene_version"] == rec.metadata["scene_version"] == "4"
    np.testing.assert_array_equal(live.encoder_position, rec.encoder_position)
    np.testing.assert_array_equal(live.final_marker_poses, rec.final_marker_poses)


def test_cutoff_one_aborts_every_attempt_and_the_loop_gives_up(tmp_path):
    policy = FixedPolicy((34, 340), 0.9, 1.0)
    with pytest.raises(DataError, match="3 attempts gave 0 of 1 successes"):
        run_live(_cfg(tmp_path / "run", max_attempts=3), policy)
    files = sorted((tmp_path / "run" / "grasps").glob("*.mcap"))
    assert len(files) == 3
    rec = read_grasp(files[0])
    assert rec.aborted_at == pytest.approx(0.34) and not rec.success
    assert rec.encoder_t[-1] == pytest.approx(0.34 + T_ABORT_BACK + T_ABORT_OPEN)
    assert rec.image_jpeg is None  # never reached the camera
    assert rerun_mcap_check(files[0]).returncode == 0
    data_dir = tmp_path / "run"
    with pytest.raises(Exception, match="no usable grasp"):
        read_session(data_dir)  # every attempt was aborted: nothing to fit on


def test_sequential_bin_resumes_exactly(tmp_path):
    """A sequential run cut short and resumed equals one run straight through."""
    full = tmp_path / "full"
    with pytest.raises(DataError):
        run_live(_cfg(full, successes=99, max_attempts=4, bin="sequential"), None)
    cut = tmp_path / "cut"
    with pytest.raises(DataError):
        run_live(_cfg(cut, successes=99, max_attempts=2, bin="sequential"), None)
    with pytest.raises(DataError):
        run_live(_cfg(cut, successes=99, max_attempts=4, bin="sequential"), None, resume=True)
    for a in range(4):
        x = read_grasp(full / "grasps" / f"grasp_{a:06d}.mcap", images=False)
        y = read_grasp(cut / "grasps" / f"grasp_{a:06d}.mcap", images=False)
        np.testing.assert_array_equal(x.encoder_position, y.encoder_position)
    fresh = read_grasp(tmp_path / "full" / "grasps" / "grasp_000001.mcap", images=False)
    assert json.loads(fresh.metadata["live"])["bin"] == "sequential"


def test_a_run_is_not_resumed_under_another_engine(tmp_path):
    """``run --resume`` of a run recorded under another MuJoCo is one line, nothing run."""
    out = tmp_path / "run"
    with pytest.raises(DataError):
        run_live(_cfg(out, successes=99, max_attempts=1), None)
    session = json.loads((out / "session.json").read_text())
    session["versions"]["mujoco"] = "3.9.9"
    (out / "session.json").write_text(json.dumps(session))
    res = run_cli("run", "--policy", "never", "--successes", "2", "--seed", CLI_SEED,
                  "--out", str(out), "--resume")  # fmt: skip
    assert res.returncode == 1
    assert "MuJoCo 3.9.9" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert len(list((out / "grasps").glob("*.mcap"))) == 1


def test_measured_tau_is_total_time_over_successes():
    from grasplog.replay.live import Attempt

    T, R = 3.4, ABORT_COST
    attempts = [Attempt(0, 1.0, 0.34, False, 0), Attempt(1, 3.4, None, False, 2)]
    attempts += [Attempt(2, 3.4, None, True, 1)]
    tau, (lo, hi) = measured_tau(attempts, T, R, bootstrap=200)
    assert tau == pytest.approx(((0.34 + R) + (T + R) + T) / T)
    assert lo <= tau <= hi


def test_kill_9_and_resume_lose_and_double_nothing(tmp_path):
    out = tmp_path / "killed"
    proc = start_cli(
        "run", "--policy", "never", "--successes", "40", "--seed", CLI_SEED, "--out", str(out),
        "-q", new_session=True,
    )  # fmt: skip
    wait_for_grasp_files(out, 3, proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    # --seed left out: resuming takes the run's own (it is not the default 0)
    assert json.loads((out / "session.json").read_text())["seed"] == int(CLI_SEED) != 0
    res = run_cli("run", "--policy", "never", "--successes", "2", "--out", str(out), "--resume")
    assert res.returncode == 0, res.stderr
    other = run_cli("run", "--policy", "never", "--seed", "0", "--out", str(out), "--resume")
    assert other.returncode == 1 and "another seed" in other.stderr
    files = sorted((out / "grasps").glob("grasp_*.mcap"))
    ids = [int(p.stem.split("_")[1]) for p in files]
    assert ids == list(range(len(ids)))  # contiguous: nothing lost, nothing twice
    wins = [read_grasp(p, images=False).success for p in files]
    assert sum(wins) == 2 and wins[-1]
    assert not list((out / "grasps" / ".partial").glob("*"))


def test_a_policy_of_another_scene_version_is_refused(tmp_path):
    from grasplog.replay.artifacts import save_replay
    from grasplog.replay.config import ReplayConfig
    from grasplog.replay.layout import Layout
    from grasplog.replay.protocol import run_protocol

    rng = np.random.default_rng(0)
    success = rng.random(120) < 0.4
    sig = rng.normal(0, 1, (120, 40, 5)) + success[:, None, None]
    result = run_protocol(sig, success, ReplayConfig(abort_points=(1, 2), bootstrap=0, workers=1))
    layout = Layout(scene_version=1, grasp_duration=2.5, n_samples=40, channels=("m",) * 5)
    save_replay(tmp_path / "p", result, np.array(["s"] * 120), np.arange(120), success, layout)
    res = run_cli("run", "--policy", str(tmp_path / "p"), "--out", str(tmp_path / "r"))
    assert res.returncode != 0
    assert "scene version 1" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_live_p_equals_the_offline_p_of_the_same_file(tmp_path):
    """The probability rule (1) saw live is the one replay computes from the file."""
    from grasplog.replay.live import AbortRule
    from grasplog.replay.models import AbortPointModels

    rng = np.random.default_rng(1)
    sig = rng.normal(0, 0.3, (80, 340, 5)).cumsum(axis=1) * 0.01
    success = rng.random(80) < 0.4
    models = AbortPointModels(340, "rvm", 0.99, features="state", calibrate=True)
    models.fit(sig, success, [4], folds=np.arange(80) % 4)
    policy = AbortRule(models, 4, np.array([0.2, 0.3, 0.3, 0.0]))
    try:
        run_live(_cfg(tmp_path / "run", successes=1, max_attempts=4), policy)
    except DataError:
        pass  # fewer successes than asked: the attempts are what is compared
    files = sorted((tmp_path / "run" / "grasps").glob("*.mcap"))
    assert files
    compared = 0
    for path in files:
        rec = read_grasp(path, images=False)
        for _t, i, _n, p_live, cutoff, abort in rec.decisions:
            L = policy.checkpoints[i - 1]
            p_offline = models.predict_abort_point(rec.signature[None, :L])[0]
            assert abs(p_live - p_offline) <= 1e-12
            assert abort == (p_live < cutoff)
            compared += 1
    assert compared >= len(files)


def test_a_run_refuses_options_that_do_not_go_together():
    """--policy never takes no abort points; a sequential bin runs in this process only."""
    from grasplog.replay.live import attempt_backend, load_run_policy
    from grasplog.schemas.ground.pool import InProcessBackend

    with pytest.raises(ConfigError, match="the policy never has no abort points") as e:
        load_run_policy("never", 4)
    assert e.value.option == "abort_points"
    never = load_run_policy("never", None)
    assert (never.rule, never.record, never.scene, never.n) == (
        None, {"kind": "never"}, SceneParams(), 1
    )  # fmt: skip
    for workers, backend in ((2, "local"), (None, "ray")):
        with pytest.raises(ConfigError, match="^bin sequential runs one attempt"):
            attempt_backend("sequential", workers, backend, None)
    assert attempt_backend("sequential", None, "local", None) is None
    assert isinstance(attempt_backend("fresh", 1, "local", None), InProcessBackend)
