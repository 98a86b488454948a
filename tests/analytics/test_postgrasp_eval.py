"""Post-grasp evaluation pipeline (Sec. II-B trials, Eq. 2/3 decisions, Sec. III / Fig. 4)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from grasplog.analytics.postgrasp.config import EvalConfig
from grasplog.analytics.postgrasp.decision import decide_grasp
from grasplog.analytics.postgrasp.evaluation import evaluate_states
from grasplog.analytics.postgrasp.files import (
    load_models,
    save_evaluation,
    save_grids,
    save_models,
)
from grasplog.analytics.postgrasp.report import render_report
from grasplog.analytics.postgrasp.slices import grids_dict
from grasplog.analytics.postgrasp.states import GraspStates, grasp_states
from grasplog.analytics.postgrasp.trials import run_task_trials
from grasplog.schemas.ground.errors import ConfigError, DataError
from grasplog.schemas.ground.inhand import action_error, wrap_axis
from grasplog.schemas.recording.reader import read_session
from grasplog.schemas.recording.trials import read_trials
from helpers import run_cli


def test_grasp_states_keeps_single_marker_grasps_with_their_pose(tiny_session):
    data = read_session(tiny_session)
    single = [r for r in data.records if r.n_markers == 1]
    if not single:
        with pytest.raises(DataError, match="no single-marker grasps"):
            grasp_states(data)
        return
    states = grasp_states(data)
    x, z, ids = states.x, states.z, states.ids
    np.testing.assert_array_equal(states.label, x)  # truth labels by default
    assert x.shape == (len(single), 3) and z.shape == (len(single), 5)
    for row, zrow, gid, rec in zip(x, z, ids, single, strict=True):
        assert gid == (rec.metadata["session_id"], rec.grasp_id)
        np.testing.assert_allclose(row[:2], rec.held[0].position[:2])
        assert row[2] == rec.held[0].axis_angle and 0 <= row[2] < np.pi
        np.testing.assert_allclose(zrow, rec.encoder_position[-1])


def test_grasp_states_without_single_marker_grasps_is_a_data_error(tiny_session):
    data = read_session(tiny_session)
    data.records = [r for r in data.records if r.n_markers != 1]
    with pytest.raises(DataError, match="no single-marker grasps: record more grasps"):
        grasp_states(data)


def test_run_task_trials_are_recorded_deterministic_and_errors_in_the_action_frame(tmp_path):
    x = np.array([[0.0, 0.0, 0.05], [0.01, -0.01, 3.1]])
    eps = (0.02, 0.02, 0.35)
    a = run_task_trials(
        "drop", x, seed=4, n_trials=12, eps_half_width=eps, directory=tmp_path / "a"
    )
    b = run_task_trials(
        "drop", x, seed=4, n_trials=12, eps_half_width=eps, directory=tmp_path / "b"
    )
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.outcomes, b.outcomes)
    assert np.all((a.actions[:, 2] >= 0) & (a.actions[:, 2] < np.pi))
    np.testing.assert_allclose(a.errors, action_error(a.states, a.actions))
    assert np.all(np.abs(a.errors) <= np.array(eps) + 1e-12)  # eps in the action frame
    assert np.all(np.abs(wrap_axis(a.states[:, 2] - a.actions[:, 2])) <= 0.35 + 1e-12)
    assert all(any(np.allclose(s, r) for r in x) for s in a.states)
    # every trial is an MCAP file whose recorded outcome is the one used
    records = read_trials(tmp_path / "a")
    assert [r.spec.trial_id for r in records] == list(range(12))
    np.testing.assert_array_equal([r.success for r in records], a.outcomes)
    np.testing.assert_allclose([r.error for r in records], a.errors)
    assert all(len(r.trajectory) > 10 for r in records)
    c = run_task_trials("drop", x, seed=5, n_trials=12, directory=tmp_path / "c")
    assert not np.array_equal(a.actions, c.actions)


def test_recorded_trials_are_reused_and_another_runs_trials_refused(tmp_path):
    x = np.array([[0.0, 0.0, 0.5]])
    run_task_trials("place", x, seed=1, n_trials=5, directory=tmp_path)
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.glob("trial_*.mcap")}
    again = run_task_trials("place", x, seed=1, n_trials=5, directory=tmp_path)
    assert {p: p.stat().st_mtime_ns for p in tmp_path.glob("trial_*.mcap")} == stamps
    assert len(again.outcomes) == 5
    with pytest.raises(DataError, match="holds a trial of another run"):
        run_task_trials("place", x, seed=2, n_trials=5, directory=tmp_path)


def test_wrap_axis_range():
    e = wrap_axis(np.array([0.0, np.pi / 2, -np.pi / 2, 3.0, -3.0]))
    assert np.all((e >= -np.pi / 2) & (e < np.pi / 2))
    np.testing.assert_allclose(e[:3], [0.0, -np.pi / 2, -np.pi / 2])


def _synthetic(n=40, seed=0):
    rng = np.random.default_rng(seed)
    x = np.c_[rng.uniform(-0.02, 0.02, (n, 2)), rng.uniform(0, np.pi, n)]
    feats = np.c_[x[:, 0] * 20, x[:, 1] * 20, np.cos(2 * x[:, 2]), np.sin(2 * x[:, 2])]
    z = np.c_[feats, feats[:, 0] + feats[:, 1]] + rng.normal(0, 0.02, (n, 5))
    return GraspStates(x, x.copy(), z, [("synthetic", i) for i in range(n)])


def test_evaluate_states_end_to_end_on_the_drop_task(tmp_path):
    states = _synthetic()
    cfg = EvalConfig(tasks=("drop",), n_sensing=30, n_trials=60, n_validation=10, seed=1,
                     grid_shape=(8, 8, 6), bins=5)  # fmt: skip
    ev = evaluate_states(states, cfg, out=tmp_path)
    assert len(ev.validation_ids) == 10 and len(ev.sensing_ids) == 30
    assert not set(ev.validation_ids) & set(ev.sensing_ids)
    te = ev.tasks["drop"]
    assert 0 < te.trials.success_rate < 1
    for rule in (te.belief, te.most_likely):
        assert rule.predicted.shape == (10,) and rule.outcomes.shape == (10,)
        assert rule.calibration.count.sum() == 10
        assert list(rule.rejection.n_accepted) == [10, 8, 5]
        assert 0 <= rule.calibration.ece <= 1
    # the baseline claims phi(0) for every grasp; its belief probability is Eq. 3's
    np.testing.assert_allclose(te.most_likely.predicted, te.phi0, atol=1e-9)
    # Eq. 3 maximum vs the baseline action's Eq. 3 value (float32 matrix: 1e-6 slack)
    assert np.all(te.belief.predicted >= te.most_likely.belief_probability - 1e-6)
    path = save_evaluation(ev, tmp_path)
    saved = json.loads(path.read_text())
    assert saved["tasks"]["drop"]["belief"]["ece"] == pytest.approx(te.belief.calibration.ece)
    assert "drop:" in render_report(ev) and "ECE" in render_report(ev)
    # the validation trials are on disk, one per grasp and rule, with the claimed p
    for rule, result in (("belief", te.belief), ("most-likely", te.most_likely)):
        recs = read_trials(tmp_path / "trials" / "drop" / "validation" / rule)
        assert len(recs) == 10
        np.testing.assert_array_equal([r.success for r in recs], result.outcomes)
        np.testing.assert_allclose([r.spec.predicted for r in recs], result.predicted)
    again = evaluate_states(states, cfg, out=tmp_path)  # re-uses every recorded trial
    np.testing.assert_array_equal(again.tasks["drop"].belief.outcomes, te.belief.outcomes)
    # models round-trip and decide like the evaluation did
    models = load_models(save_models(ev, tmp_path).parent)
    d = decide_grasp(models, states.z[ev.validation_ids[0][1]], cfg.threshold)["drop"]
    assert d.probability == pytest.approx(te.belief.predicted[0], abs=1e-6)
    grids = grids_dict(ev)
    assert grids["prior"].shape == (8, 8, 6) and grids["drop_example_probabilities"].shape == (
        8,
        8,
        6,
    )
    phi = grids["drop_phi_lateral_tilt"]
    mid = len(grids["error_tilt"]) // 2
    assert phi[len(grids["error_lateral"]) // 2, mid] == phi[:, mid].max()  # best at zero error
    assert save_grids(ev, tmp_path).is_file()
    with pytest.raises(DataError, match="other settings"):
        evaluate_states(states, EvalConfig(**{**cfg.__dict__, "seed": 2}), out=tmp_path)


def test_evaluate_one_outcome_class_is_a_clear_error():
    cfg = EvalConfig(tasks=("drop",), n_trials=8, n_validation=4,
                     eps_half_width={"drop": (0, 0, 0)}, grid_shape=(4, 4, 4))  # fmt: skip
    with pytest.raises(ConfigError, match="all 8 trials of drop succeeded; widen it"):
        evaluate_states(_synthetic(n=20), cfg)


def test_evaluate_too_few_grasps():
    with pytest.raises(DataError, match="too few"):
        evaluate_states(_synthetic(n=6), EvalConfig(tasks=("drop",)))


def test_load_models_missing_is_a_clear_error(tmp_path):
    with pytest.raises(DataError, match="run 'grasplog postgrasp run SESSION' first"):
        load_models(tmp_path)


@pytest.mark.parametrize(
    ("option", "value", "needle"),
    [
        ("--tasks", "place,juggle", "--tasks names an unknown task 'juggle'"),
        ("--eps", "juggle=1,2,3", "--eps names an unknown task 'juggle'"),
    ],
)
def test_cli_bad_tasks_or_eps_is_a_one_line_error(tiny_session, option, value, needle):
    out = run_cli("postgrasp", "run", str(tiny_session), option, value)
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]


def test_cli_session_without_single_marker_grasps(tiny_session, tmp_path):
    session = tmp_path / "no_single"
    shutil.copytree(tiny_session, session)
    data = read_session(session)
    for rec in data.records:
        if rec.n_markers == 1:
            rec.path.unlink()
    if not any(r.n_markers != 1 for r in data.records):
        pytest.fail("tiny_session has only single-marker grasps; pick another fixture")
    out = run_cli("postgrasp", "run", str(session), "--quick", "--out", str(tmp_path / "o"))
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "no single-marker grasps: record more grasps" in lines[0]


def test_cli_decide_prints_best_action_per_task(tiny_session, tmp_path):
    cfg = EvalConfig(tasks=("drop",), n_sensing=30, n_trials=40, n_validation=8, seed=1,
                     grid_shape=(6, 6, 6))  # fmt: skip
    save_models(evaluate_states(_synthetic(), cfg), tmp_path)
    out = run_cli("postgrasp", "decide", str(tiny_session), "--grasp", "0,1", "--models",
                  str(tmp_path))  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stdout.splitlines() if "best p" in ln]
    assert len(lines) == 2 and all(ln.strip().startswith("drop") for ln in lines)
    assert all("P(success) = " in ln and ("ABORT" in ln or "execute" in ln) for ln in lines)
    missing = run_cli("postgrasp", "decide", str(tiny_session), "--grasp", "0",
                      "--models", str(tmp_path / "none"))  # fmt: skip
    assert missing.returncode != 0 and "postgrasp run" in missing.stderr


def test_split_follows_grasp_ids_so_overlapping_runs_validate_on_the_same_grasps():
    from grasplog.analytics.postgrasp.states import split_indices

    ids = [("s", i) for i in range(60)]
    sen, val = split_indices(ids, 30, 10, seed=3)
    assert not set(sen) & set(val) and len(val) == 10 and len(sen) == 30
    removed = {ids[k] for k in (val[0], val[3], sen[1], 5)}
    fewer = [i for i in ids if i not in removed]  # e.g. grasps vision did not count as one
    sen2, val2 = split_indices(fewer, 30, 10, seed=3)
    kept = {ids[k] for k in val} - removed
    assert kept <= {fewer[k] for k in val2}
    assert split_indices(ids, 30, 10, seed=4)[1].tolist() != val.tolist()
