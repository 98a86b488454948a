"""Tests of the threshold search on Eq. (2) with P_i from Eq. (5) (Sections V and VII)."""

import itertools

import numpy as np
import pytest
from grasplog.replay.chain import (
    abort_indices,
    baseline_expected_time,
    expected_time,
    improvement,
    transition_probabilities,
)
from grasplog.replay.synthetic import synthetic_grasps
from grasplog.replay.thresholds import (
    SearchResult,
    _abort_order,
    _coordinate_taus,
    _Objective,
    _pair_taus,
    objective,
    optimal_stopping_cutoffs,
    search,
    search_evolutionary,
    search_exact_coordinate,
    search_optimal_stopping,
)

N_LIST = [1, 2, 4, 8, 16]
R = 0.1


@pytest.fixture(scope="module")
def searches():
    """Both searches on K = 200 synthetic grasps for every n (computed once)."""
    out = {}
    for n in N_LIST:
        p, success = synthetic_grasps(200, n, np.random.default_rng(100 + n))
        evo = search_evolutionary(p, success, 1 / n, R, seed=0, maxiter=100)
        exact = search_exact_coordinate(p, success, 1 / n, R)
        out[n] = (p, success, evo, exact)
    return out


def _recomputed(p, success, cutoffs, n):
    return expected_time(transition_probabilities(p, success, cutoffs), 1 / n, R)


@pytest.mark.parametrize("n", N_LIST)
def test_exact_never_worse_than_evolutionary_or_baseline(searches, n):
    p, success, evo, exact = searches[n]
    baseline = baseline_expected_time(success, 1.0, R)
    assert exact.tau <= evo.tau + 1e-12
    assert exact.tau <= baseline + 1e-12
    assert improvement(baseline, exact.tau) >= 0
    if n >= 4:
        assert exact.tau < baseline  # informative signals: early abort pays off


@pytest.mark.parametrize("n", N_LIST)
def test_returned_tau_is_eq2_of_eq5(searches, n):
    p, success, evo, exact = searches[n]
    for result in (evo, exact):
        assert isinstance(result, SearchResult)
        assert result.cutoffs.shape == (n,) and result.P.shape == (n,)
        assert result.tau == _recomputed(p, success, result.cutoffs, n)
        np.testing.assert_array_equal(
            result.P, transition_probabilities(p, success, result.cutoffs)
        )
        assert result.evaluations > 0 and np.isfinite(result.seconds)
    assert (evo.method, exact.method) == ("evolutionary", "exact")
    assert ((evo.cutoffs >= 0) & (evo.cutoffs <= 1)).all()


def test_n1_best_cut_is_zero_and_equals_baseline(searches):
    # With one abort point at t_1 = T aborting saves nothing, so the best cut is 0.
    p, success, _, exact = searches[1]
    assert exact.tau == pytest.approx(baseline_expected_time(success, 1.0, R), rel=1e-12)
    assert exact.cutoffs.tolist() == [0.0]


def test_exact_is_the_global_optimum_for_two_abort_points():
    # For n = 2 the pair move searches the full product of candidate sets.
    for seed in range(3):
        p, success = synthetic_grasps(30, 2, np.random.default_rng(seed))
        exact = search_exact_coordinate(p, success, 0.5, R)
        grid = _full_grid(p)
        assert exact.tau == pytest.approx(objective(p, success, grid, 0.5, R).min(), rel=1e-12)


def test_exact_matches_brute_force_on_small_n3_cases():
    # Not guaranteed in general (the problem is combinatorial), but true on these cases.
    for seed in range(3):
        p, success = synthetic_grasps(20, 3, np.random.default_rng(seed))
        exact = search_exact_coordinate(p, success, 1 / 3, R)
        best = objective(p, success, _full_grid(p), 1 / 3, R).min()
        assert exact.tau == pytest.approx(best, rel=1e-12)


def _full_grid(p):
    cands = [np.concatenate(([0.0], np.unique(p[:, i]))) for i in range(p.shape[1])]
    return np.array(list(itertools.product(*cands)))


def test_fast_coordinate_tables_equal_the_canonical_objective():
    rng = np.random.default_rng(5)
    p, success = synthetic_grasps(30, 4, rng)
    p = np.round(p, 1)  # ties between grasps
    f = _Objective(p, success, 0.25, 0.3)
    x = np.array([0.2, 0.1, 0.4, 0.3])
    order = _abort_order(f, x)
    for i in range(4):
        cand, taus = _coordinate_taus(f, order, i)
        trial = np.repeat(x[None], cand.size, axis=0)
        trial[:, i] = cand
        np.testing.assert_allclose(taus, f(trial), rtol=1e-12)
        for j in range(i + 1, 4):
            cand_i, cand_j, taus = _pair_taus(f, order, i, j)
            a, b = np.meshgrid(cand_i, cand_j, indexing="ij")
            trial = np.repeat(x[None], a.size, axis=0)
            trial[:, i], trial[:, j] = a.ravel(), b.ravel()
            np.testing.assert_allclose(taus, f(trial).reshape(a.shape), rtol=1e-12)


def test_exact_never_worse_than_its_starts(searches):
    p, success, evo, _ = searches[8]
    stopping = search_optimal_stopping(p, success, 1 / 8, R)
    plain = search_exact_coordinate(p, success, 1 / 8, R, pair_window=0, centre=False)
    seeded = search_exact_coordinate(p, success, 1 / 8, R, init=evo.cutoffs)
    assert plain.tau <= stopping.tau + 1e-12
    assert seeded.tau <= min(evo.tau, stopping.tau) + 1e-12


