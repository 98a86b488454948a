"""Section V protocol: models on prefixes, rule (1) re-application, splits, degenerate data."""

from __future__ import annotations

import json

import numpy as np
import pytest
from grasplog.replay.artifacts import load_models, read_thresholds, save_replay
from grasplog.replay.chain import abort_indices, baseline_expected_time
from grasplog.replay.config import ReplayConfig
from grasplog.replay.features import abort_point_features
from grasplog.replay.layout import Layout
from grasplog.replay.models import AbortPointModels, prefix_length
from grasplog.replay.protocol import evaluate_cutoffs, run_protocol, split_crossfit, split_grasps
from grasplog.schemas.ground.errors import ConfigError, DataError
from helpers import run_cli

LAYOUT = Layout(
    scene_version=2, grasp_duration=0.4, n_samples=40, channels=("m", "a", "b", "c", "d")
)


def synthetic_signatures(K=200, S=40, C=5, seed=0):
    """Signatures whose outcome shows more and more clearly over time (like real grasps)."""
    rng = np.random.default_rng(seed)
    success = rng.random(K) < 0.45
    t = np.linspace(0, 1, S)
    shape = np.where(success, 0.6, 1.0)[:, None, None] * t[None, :, None] ** 2
    sig = shape + rng.normal(0, 0.15, (K, S, C)) * t[None, :, None] + rng.normal(0, 0.01, (K, S, C))
    return sig, success


def test_prefix_lengths_follow_abort_points():
    assert [prefix_length(i, 4, 40) for i in range(1, 5)] == [10, 20, 30, 40]
    assert prefix_length(1, 64, 40) == 1  # never empty
    sig = np.arange(2 * 6 * 3).reshape(2, 6, 3)
    prefix = abort_point_features(sig[:, :2, :], "prefix", rate=100.0)
    np.testing.assert_array_equal(prefix, sig[:, :2, :].reshape(2, 6))


@pytest.mark.parametrize("features", ["prefix", "state"])
def test_reapplying_cutoffs_gives_the_same_decisions_as_running_the_models_live(features):
    """Eq. (5) on the probability matrix == evaluating M_i on each prefix as it unfolds."""
    sig, success = synthetic_signatures()
    models = AbortPointModels(
        n_samples=sig.shape[1], classifier="logistic", variance=0.95, features=features
    )
    folds = np.arange(100) % 3
    models.fit(sig[:100], success[:100], [4], folds=folds)
    cutoffs = np.array([0.2, 0.35, 0.5, 0.5])
    p = models.predict(sig[100:], 4)
    offline = abort_indices(p, cutoffs)
    for k, g in enumerate(sig[100:]):
        live = 4
        for i, L in enumerate(models.lengths(4)):  # the grasp unfolds; stop at first abort
            p_i = models.predict_abort_point(g[None, :L, :])[0]
            assert abs(p_i - p[k, i]) <= 1e-12  # one code path (BLAS may differ by an ulp)
            if p_i < cutoffs[i]:
                live = i
                break
        assert offline[k] == live


def test_cross_fitted_p_of_a_grasp_ignores_its_own_label():
    sig, success = synthetic_signatures(K=150)
    folds = np.arange(150) % 5
    kw = dict(
        n_samples=sig.shape[1], classifier="rvm", variance=0.99, features="state", calibrate=True
    )
    a = AbortPointModels(**kw).fit(sig, success, [4], folds=folds, workers=1)
    flipped = success.copy()
    flipped[7] = not flipped[7]
    b = AbortPointModels(**kw).fit(sig, flipped, [4], folds=folds, workers=2)
    pa = a.predict_out_of_fold(sig, 4, folds)
    pb = b.predict_out_of_fold(sig, 4, folds)
    np.testing.assert_array_equal(pa[7], pb[7])  # its own fold's model never saw it
    assert not np.array_equal(pa[folds != folds[7]], pb[folds != folds[7]])  # others did


def test_parallel_fits_equal_serial_fits():
    sig, success = synthetic_signatures(K=120)
    folds = np.arange(120) % 4
    kw = dict(n_samples=sig.shape[1], classifier="rvm", variance=0.99, features="state")
    serial = AbortPointModels(**kw).fit(sig, success, [2], folds=folds, workers=1)
    parallel = AbortPointModels(**kw).fit(sig, success, [2], folds=folds, workers=2)
    np.testing.assert_array_equal(serial.predict(sig, 2), parallel.predict(sig, 2))


