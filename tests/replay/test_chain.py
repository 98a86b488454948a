"""Tests of the Markov chain of early abort (Proposition 1 / Eq. 2, Eq. 5, Fig. 5)."""

import numpy as np
import pytest
from grasplog.replay import chain
from grasplog.replay.chain import (
    abort_indices,
    abort_points,
    baseline_expected_time,
    expected_time,
    improvement,
    measured_time_to_success,
    reach_counts,
    simulate_chain,
    transition_probabilities,
)
from grasplog.replay.synthetic import synthetic_grasps

# --------------------------------------------------------------------------- Eq. (2)


def test_expected_time_n1_by_hand():
    # n = 1, P = 0.5, dt = T = 1: tau = 1 / 0.5 = 2; with R = 0.2 add 0.2 * 0.5 / 0.5.
    assert expected_time([0.5], 1.0) == pytest.approx(2.0)
    assert expected_time([0.5], 1.0, 0.2) == pytest.approx(2.2)


def test_expected_time_n2_by_hand():
    # n = 2, P = (0.5, 0.8), dt = 0.5, R = 0.1: prod P = 0.4,
    # dt * (1 + 0.5) / 0.4 = 1.875 and R * 0.6 / 0.4 = 0.15, tau = 2.025.
    # First-step check: tau2 = 0.2 (R + tau0), tau1 = 0.5 (dt + tau2) + 0.5 (R + tau0),
    # tau0 = dt + tau1 -> 0.4 tau0 = 0.81 -> tau0 = 2.025.
    assert expected_time([0.5, 0.8], 0.5, 0.1) == pytest.approx(2.025)


def test_expected_time_n3_by_hand():
    # n = 3, P = (0.9, 0.5, 0.8), dt = 1/3, R = 0.3: running products 0.9, 0.45, 0.36;
    # dt * (1 + 0.9 + 0.45) / 0.36 = 2.35 / 1.08 = 235/108,
    # R * (1 - 0.36) / 0.36 = 0.192 / 0.36 = 8/15; tau = 235/108 + 8/15 = 1463/540.
    assert expected_time([0.9, 0.5, 0.8], 1 / 3, 0.3) == pytest.approx(1463 / 540)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 10])
def test_expected_time_matches_recursion_of_the_proof(n):
    rng = np.random.default_rng(n)
    P = rng.uniform(0.3, 1.0, size=n)
    dt, R = 1.0 / n, 0.4
    tau = expected_time(P, dt, R)
    if n == 1:
        expected = dt / P[0] + R * (1 - P[0]) / P[0]  # Eq. (4)
    else:
        # Fig. 7: the first n-1 abort points form a macro state O* with cost tau*.
        tau_star = expected_time(P[:-1], dt, R) + dt
        expected = tau_star / P[-1] + R * (1 - P[-1]) / P[-1]
    assert tau == pytest.approx(expected, rel=1e-12)


def test_expected_time_vectorised_over_leading_axes():
    rng = np.random.default_rng(0)
    P = rng.uniform(0.2, 1.0, size=(3, 4, 5))
    P[1, 2, 3] = 0.0
    tau = expected_time(P, 0.2, 0.3)
    assert tau.shape == (3, 4)
    for idx in np.ndindex(3, 4):
        assert tau[idx] == expected_time(P[idx], 0.2, 0.3)
    assert np.isinf(tau[1, 2])


def test_expected_time_infinite_when_a_transition_is_zero():
    assert expected_time([0.9, 0.0, 0.5], 1 / 3, 0.1) == np.inf
    assert expected_time([0.0], 1.0) == np.inf


def test_n1_identity_tau_is_T_over_f():
    rng = np.random.default_rng(1)
    p, success = synthetic_grasps(500, 1, rng)
    f = success.mean()
    P = transition_probabilities(p, success, [0.0])
    assert P[0] == pytest.approx(f)
    for T in (1.0, 3.5):
        assert expected_time(P, T) == pytest.approx(T / f)
        assert baseline_expected_time(success, T=T) == pytest.approx(T / f)
    assert baseline_expected_time(success, 2.0, 0.5) == pytest.approx((2 + 0.5 * (1 - f)) / f)
    assert baseline_expected_time(np.zeros(4, bool)) == np.inf


@pytest.mark.parametrize(
    ("P", "R"), [([0.6], 0.0), ([0.9, 0.7], 0.25), ([0.95, 0.9, 0.8, 0.7, 0.9], 0.1)]
)
def test_simulate_chain_agrees_with_eq2(P, R):
    dt = 1.0 / len(P)
    mean, sem = simulate_chain(P, dt, R, n_trials=100_000, rng=np.random.default_rng(7))
    assert abs(mean - expected_time(P, dt, R)) < 4 * sem