def test_centring_keeps_tau_and_adds_margin(searches):
    p, success, _, exact = searches[16]
    raw = search_exact_coordinate(p, success, 1 / 16, R, centre=False)
    assert exact.tau == pytest.approx(raw.tau, rel=1e-12)
    first = abort_indices(p, exact.cutoffs)
    for i in range(16):  # no grasp that reaches S_i sits exactly on a centred cut-off
        if exact.cutoffs[i] > 0:
            assert not np.isin(exact.cutoffs[i], p[first >= i, i])


def test_determinism(searches):
    p, success, evo, exact = searches[4]
    again = search_evolutionary(p, success, 0.25, R, seed=0, maxiter=100)
    np.testing.assert_array_equal(again.cutoffs, evo.cutoffs)
    assert again.tau == evo.tau
    np.testing.assert_array_equal(
        search_exact_coordinate(p, success, 0.25, R).cutoffs, exact.cutoffs
    )


def test_optimal_stopping_family():
    # pi_i = (T - t_i) / (tau + R): n = 4, T = 1, tau = 2, R = 0 -> 0.375, 0.25, 0.125, 0.
    np.testing.assert_allclose(optimal_stopping_cutoffs(4, 1.0, 2.0), [0.375, 0.25, 0.125, 0])
    # Clipped to [0, 1]; inf -> never abort; vectorised over tau.
    family = optimal_stopping_cutoffs(4, 1.0, [0.5, np.inf], 0.25)
    np.testing.assert_allclose(family, [[1.0, 2 / 3, 1 / 3, 0.0], [0.0, 0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="positive"):
        optimal_stopping_cutoffs(4, 1.0, -1.0, 0.5)


def test_search_optimal_stopping(searches):
    p, success, _, exact = searches[16]
    result = search_optimal_stopping(p, success, 1 / 16, R)
    assert result.method == "stopping"
    assert result.cutoffs[-1] == 0.0  # (T - t_n) = 0
    assert np.all(np.diff(result.cutoffs) <= 1e-15)  # decreasing along the grasp
    assert result.tau <= baseline_expected_time(success, 1.0, R) + 1e-12
    assert exact.tau <= result.tau + 1e-12
    assert result.tau == _recomputed(p, success, result.cutoffs, 16)


def test_search_dispatch(searches):
    p, success, evo, exact = searches[2]
    assert search(p, success, 0.5, R).tau == exact.tau
    assert search(p, success, 0.5, R, method="evolutionary", seed=0, maxiter=100).tau == evo.tau
    assert search(p, success, 0.5, R, method="stopping").method == "stopping"
    with pytest.raises(ValueError, match="unknown method"):
        search(p, success, 0.5, R, method="ga")


def test_all_successes_need_no_abort():
    p = np.full((5, 3), 0.9)
    result = search_exact_coordinate(p, np.ones(5, bool), 1 / 3)
    assert result.tau == pytest.approx(1.0)
    assert result.cutoffs.tolist() == [0.0, 0.0, 0.0]


P_OK = np.full((4, 2), 0.5)
S_OK = np.array([True, False, True, False])


@pytest.mark.parametrize("method", ["exact", "evolutionary", "stopping"])
@pytest.mark.parametrize(
    ("p", "success", "match"),
    [
        (np.full(4, 0.5), S_OK, "2-D"),
        (P_OK, S_OK[:3], "success must have shape"),
        (P_OK + 1.0, S_OK, r"\[0, 1\]"),
        (np.where(np.eye(4, 2) > 0, np.nan, P_OK), S_OK, "NaN"),
        (P_OK, np.zeros(4, bool), "no successful grasp"),
    ],
)
def test_degenerate_inputs(method, p, success, match):
    with pytest.raises(ValueError, match=match):
        search(
            p, success, 0.5, method=method, **({"maxiter": 2} if method == "evolutionary" else {})
        )


def test_wrong_length_cutoffs():
    with pytest.raises(ValueError, match="shape"):
        search_exact_coordinate(P_OK, S_OK, 0.5, init=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="shape"):
        search_evolutionary(P_OK, S_OK, 0.5, x0=[0.1], maxiter=2)
    with pytest.raises(ValueError, match="cutoffs must have shape"):
        objective(P_OK, S_OK, [0.1], 0.5)
    with pytest.raises(ValueError, match="dt"):
        search_exact_coordinate(P_OK, S_OK, 0.0)


def test_evolutionary_never_ends_worse_than_never_aborting():
    """With many abort points nearly every random member aborts every grasp (tau = inf):
    the search must still return something at least as good as never aborting."""
    rng = np.random.default_rng(4)
    p = rng.random((120, 16)) * 0.2 + 0.8 * (rng.random((120, 1)) < 0.5)
    success = rng.random(120) < 0.4
    res = search_evolutionary(p, success, 1 / 16, 0.0, seed=1, maxiter=3, popsize=2)
    never = objective(p, success, np.zeros(16), 1 / 16)
    assert np.isfinite(res.tau) and res.tau <= never


def test_min_support_keeps_aborts_backed_by_enough_grasps():
    rng = np.random.default_rng(2)
    p = rng.random((300, 4))
    success = rng.random(300) < (0.2 + 0.6 * p[:, 2])
    res = search_exact_coordinate(p, success, 0.25, 0.0, min_support=10)
    first = abort_indices(p, res.cutoffs)
    counts = np.bincount(first, minlength=5)[:4]
    assert all(c == 0 or c >= 10 for c in counts)
    assert res.tau <= objective(p, success, np.zeros(4), 0.25)
