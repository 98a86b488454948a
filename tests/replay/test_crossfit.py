"""The cross-fitted protocol: held-out grasps untouched, honest choices, policies with models."""

from __future__ import annotations

import json

import numpy as np
import pytest
from grasplog.replay.artifacts import load_policy, save_replay
from grasplog.replay.chain import baseline_expected_time
from grasplog.replay.config import ReplayConfig
from grasplog.replay.layout import Layout
from grasplog.replay.policy import attempt_outcomes, choose, cross_validate, pooled_tau
from grasplog.replay.protocol import evaluate_cutoffs, run_protocol
from grasplog.schemas.ground.errors import DataError

LAYOUT = Layout(
    scene_version=2, grasp_duration=0.4, n_samples=40, channels=("m", "a", "b", "c", "d")
)


def early_signal(K=300, S=40, C=5, seed=0, onset=0.3):
    """Signatures where failures show from ``onset`` * T on in the state of one finger."""
    rng = np.random.default_rng(seed)
    success = rng.random(K) < 0.4
    t = np.linspace(0, 1, S)
    sig = t[None, :, None] + rng.normal(0, 0.02, (K, S, C))
    ramp = np.clip((t - onset) / 0.2, 0, 1)
    sig[:, :, 1] += np.where(success, 0.0, 0.3)[:, None] * ramp[None, :]
    return sig, success


CFG = ReplayConfig(abort_points=(1, 2, 4, 8), bootstrap=100, seed=1, workers=1)


@pytest.fixture(scope="module")
def early():
    sig, success = early_signal()
    return sig, success, run_protocol(sig, success, CFG)


def test_an_early_signal_is_found_and_transfers_to_held_out_grasps(early):
    sig, success, result = early
    rec = result.recommended_row
    assert rec.n > 1 and rec.policy != "never"
    hold = result.split.holdout
    never = baseline_expected_time(success[hold])
    assert rec.holdout.tau < 0.8 * never  # failures are aborted at ~0.4 T on unseen grasps
    assert result.information[8]["holdout"][-1].auc > 0.95


def test_held_out_grasps_neither_train_tune_nor_choose(early):
    sig, success, result = early
    hold = result.split.holdout
    other_sig, other_success = sig.copy(), success.copy()
    rng = np.random.default_rng(5)
    other_sig[hold] = rng.normal(0, 1, other_sig[hold].shape)  # anything at all
    other_success[hold] = rng.permutation(other_success[hold])
    again = run_protocol(other_sig, other_success, CFG)
    assert again.recommended == result.recommended
    dev = result.split.train
    for a, b in zip(result.rows, again.rows, strict=True):
        assert a.policy == b.policy and a.cutoffs == b.cutoffs and a.cv == b.cv
        np.testing.assert_array_equal(result.probabilities[a.n][dev], again.probabilities[a.n][dev])


def test_a_signature_without_information_recommends_never_aborting():
    sig, success = early_signal(K=300, seed=2)
    shuffled = np.random.default_rng(0).permutation(success)
    result = run_protocol(sig, shuffled, CFG)
    assert result.recommended_row.policy == "never"
    for row in result.rows:
        if row.policy == "never":
            assert row.holdout.tau == pytest.approx(result.baseline_tau_holdout)


def test_pooled_tau_is_eq_2_of_eq_5():
    rng = np.random.default_rng(3)
    p = rng.random((200, 6))
    success = rng.random(200) < 0.4
    cut = np.full(6, 0.2)
    slices, wins = attempt_outcomes(p, success, cut)
    ev = evaluate_cutoffs(p, success, cut, 0.3, 0)
    assert pooled_tau(slices, wins, 1 / 6, 0.3) == pytest.approx(ev.tau)
    never = cross_validate("never", p, success, np.arange(200) % 4, 1 / 6, 0.3)
    assert never.tau == pytest.approx(baseline_expected_time(success, 1.0, 0.3))


def test_pure_noise_rarely_recommends_aborting():
    """p independent of the outcome: aborting only loses successes, whatever the sample
    suggests. The guard is statistical; over 20 seeded data sets at most 2 may slip."""
    slipped = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        p = rng.random((200, 6))
        success = rng.random(200) < 0.4
        c = choose(p, success, np.arange(200) % 4, 1 / 6, 0.3, seed=seed)
        slipped += c.policy != "never"
        if c.policy == "never":
            assert not c.cutoffs.any()
    assert slipped <= 2


def test_policy_file_names_its_models_and_refuses_others(early, tmp_path):
    sig, success, result = early
    ids = np.arange(len(success))
    save_replay(tmp_path, result, np.array(["s"] * len(ids)), ids, success, LAYOUT)
    text = (tmp_path / "cutoffs.json").read_text()
    doc = json.loads(text)
    assert doc["recommended"]["n"] == result.recommended
    assert "Infinity" not in (tmp_path / "table.json").read_text()
    json.loads((tmp_path / "table.json").read_text(), parse_constant=lambda c: 1 / 0)
    policy = load_policy(tmp_path)
    assert policy.layout == LAYOUT and set(policy.cutoffs) == {1, 2, 4, 8}
    np.testing.assert_allclose(
        policy.saved["models"].predict(sig, 4), result.models.predict(sig, 4)
    )
    other = tmp_path / "other"
    other.mkdir()
    (other / "models.pkl").write_bytes((tmp_path / "models.pkl").read_bytes() + b"x")
    (other / "cutoffs.json").write_text(text)
    with pytest.raises(DataError, match="other models"):
        load_policy(other / "cutoffs.json")
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps({"cutoffs": [0.1, 0.2]}))
    with pytest.raises(DataError, match="names no models"):
        load_policy(bare)


def test_infinite_tau_is_written_as_null_with_a_reason(early, tmp_path):
    sig, success, result = early
    result.rows[-1].holdout.tau = float("inf")
    ids = np.arange(len(success))
    save_replay(tmp_path, result, np.array(["s"] * len(ids)), ids, success, LAYOUT)
    table = json.loads((tmp_path / "table.json").read_text())
    assert table["rows"][-1]["tau_holdout"] is None
    assert table["null_values"]["rows[3].tau_holdout"].startswith("infinite")


def test_calibration_shrinks_an_uninformative_prefix_to_the_base_rate():
    """Before the signal's onset p should say "no idea": the base rate, not noise."""
    from grasplog.replay.models import AbortPointModels

    sig, success = early_signal(K=300, seed=4, onset=0.8)
    folds = np.arange(300) % 5
    kw = dict(n_samples=40, classifier="rvm", variance=0.99, features="state")
    spread = {}
    for calibrate in (False, True):
        m = AbortPointModels(**kw, calibrate=calibrate).fit(sig, success, [4], folds=folds)
        p = m.predict_out_of_fold(sig, 4, folds)[:, 1]  # t = T/2: nothing to see yet
        spread[calibrate] = np.abs(p - success.mean()).mean()
    assert spread[True] < 0.5 * spread[False] and spread[True] < 0.05
