"""The renewal over bin states: Prop. 1 on independent attempts, a simulated dependent chain."""

from __future__ import annotations

import numpy as np
import pytest
from grasplog.replay.chain import expected_time
from grasplog.replay.dependent import (
    BinGrasps,
    bin_state_tau,
    block_bootstrap,
    grasp_ends,
    outcome_probabilities,
    prop1_tau,
    renewal_tau,
    simulate_modulated,
)


def test_one_state_is_proposition_1():
    rng = np.random.default_rng(3)
    for n in (1, 4, 16):
        P = rng.uniform(0.5, 1.0, n)
        Q = np.ones((n + 1, 1, 1))
        for R in (0.0, 0.2):
            assert renewal_tau(P[None], Q, 1 / n, R) == pytest.approx(expected_time(P, 1 / n, R))


def test_states_that_do_not_depend_on_the_past_are_proposition_1_of_the_mixture():
    """Independent attempts whose success rate is drawn afresh each time (the next state
    does not depend on the outcome): Prop. 1 with the mixture's P_i."""
    P = np.array([[0.9, 0.5, 0.8], [0.6, 0.7, 0.3]])
    w = np.array([0.3, 0.7])
    Q = np.broadcast_to(w, (4, 2, 2))
    q = w @ outcome_probabilities(P)  # the mixture's outcome shares
    reach = 1 - np.concatenate([[0], np.cumsum(q[:-1])])
    mixed = reach[1:] / reach[:-1]
    assert renewal_tau(P, Q, 1 / 3, 0.1) == pytest.approx(expected_time(mixed, 1 / 3, 0.1))


def test_a_markov_modulated_chain_is_predicted_within_one_percent():
    """A bin that gets worse after every success and is refilled on failing twice in a
    row (a dependent chain): the renewal prediction against 200 000 simulated attempts;
    Prop. 1 of the state a fresh bin is in would be far off."""
    n = 4
    # states: 0 full bin, 1 after a success, 2 after a failure from state 1
    P = np.array([[0.9, 0.8, 0.7, 0.6], [0.8, 0.6, 0.6, 0.4], [0.7, 0.5, 0.5, 0.3]])
    S = len(P)
    Q = np.zeros((n + 1, S, S))
    Q[n, :, 1] = 1.0  # a success: the bin gets worse
    Q[:n, 0, 0] = 1.0  # a failure in a full bin: still full
    Q[:n, 1, 2] = 1.0  # a failure after a success
    Q[:n, 2, 0] = 1.0  # failing again: refilled
    dt, R = 1 / n, 0.2
    predicted = renewal_tau(P, Q, dt, R)
    measured = simulate_modulated(P, Q, dt, R, 200_000, seed=1)
    assert measured == pytest.approx(predicted, rel=0.01)
    assert abs(expected_time(P[0], dt, R) / measured - 1) > 0.15  # dependence matters here


def _bin_process(rng, K, n_markers, below, policy=None):
    """A synthetic sequential bin: success falls with the markers left, a success takes
    one marker out, a failure two; refilled below ``below``. ``policy(m)`` True aborts
    (at t_1, markers stay) with ``policy(m, win)``. Returns the grasps as recorded and the measured tau/T."""
    m, left, after, wins, cycle, c = n_markers, [], [], [], [], 0
    total, got = 0.0, 0
    for _ in range(K):
        f = 0.15 + 0.5 * (m / n_markers) ** 2
        win = rng.random() < f
        left.append(m)
        cycle.append(c)
        if policy is not None and policy(m, win):
            total += 0.5 + 0.1
            after.append(m)
        else:
            total += 1.0 if win else 1.1
            got += win
            m -= 1 if win else 2
            after.append(m)
        wins.append(win)
        if m < below:
            m, c = n_markers, c + 1
    return np.array(left), np.array(after), np.array(wins), np.array(cycle), total / got


def test_the_bin_state_prediction_follows_a_policy_that_changes_the_bin():
    """Recorded never-abort grasps of a synthetic sequential bin, a policy that aborts the
    failures of a thin bin at t_1 (so their markers stay and the bin is refilled less
    often): the renewal over markers left predicts the policy's live time within 1%;
    Prop. 1 from the same grasps, as if independent, does not."""
    rng = np.random.default_rng(5)
    N, below, n = 20, 8, 2
    left, after, wins, cycle, tau_never = _bin_process(rng, 60_000, N, below)
    abort = (left < 12) & ~wins  # the policy: p_1 below its cut-off

    def policy(m, win):
        return m < 12 and not win

    first = np.where(abort, 0, n)
    g = BinGrasps(grasp_ends(first, wins, n), left, after, cycle)
    predicted = bin_state_tau(g, n, 0.5, 0.1, N, lambda m: m < below)
    *_, measured = _bin_process(np.random.default_rng(6), 60_000, N, below, policy)
    assert predicted == pytest.approx(measured, rel=0.01)
    never = BinGrasps(grasp_ends(np.full(len(left), n), wins, n), left, after, cycle)
    assert bin_state_tau(never, n, 0.5, 0.1, N, lambda m: m < below) == pytest.approx(
        tau_never, rel=0.01
    )
    assert abs(prop1_tau(g.end, n, 0.5, 0.1) / measured - 1) > 0.05
    tau, (lo, hi) = block_bootstrap(
        BinGrasps(*(a[:3000] for a in g)),
        lambda x: bin_state_tau(x, n, 0.5, 0.1, N, lambda m: m < below),
        50,
    )
    assert lo < tau < hi
