"""grasplog study: a tiny real study (MuJoCo, SQLite, the replay protocol), killed with
SIGKILL during its second trial and resumed; plus the pure parts (motion ranges, the
pruner's rule, the confirmation's verdict).

The study costs two trials of ``GRASPS`` grasps and their replays (about 30 s of CPU);
every other test reads it or costs under a second.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from grasplog.analytics.study.config import StudyConfig, derived_seed
from grasplog.analytics.study.motion import parse_params, world_fields
from grasplog.recorder.config import SceneParams
from grasplog.replay.config import ReplayConfig
from grasplog.schemas.ground.errors import ConfigError, SessionError
from helpers import run_cli

#: the world of the tiny study: two settled bins and small images (world parameters the
#: command never changes; the library takes them for speed)
TEST_WORLD = SceneParams(bin_pool=2, image_width=80, image_height=60)
#: grasps per trial: the fewest for which both trials of STUDY_SEED hold the successes
#: and failures 2-fold cross-fitting and a held-out part need (else the engine changed
#: the grasps: choose another seed)
GRASPS = 20
STUDY_SEED = 1


def tiny_config(out: Path, seed: int = STUDY_SEED) -> StudyConfig:
    return StudyConfig(
        out=out,
        params=parse_params("palm_depth=0.10:0.12,t_close=0.6:0.8"),
        trials=2,
        grasps=GRASPS,
        chunk=GRASPS // 2,
        confirm=0,
        workers=1,
        seed=seed,
        replay=ReplayConfig(abort_points=(1, 2), folds=2, bootstrap=50),
        world=TEST_WORLD,
    )


CHILD = """
import sys
from pathlib import Path
sys.path[:0] = [{tests!r}, {helpers!r}]
from test_study import tiny_config
from grasplog.analytics.study.run import run_study
run_study(tiny_config(Path({out!r})))
"""


def _grasp_files(session: Path) -> list[Path]:
    return sorted((session / "grasps").glob("grasp_*.mcap"))


@pytest.fixture(scope="module")
def resumed(tmp_path_factory):
    """A study killed (SIGKILL) while recording its second trial, then resumed in-process
    with the same config: (config, mtimes of trial 0's files before the resume, grasps of
    trial 1 on disk at the kill, the resumed run)."""
    from grasplog.analytics.study.run import run_study

    out = tmp_path_factory.mktemp("study") / "s"
    here = Path(__file__).parent
    code = CHILD.format(tests=str(here), helpers=str(here.parent), out=str(out))
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    child = subprocess.Popen([sys.executable, "-P", "-c", code], env=env, stderr=subprocess.PIPE)
    second = out / "trials" / "001"
    deadline = time.time() + 600
    while time.time() < deadline and child.poll() is None:
        if second.exists() and len(_grasp_files(second)) >= 3:
            break
        time.sleep(0.1)
    assert child.poll() is None, f"the study ended before the kill: {child.stderr.read()!r}"
    child.send_signal(signal.SIGKILL)
    child.wait()
    first = {p.name: p.stat().st_mtime_ns for p in _grasp_files(out / "trials" / "000")}
    at_kill = len(_grasp_files(second))
    run = run_study(tiny_config(out))
    return tiny_config(out), first, at_kill, run


def test_resume_after_a_kill_reruns_only_the_interrupted_trial(resumed):
    cfg, first, at_kill, run = resumed
    rows = run.trials
    assert [r["state"] for r in rows] == ["COMPLETE", "FAIL", "COMPLETE"]
    assert [r["index"] for r in rows] == [0, 1, 1]
    assert run.interrupted == 1  # left RUNNING by the killed process, marked FAIL now
    # trial 0 was not run again: its files are untouched, and only trial 1's rest was recorded
    assert len(first) == GRASPS
    after = {p.name: p.stat().st_mtime_ns for p in _grasp_files(cfg.out / "trials" / "000")}
    assert after == first
    assert run.recorded == GRASPS - at_kill
    # the slot is re-run with the same motion, its recording resumed, never counted half
    assert rows[2]["retry_of"] == 1 and rows[2]["params"] == rows[1]["params"]
    assert rows[1]["value"] is None and rows[2]["grasps"] == GRASPS
    assert math.isfinite(rows[2]["value"])


def test_the_trials_are_in_a_sqlite_database(resumed):
    cfg, *_ = resumed
    db = cfg.out / "study.db"
    with sqlite3.connect(db) as con:
        states = con.execute("SELECT number, state FROM trials ORDER BY number").fetchall()
        names = {n for (n,) in con.execute("SELECT param_name FROM trial_params")}
    assert states == [(0, "COMPLETE"), (1, "FAIL"), (2, "COMPLETE")]
    assert names == {"palm_depth", "t_close"}
    if shutil.which("sqlite3"):  # the sqlite3 command reads it too
        cli = subprocess.run(
            ["sqlite3", str(db), "SELECT count(*) FROM trials"], capture_output=True, text=True
        )
        assert cli.stdout.strip() == "3"


def test_a_trial_value_is_what_replay_reports_of_its_session(resumed, tmp_path):
    import grasplog

    cfg, _, _, run = resumed
    row = run.trials[0]
    session = cfg.out / row["session"]
    assert grasplog.open_session(session).info().complete == GRASPS  # a session like others
    T = replace(TEST_WORLD, **row["params"]).grasp_duration
    done = grasplog.replay_sessions(session, cfg.replay_for(T), out=tmp_path / "replay")
    held = done.result.recommended_row.holdout
    assert row["value"] == pytest.approx(held.tau * T, rel=1e-12)
    assert row["T"] == pytest.approx(T)


def test_the_same_seed_gives_the_same_trials(resumed, tmp_path):
    from grasplog.analytics.study.run import ask_motion, open_study

    cfg, _, _, run = resumed
    asked = {}
    for seed in (STUDY_SEED, STUDY_SEED + 1):
        other = tiny_config(tmp_path / f"seed{seed}", seed=seed)
        other.out.mkdir()
        study = open_study(other)
        for index in (0, 1):
            trial, motion = ask_motion(study, other, index)
            asked[seed, index] = motion
            study.tell(trial, 1.0)
    by_slot = {r["index"]: r["params"] for r in run.trials if r["state"] == "COMPLETE"}
    assert asked[STUDY_SEED, 0] == by_slot[0] and asked[STUDY_SEED, 1] == by_slot[1]
    assert asked[STUDY_SEED + 1, 0] != by_slot[0]  # another seed, other motions
    assert derived_seed(STUDY_SEED, "trial", 1) != derived_seed(STUDY_SEED + 1, "trial", 1)
    meta = json.loads((cfg.out / "trials" / "001" / "session.json").read_text())
    assert meta["seed"] == derived_seed(STUDY_SEED, "trial", 1)


def test_a_study_of_other_settings_is_not_continued(resumed):
    from grasplog.analytics.study.run import run_study

    cfg, *_ = resumed
    with pytest.raises(SessionError, match="other settings"):
        run_study(replace(cfg, grasps=GRASPS + 1))


def test_report_of_a_study(resumed, tmp_path):
    from grasplog.analytics.report.study import write_study_report

    cfg, *_ = resumed
    path, recorded = write_study_report(cfg.out, tmp_path / "study.html")
    page = path.read_text()
    assert recorded == 2 * GRASPS
    assert page.count("data:image/png;base64,") == 3  # history, importances, slices
    assert "trials/000" in page and "trials/001" in page
    assert "No confirmation yet" in page


# -- refusals, and the pure parts ----------------------------------------------------------


def test_the_command_refuses_a_world_parameter(tmp_path):
    out = tmp_path / "s"
    done = run_cli("study", "--params", "n_markers=10:40", "--out", str(out), "--trials", "1")
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert "--params n_markers is part of the world" in done.stderr
    assert not out.exists()


def test_motion_ranges_are_checked():
    assert [r.name for r in parse_params("close_angle=1.5:2.2, t_lift=0.5:1")] == [
        "close_angle",
        "t_lift",
    ]
    for text, problem in (
        ("image_noise=1:4", "part of the world"),
        ("n_markers", "part of the world"),
        ("palm_depth=0.14:0.10", "low < high"),
        ("palm_depth=0.10:0.30", "leaves its limits"),
        ("grip=1:2", "not a scene parameter"),
        ("palm_depth=0.1", "NAME=LOW:HIGH"),
        ("palm_depth=0.1:0.12,palm_depth=0.11:0.13", "twice"),
        ("", "at least one"),
    ):
        with pytest.raises(ConfigError, match=problem):
            parse_params(text)
    assert "n_markers" in world_fields() and "palm_depth" not in world_fields()


def test_the_pruner_stops_only_a_trial_worse_at_95_percent():
    import optuna
    from grasplog.analytics.study.pruner import SuccessRatePruner

    study = optuna.create_study(pruner=SuccessRatePruner(startup_trials=2))
    T = 3.4
    for value in (10.0, 12.0):  # two finished trials: the best needs 10 s per success
        study.add_trial(optuna.trial.create_trial(value=value, user_attrs={"running_value": value}))

    def pruned(successes: int, grasps: int) -> bool:
        trial = study.ask()
        for k, v in {"objective": "time", "T": T, "successes": successes}.items():
            trial.set_user_attr(k, v)
        trial.set_user_attr("grasps_done", grasps)
        trial.report(T * grasps / max(successes, 1), grasps)
        return trial.should_prune()

    assert pruned(3, 50)  # f <= 0.16 at 95%: T/f >= 21 s, worse than 10 s
    assert not pruned(12, 50)  # f = 0.24 could be 0.37: T/f could be 9.2 s
    few = optuna.create_study(pruner=SuccessRatePruner(startup_trials=5))
    few.add_trial(optuna.trial.create_trial(value=10.0, user_attrs={"running_value": 10.0}))
    trial = few.ask()
    trial.set_user_attr("objective", "time")
    trial.set_user_attr("T", T)
    trial.set_user_attr("successes", 0)
    trial.set_user_attr("grasps_done", 50)
    assert not trial.should_prune()  # before startup_trials have finished, none is pruned


def test_the_verdict_says_beyond_noise_only_when_the_intervals_part():
    from grasplog.analytics.study.confirm import verdict

    def arm(seconds, lo, hi):
        return {"judged": {"seconds": seconds, "seconds_ci": [lo, hi]}}

    beats, line = verdict("time", arm(8.0, 7.0, 9.0), arm(11.0, 9.5, 12.5))
    assert beats and "beats the default beyond noise" in line
    beats, line = verdict("time", arm(8.0, 7.0, 10.0), arm(11.0, 9.5, 12.5))
    assert not beats and "does not beat" in line
    beats, _ = verdict("time", arm(8.0, 7.0, math.inf), arm(11.0, 9.5, 12.5))
    assert not beats