def test_simulate_chain_blocks_and_determinism(monkeypatch):
    P, dt, R = [0.8, 0.9, 0.7], 1 / 3, 0.2
    a = simulate_chain(P, dt, R, 5000, rng=3)
    assert a == simulate_chain(P, dt, R, 5000, rng=3)
    monkeypatch.setattr(chain, "_SIMULATION_ELEMENTS", 30)  # blocks of 10 trials
    mean, sem = simulate_chain(P, dt, R, 5000, rng=4)
    assert abs(mean - expected_time(P, dt, R)) < 4 * sem
    assert simulate_chain([0.5, 0.0], 0.5, 0.0, 10).mean == np.inf


# --------------------------------------------------------------------------- Eq. (5)

# Hand-made K = 6, n = 3, cut-offs (0.5, 0.4, 0.5); abort where p_i < pi_i.
HAND_P = np.array(
    [
        [0.9, 0.8, 0.9],  # k0 success: never aborted, a success -> reaches S
        [0.2, 0.9, 0.9],  # k1 success: 0.2 < 0.5 -> aborted at t_1
        [0.6, 0.3, 0.7],  # k2 failure: 0.3 < 0.4 -> aborted at t_2
        [0.7, 0.6, 0.4],  # k3 success: 0.4 < 0.5 -> aborted at t_3
        [0.5, 0.5, 0.5],  # k4 failure: p == pi continues; runs to the end, fails
        [0.8, 0.7, 0.6],  # k5 failure: runs to the end, fails
    ]
)
HAND_SUCCESS = np.array([True, True, False, True, False, False])
HAND_CUTOFFS = np.array([0.5, 0.4, 0.5])


def test_eq5_by_hand():
    # First aborts (0-based, 3 = never): k0 3, k1 0, k2 1, k3 2, k4 3, k5 3.
    assert abort_indices(HAND_P, HAND_CUTOFFS).tolist() == [3, 0, 1, 2, 3, 3]
    # Reach S_1 all 6; S_2 all but k1 = 5; S_3 k0, k3, k4, k5 = 4; S only k0 = 1.
    assert reach_counts(HAND_P, HAND_SUCCESS, HAND_CUTOFFS).tolist() == [6, 5, 4, 1]
    P = transition_probabilities(HAND_P, HAND_SUCCESS, HAND_CUTOFFS)
    np.testing.assert_allclose(P, [5 / 6, 4 / 5, 1 / 4])
    # tau = dt * (6 + 5 + 4) / 1 with dt = 1/3 and R = 0: 5.
    assert expected_time(P, 1 / 3) == pytest.approx(5.0)


def test_eq5_nobody_reaches_gives_zero_and_infinite_tau():
    counts = reach_counts(HAND_P, HAND_SUCCESS, [1.0, 0.0, 0.0])
    assert counts.tolist() == [6, 0, 0, 0]
    P = transition_probabilities(HAND_P, HAND_SUCCESS, [1.0, 0.0, 0.0])
    assert P.tolist() == [0.0, 0.0, 0.0]
    assert expected_time(P, 1 / 3) == np.inf


def test_zero_cutoffs_never_abort():
    assert abort_indices(HAND_P, np.zeros(3)).tolist() == [3] * 6
    assert reach_counts(HAND_P, HAND_SUCCESS, np.zeros(3)).tolist() == [6, 6, 6, 3]


@pytest.mark.parametrize("chunk", [None, 7])
def test_m_candidates_at_once_equal_single_calls(monkeypatch, chunk):
    if chunk is not None:
        monkeypatch.setattr(chain, "_CHUNK_ELEMENTS", chunk)  # force many chunks
    rng = np.random.default_rng(2)
    p, success = synthetic_grasps(40, 5, rng)
    cutoffs = rng.uniform(0.0, 0.6, size=(23, 5))
    first = abort_indices(p, cutoffs)
    counts = reach_counts(p, success, cutoffs)
    P = transition_probabilities(p, success, cutoffs)
    assert first.shape == (23, 40) and counts.shape == (23, 6) and P.shape == (23, 5)
    for m in range(23):
        np.testing.assert_array_equal(first[m], abort_indices(p, cutoffs[m]))
        np.testing.assert_array_equal(counts[m], reach_counts(p, success, cutoffs[m]))
        np.testing.assert_array_equal(P[m], transition_probabilities(p, success, cutoffs[m]))


# --------------------------------------------------------------------------- measured time