def test_split_is_disjoint_stratified_and_seeded():
    success = np.arange(400) % 3 == 0
    a = split_grasps(success, (0.5, 0.25, 0.25), seed=1)
    b = split_grasps(success, (0.5, 0.25, 0.25), seed=1)
    parts = [set(a.train), set(a.tune), set(a.holdout)]
    assert not (parts[0] & parts[1] or parts[0] & parts[2] or parts[1] & parts[2])
    assert set().union(*parts) == set(range(400))
    np.testing.assert_array_equal(a.train, b.train)
    assert abs(success[a.train].mean() - success.mean()) < 0.02
    c = split_grasps(success, (0.5, 0.25, 0.25), seed=2)
    assert not np.array_equal(a.train, c.train)


def test_crossfit_split_is_disjoint_stratified_balanced_and_seeded():
    success = np.arange(400) % 3 == 0
    a = split_crossfit(success, 0.25, 5, seed=1)
    assert not set(a.train) & set(a.holdout)
    assert set(a.train) | set(a.holdout) == set(range(400))
    assert len(a.holdout) == 100 and len(a.folds) == len(a.train)
    for f in range(5):
        s = success[a.train[a.folds == f]]
        assert abs(s.mean() - success[a.train].mean()) < 0.02 and 58 <= len(s) <= 62
    b = split_crossfit(success, 0.25, 5, seed=1)
    np.testing.assert_array_equal(a.folds, b.folds)
    assert not np.array_equal(a.holdout, split_crossfit(success, 0.25, 5, seed=2).holdout)


def test_too_few_grasps_for_the_folds_names_the_folds_that_fit():
    """12 successes in 40 grasps: 5 folds need 10 of each outside the held-out part; the
    error says how many folds these grasps allow (its CLI form: use --folds N)."""
    from grasplog.cli import flag_of

    success = np.arange(40) % 10 < 3
    with pytest.raises(DataError, match="too few grasps for 5-fold") as e:
        split_crossfit(success, 0.25, 5, seed=1)
    fits = e.value.use["folds"]
    assert fits >= 2 and str(e.value).endswith(f"set folds={fits}")
    assert e.value.remedy(flag_of) == f"; use --folds {fits}"
    split_crossfit(success, 0.25, fits, seed=1)  # the folds it names do fit
    with pytest.raises(DataError, match="too few grasps for 5-fold") as e:
        split_crossfit(np.arange(40) % 20 == 0, 0.25, 5, seed=1)  # 2 successes: no folds fit
    assert not e.value.use and "fewer folds" not in str(e.value)


@pytest.fixture(scope="module")
def replayed():
    sig, success = synthetic_signatures(K=240)
    cfg = ReplayConfig(
        abort_points=(1, 2, 4, 8), classifier="rvm", bootstrap=200, seed=3, protocol="paper"
    )
    return sig, success, cfg, run_protocol(sig, success, cfg)


def test_protocol_never_uses_training_grasps_to_tune_or_test(replayed):
    _, _, _, result = replayed
    s = result.split
    assert not set(s.train) & (set(s.tune) | set(s.holdout))
    assert not set(s.tune) & set(s.holdout)


def test_protocol_table_is_consistent(replayed):
    sig, success, cfg, result = replayed
    rows = {r.n: r for r in result.rows}
    tune = result.split.tune
    assert rows[1].tuned.tau == pytest.approx(baseline_expected_time(success[tune]))
    for r in result.rows:
        assert r.tuned.tau <= rows[1].tuned.tau + 1e-12  # aborting never hurts on the tuning set
        lo, hi = r.tuned.tau_ci
        assert lo <= r.tuned.tau <= hi
        assert r.tau_monte_carlo == pytest.approx(r.tuned.tau, rel=0.05)  # chain vs Eq. 2
        again = evaluate_cutoffs(
            result.probabilities[r.n][tune], success[tune], np.array(r.cutoffs), 0.0, 0
        )
        assert again.tau == pytest.approx(r.tuned.tau)
    # the outcome shows late, so more abort points help on this data
    assert rows[8].tuned.tau < rows[1].tuned.tau