def test_measured_time_by_hand():
    # Attempts k1, k0, k2, k3, k0 with T = 1, R = 0.5 (t = 1/3, 2/3, 1):
    # episode 1: k1 aborted at t_1 (1/3 + 0.5), k0 succeeds (1)            -> 11/6;
    # episode 2: k2 at t_2 (2/3 + 0.5), k3 at t_3 (1 + 0.5), k0 succeeds (1) -> 11/3.
    order = [1, 0, 2, 3, 0]
    est = measured_time_to_success(HAND_P[order], HAND_SUCCESS[order], HAND_CUTOFFS, 1.0, 0.5)
    assert est.mean == pytest.approx(2.75)
    assert est.sem == pytest.approx(11 / 12)
    # Trailing attempts without a success are an unfinished episode, dropped.
    tail = [1, 0, 2, 3, 0, 4, 5]
    assert measured_time_to_success(
        HAND_P[tail], HAND_SUCCESS[tail], HAND_CUTOFFS, 1.0, 0.5
    ).mean == pytest.approx(2.75)
    none = measured_time_to_success(HAND_P[1:3], HAND_SUCCESS[1:3], HAND_CUTOFFS)
    assert none.mean == np.inf


def test_measured_time_equals_eq2_on_the_same_complete_episodes():
    rng = np.random.default_rng(3)
    p, success = synthetic_grasps(3000, 8, rng)
    cutoffs = np.linspace(0.3, 0.0, 8)
    last = np.flatnonzero((abort_indices(p, cutoffs) == 8) & success)[-1]
    p, success = p[: last + 1], success[: last + 1]
    tau = expected_time(transition_probabilities(p, success, cutoffs), 1 / 8, 0.3)
    est = measured_time_to_success(p, success, cutoffs, 1.0, 0.3)
    assert est.mean == pytest.approx(tau, rel=1e-12)


def test_measured_time_on_fresh_grasps_agrees_with_the_chain():
    # The chain is estimated on one set of grasps; a robot that actually aborts and retries
    # goes through another set drawn from the same process.
    rng = np.random.default_rng(4)
    n, R = 4, 0.2
    cutoffs = np.array([0.15, 0.25, 0.3, 0.0])
    p_a, s_a = synthetic_grasps(200_000, n, rng)
    p_b, s_b = synthetic_grasps(50_000, n, rng)
    tau = expected_time(transition_probabilities(p_a, s_a, cutoffs), 1 / n, R)
    est = measured_time_to_success(p_b, s_b, cutoffs, 1.0, R)
    assert abs(est.mean - tau) < 5 * est.sem
    assert tau < baseline_expected_time(s_a, 1.0, R)  # early abort helps here


# --------------------------------------------------------------------------- improvement


def test_improvement_table_one():
    assert improvement(2.17, 1.58) == pytest.approx(0.504, abs=1e-3)
    assert improvement(2.17, 2.12) == pytest.approx(0.043, abs=1e-3)
    assert improvement(2.17, 2.17) == 0.0
    assert improvement(4.34, 3.16, T=2.0) == pytest.approx(improvement(2.17, 1.58))
    np.testing.assert_allclose(improvement(2.17, [1.58, 2.17]), [0.5043, 0.0], atol=1e-4)
    assert np.isnan(improvement(1.0, 1.0))
    assert np.isnan(improvement(np.inf, 2.0))


def test_abort_points():
    np.testing.assert_allclose(abort_points(4, 2.0), [0.5, 1.0, 1.5, 2.0])
    with pytest.raises(ValueError, match="positive integer"):
        abort_points(0)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("p", "success", "cutoffs", "match"),
    [
        (np.ones(3), [True] * 3, [0.0], "2-D"),
        (HAND_P, HAND_SUCCESS[:5], HAND_CUTOFFS, "success must have shape"),
        (HAND_P * 2, HAND_SUCCESS, HAND_CUTOFFS, r"\[0, 1\]"),
        (np.where(HAND_P == 0.2, np.nan, HAND_P), HAND_SUCCESS, HAND_CUTOFFS, "NaN"),
        (HAND_P, HAND_SUCCESS, [0.5, 0.5], "cutoffs must have shape"),
        (HAND_P, HAND_SUCCESS, [0.5, np.nan, 0.5], "finite"),
        (HAND_P, [0, 1, 2, 0, 1, 0], HAND_CUTOFFS, "boolean"),
    ],
)
def test_degenerate_inputs(p, success, cutoffs, match):
    with pytest.raises(ValueError, match=match):
        transition_probabilities(p, success, cutoffs)


def test_expected_time_rejects_bad_arguments():
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        expected_time([1.2], 1.0)
    with pytest.raises(ValueError, match="dt"):
        expected_time([0.5], 0.0)
    with pytest.raises(ValueError, match="abort_cost"):
        expected_time([0.5], 1.0, -1.0)
    with pytest.raises(ValueError, match="n_trials"):
        simulate_chain([0.5], 1.0, 0.0, 1)