def test_artifacts_round_trip_and_thresholds_file(replayed, tmp_path):
    sig, success, cfg, result = replayed
    ids = np.arange(len(success))
    save_replay(tmp_path, result, np.array(["s"] * len(ids)), ids, success, LAYOUT)
    saved = load_models(tmp_path)
    assert len(saved["split"]["train"]) == len(result.split.train)
    cutoffs, cost, _ = read_thresholds(tmp_path / "cutoffs.json")
    assert set(cutoffs) == {1, 2, 4, 8} and cost == 0.0
    table = json.loads((tmp_path / "table.json").read_text())
    assert [r["n"] for r in table["rows"]] == [1, 2, 4, 8]
    import polars as pl

    probs = pl.read_parquet(tmp_path / "probabilities.parquet")
    assert probs.height == len(ids) * (1 + 2 + 4 + 8)
    stops = probs.filter(pl.col("aborted") | pl.col("rejected"))
    assert stops.group_by("grasp_id", "n").len()["len"].max() == 1
    assert not probs.filter(pl.col("aborted") & (pl.col("abort_point") == pl.col("n"))).height
    p8 = saved["models"].predict(sig, 8)
    np.testing.assert_allclose(p8, result.probabilities[8])


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ({"cutoffs": [0.1, 2.0]}, r"must lie in \[0, 1\]"),
        ({"cutoffs": {"3": [0.1, 0.2]}}, "must be a list of 3 numbers"),
        ({"nothing": 1}, "expected"),
    ],
)
def test_bad_thresholds_files(tmp_path, doc, match):
    path = tmp_path / "t.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(DataError, match=match):
        read_thresholds(path)


def test_degenerate_data_gets_clear_errors():
    sig, success = synthetic_signatures(K=60)
    cfg = ReplayConfig(abort_points=(1, 2), classifier="logistic", bootstrap=0)
    with pytest.raises(DataError, match="every grasp failed"):
        run_protocol(sig, np.zeros(60, bool), cfg)
    with pytest.raises(DataError, match="too few grasps"):
        run_protocol(sig[:12], success[:12], cfg)
    bad = sig.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        run_protocol(bad, success, cfg)
    with pytest.raises(DataError, match="abort points need at least"):
        run_protocol(sig, success, ReplayConfig(abort_points=(64,), classifier="logistic"))
    with pytest.raises(ConfigError, match="^split needs"):
        ReplayConfig(split=(0.5, 0.6, 0.1))
    for bad in (float("nan"), float("inf"), -1.0):
        with pytest.raises(ConfigError, match="^abort_cost must"):
            ReplayConfig(abort_cost=bad)
    with pytest.raises(ConfigError, match="^bootstrap must"):
        ReplayConfig(bootstrap=-5)
    with pytest.raises(DataError, match="cross-fitting"):
        run_protocol(sig[:20], success[:20], ReplayConfig(abort_points=(1, 2)))


def test_cli_replay_on_too_small_a_session_is_a_one_line_error(tiny_session):
    out = run_cli("replay", str(tiny_session), "--abort-points", "1,2")
    assert out.returncode != 0
    assert out.stderr.strip().startswith("grasplog: error: too few grasps")
    assert len(out.stderr.strip().splitlines()) == 1


def test_vision_labels_replace_simulator_truth(tiny_session, tmp_path):
    """--labels vision reads the vision table; without it, a one-line error says what to run."""
    import shutil

    import polars as pl
    from grasplog.analytics.vision.files import vision_success
    from grasplog.schemas.recording.reader import read_session

    out = run_cli("replay", str(tiny_session), "--labels", "vision")
    assert out.returncode != 0 and "grasplog vision" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    copy = tmp_path / "s"
    shutil.copytree(tiny_session, copy)
    res = run_cli("vision", str(copy), "-q", "--workers", "1")
    assert res.returncode == 0, res.stderr
    data = read_session(copy)
    table = pl.read_parquet(copy / "derived" / "vision" / "grasps.parquet")
    counts = dict(zip(table["grasp_id"].to_list(), table["count"].to_list(), strict=True))
    labels = vision_success([copy], data.session_ids, data.grasp_ids)
    assert labels.tolist() == [counts[int(g)] == 1 for g in data.grasp_ids]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--abort-cost", "nan"], "--abort-cost must be a finite number"),
        (["--abort-cost", "inf"], "--abort-cost must be a finite number"),
        (["--bootstrap", "-5"], "--bootstrap must be >= 0"),
        (["--split", "0.5,0.5,0"], "--split belongs to the paper's protocol"),
        (["--split", "0.5,0.5,0"], "cross-validation); add --protocol paper"),
        (["--thresholds", "nowhere.json"], "no such replay run"),
    ],
)
def test_cli_replay_bad_options_are_one_line_errors(tiny_session, args, match):
    out = run_cli("replay", str(tiny_session), *args)
    assert out.returncode != 0
    err = out.stderr.strip()
    assert err.startswith("grasplog: error:") and match in err, err
    assert len(err.splitlines()) == 1


def test_the_same_session_twice_is_refused(tiny_session, tmp_path):
    import shutil

    out = run_cli("replay", str(tiny_session), str(tiny_session))
    assert out.returncode != 0 and "given twice" in out.stderr
    copy = tmp_path / "copy"
    shutil.copytree(tiny_session, copy)
    out = run_cli("replay", str(tiny_session), str(copy))
    assert out.returncode != 0 and "same session" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_paper_protocol_is_the_papers_procedure(replayed):
    """--protocol paper: one raw-prefix PCA + RVM per abort point on the train split, the
    exact search on the tune split; rebuilt here from those pieces, the table is the same."""
    from grasplog.replay.thresholds import search

    sig, success, cfg, result = replayed
    s = result.split
    models = AbortPointModels(n_samples=sig.shape[1], classifier="rvm", variance=0.95)
    models.fit(sig[s.train], success[s.train], cfg.abort_points)
    for row in result.rows:
        p = models.predict(sig, row.n)
        np.testing.assert_array_equal(p, result.probabilities[row.n])
        res = search(p[s.tune], success[s.tune], 1.0 / row.n, 0.0, method="exact")
        assert row.cutoffs == [float(c) for c in res.cutoffs]
        assert row.tuned.tau == pytest.approx(res.tau)


def test_split_and_search_belong_to_the_paper_protocol():
    """Not given, they are the paper's; given with crossfit, a ConfigError names the first."""
    from grasplog.replay.config import PAPER_SEARCH, PAPER_SPLIT

    for protocol in ("crossfit", "paper"):
        cfg = ReplayConfig(protocol=protocol)
        assert (cfg.split, cfg.search) == (PAPER_SPLIT, PAPER_SEARCH)
    assert ReplayConfig(protocol="paper", split=(0.6, 0.2, 0.2)).split == (0.6, 0.2, 0.2)
    with pytest.raises(ConfigError, match="^search belongs to the paper's protocol") as e:
        ReplayConfig(search="stopping")
    assert e.value.option == "search"
    with pytest.raises(ConfigError, match="^split belongs"):
        ReplayConfig(split=(0.5, 0.25, 0.25), search="exact")


def test_an_explicit_abort_cost_of_zero_overrides_the_policys_own(tiny_session, tmp_path):
    """``replay --thresholds P --abort-cost 0`` evaluates with R = 0, not with P's R; without
    the flag, P's own R is used."""
    from grasplog.replay.layout import layout_of
    from grasplog.schemas.recording.reader import read_session

    from grasplog.api import apply_policy

    data = read_session(tiny_session)
    K, S, C = 120, data.signature.shape[1], data.signature.shape[2]
    rng = np.random.default_rng(0)
    success = rng.random(K) < 0.4
    sig = rng.normal(0, 1, (K, S, C)) + success[:, None, None]
    cfg = ReplayConfig(abort_points=(1, 2), abort_cost=0.5, bootstrap=0, workers=1)
    result = run_protocol(sig, success, cfg)
    policy = tmp_path / "p"
    save_replay(policy, result, np.array(["other"] * K), np.arange(K), success, layout_of(data))
    zero = run_cli(
        "replay", str(tiny_session), "--thresholds", str(policy), "--bootstrap", "0",
        "--abort-cost", "0",
    )  # fmt: skip
    assert zero.returncode == 0, zero.stderr
    assert "(R = 0.0 T)" in zero.stdout, zero.stdout
    own = apply_policy(tiny_session, policy, bootstrap=0, workers=1)  # what no flag passes
    assert own.reapplied.abort_cost == 0.5
