"""Post-grasp framework: sensing model (Eq. 2), task requirement (II-B), Eq. 3, Fig. 4."""

import numpy as np
import pytest
from grasplog.analytics.postgrasp.calibration import calibration_table, rejection_curve
from grasplog.analytics.postgrasp.decision import (
    decide,
    most_likely_decision,
    success_probabilities,
)
from grasplog.analytics.postgrasp.grid import StateGrid
from grasplog.analytics.postgrasp.requirement import (
    TaskRequirement,
    planar_requirement_matrix,
    requirement_matrix,
)
from grasplog.analytics.postgrasp.sensing import SensingModel, kde_prior
from grasplog.analytics.stats import wilson_interval
from grasplog.schemas.ground.errors import DataError
from scipy.stats import vonmises

TWO_PI = 2 * np.pi


def circular_distance(a, b, period=TWO_PI):
    d = np.abs(a - b) % period
    return np.minimum(d, period - d)


@pytest.fixture(scope="module")
def ring():
    """1-D periodic state (angle), z = [cos x, sin x] + N(0, 0.1^2)."""
    grid = StateGrid((0.0,), (TWO_PI,), (48,), (True,))
    rng = np.random.default_rng(1)
    x = rng.uniform(0, TWO_PI, 150)
    z = np.c_[np.cos(x), np.sin(x)] + rng.normal(0, 0.1, (150, 2))
    return grid, SensingModel(grid).fit(x, z)


@pytest.fixture(scope="module")
def step_requirement():
    """phi fitted on trials that succeed iff |x - p| < 0.2 (eps uniform on [-1, 1])."""
    grid = StateGrid((0.0,), (1.0,), (50,))
    rng = np.random.default_rng(2)
    e = rng.uniform(-1, 1, 300)
    return grid, TaskRequirement(grid).fit(e, np.abs(e) < 0.2)


def test_grid_geometry_and_wrapping():
    grid = StateGrid((0.0, 0.0), (1.0, np.pi), (4, 6), (False, True))
    pts = grid.points()
    assert pts.shape == (24, 2) and grid.size == 24
    assert grid.cell_volume == pytest.approx(0.25 * np.pi / 6)
    assert pts[0] == pytest.approx([0.125, np.pi / 12])
    assert pts[1] == pytest.approx([0.125, 3 * np.pi / 12])  # last dimension fastest
    e = grid.wrap_errors(np.array([[0.9, np.pi - 0.1], [-0.9, -np.pi + 0.1]]))
    assert e == pytest.approx(np.array([[0.9, -0.1], [-0.9, 0.1]]))


def test_posterior_integrates_to_one_and_finds_the_true_angle(ring):
    grid, model = ring
    truth = np.array([0.1, 2.0, 4.5, TWO_PI - 0.1])  # two near the wrap-around
    z = np.c_[np.cos(truth), np.sin(truth)]
    post = model.posterior(z)
    assert post.shape == (4, grid.size)
    assert post.sum(axis=1) * grid.cell_volume == pytest.approx(np.ones(4), abs=1e-9)
    assert circular_distance(model.most_likely(z)[:, 0], truth).max() < 0.25
    near = circular_distance(grid.points()[:, 0][None], truth[:, None]) < 0.5
    assert np.all((post * near).sum(axis=1) * grid.cell_volume > 0.8)
    single = model.posterior(z[1])
    assert single.shape == (grid.size,) and single == pytest.approx(post[1])


def test_sensing_model_recovers_mu_and_heteroscedastic_sigma():
    grid = StateGrid((0.0,), (1.0,), (40,))
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, 250)
    sigma = 0.02 + 0.1 * x
    model = SensingModel(grid).fit(x, (2 * x + sigma * rng.normal(size=250))[:, None])
    q = np.array([0.1, 0.9])
    assert model.mu(q)[:, 0] == pytest.approx(2 * q, abs=0.03)
    s = model.sigma(q)[:, 0]
    assert s == pytest.approx(0.02 + 0.1 * q, rel=0.4)
    assert s[1] / s[0] > 2


def test_posterior_in_2d_with_a_linear_sensor_map():
    grid = StateGrid((0.0, 0.0), (1.0, 1.0), (16, 16))
    rng = np.random.default_rng(4)
    A = np.array([[1.0, 0.3], [-0.4, 1.0], [0.5, 0.5]])
    x = rng.uniform(0, 1, (120, 2))
    model = SensingModel(grid).fit(x, x @ A.T + rng.normal(0, 0.03, (120, 3)))
    truth = np.array([[0.3, 0.7], [0.8, 0.2]])
    post = model.posterior(truth @ A.T)
    assert post.sum(axis=1) * grid.cell_volume == pytest.approx([1.0, 1.0])
    assert np.abs(model.most_likely(truth @ A.T) - truth).max() < 0.1


def test_posterior_weighs_an_ambiguous_reading_by_the_prior():
    grid = StateGrid((0.0,), (1.0,), (40,))
    rng = np.random.default_rng(11)
    x = np.r_[rng.uniform(0.0, 0.5, 135), rng.uniform(0.5, 1.0, 15)]  # prior 9:1 left
    z = (x - 0.5) ** 2 + rng.normal(0, 0.005, 150)  # cannot tell 0.5 - u from 0.5 + u
    post = SensingModel(grid).fit(x, z[:, None]).posterior(np.array([0.04]))
    left = post[grid.points()[:, 0] < 0.5].sum() * grid.cell_volume
    assert left > 0.75
    assert np.abs(grid.points()[np.argmax(post), 0] - 0.3) < 0.05


def test_prior_kde_wraps_periodic_dimensions():
    grid = StateGrid((0.0,), (TWO_PI,), (64,), (True,))
    x = np.random.default_rng(5).vonmises(0.0, 4.0, 600) % TWO_PI  # mass on both ends
    prior = kde_prior(x, grid)
    assert prior.sum() * grid.cell_volume == pytest.approx(1.0)
    edges = prior[[0, -1]]
    assert edges[0] == pytest.approx(edges[1], rel=0.1)
    assert edges == pytest.approx(vonmises.pdf(grid.points()[[0, -1], 0], 4.0), rel=0.25)
    assert prior[32] < 0.05 * edges.min()


def test_phi_is_highest_near_zero_error_and_falls_with_distance(step_requirement):
    _, req = step_requirement
    assert req.phi(np.array([0.0]))[0] > 0.8
    inner = req.phi(np.linspace(-0.12, 0.12, 9))
    outer = req.phi(np.r_[np.linspace(-0.9, -0.32, 6), np.linspace(0.32, 0.9, 6)])
    assert inner.min() > 0.7 and outer.max() < 0.2
    profile = req.phi(np.array([0.0, 0.25, 0.4, 0.7]))
    assert np.all(np.diff(profile) <= 1e-6)
    assert np.all((req.phi(np.linspace(-1, 1, 41)) >= 0) & (req.phi(np.linspace(-1, 1, 41)) <= 1))


def test_phi_of_a_periodic_axis_angle_wraps():
    grid = StateGrid((0.0,), (np.pi,), (30,), (True,))
    rng = np.random.default_rng(6)
    e = rng.uniform(-np.pi / 2, np.pi / 2, 200)
    req = TaskRequirement(grid).fit(e, np.abs(e) < 0.3)
    near_wrap, near_zero, far = req.phi(np.array([np.pi - 0.05, -0.05, np.pi / 2]))
    assert near_wrap == pytest.approx(near_zero, abs=0.05) and near_zero > 0.8 and far < 0.2


def test_requirement_matrix_equals_direct_evaluation():
    grid = StateGrid((0.0, 0.0), (1.0, np.pi), (5, 6), (False, True))

    def phi(e):  # asymmetric in both dimensions: catches sign and indexing mistakes
        return np.exp(-((e[:, 0] - 0.2) ** 2) / 0.1) * (0.6 + 0.4 * np.sin(e[:, 1]))

    pts = grid.points()
    diff = grid.wrap_errors(pts[:, None, :] - pts[None, :, :]).reshape(-1, 2)
    direct = phi(diff).reshape(grid.size, grid.size)
    assert requirement_matrix(phi, grid) == pytest.approx(direct)


def test_planar_requirement_matrix_equals_direct_evaluation():
    """Phi[g, h] = phi(action_error(x_g, p_h)) on the in-hand grid (x, y, theta)."""
    from grasplog.schemas.ground.inhand import action_error

    grid = StateGrid((-0.02, -0.03, 0.0), (0.03, 0.02, np.pi), (4, 5, 6), (False, False, True))

    def phi(e):  # asymmetric in every component
        return np.exp(-(((e[:, 0] - 0.004) / 0.01) ** 2) - (e[:, 1] / 0.02) ** 2) * (
            0.7 + 0.3 * np.sin(e[:, 2])
        )

    pts = grid.points()
    direct = phi(action_error(pts[:, None, :], pts[None, :, :]).reshape(-1, 3))
    matrix = planar_requirement_matrix(phi, grid)
    assert matrix.dtype == np.float32
    assert matrix == pytest.approx(direct.reshape(grid.size, grid.size), abs=1e-6)
    req = TaskRequirement(grid, error_model="planar")
    assert req.errors(pts[:3], pts[3:6]) == pytest.approx(action_error(pts[:3], pts[3:6]))


def test_requirement_far_outside_the_trials_reverts_to_failure():
    """Trials with small tilts only must not teach phi that a 90 deg tilt is like none.

    (A (cos, sin) embedding of the tilt did exactly that: sin(2 * 90 deg) = sin(0).)"""
    grid = StateGrid((-0.05, -0.05, 0.0), (0.05, 0.05, np.pi), (4, 4, 6), (False, False, True))
    rng = np.random.default_rng(3)
    e = rng.uniform(-1, 1, (300, 3)) * [0.02, 0.02, 0.35]
    req = TaskRequirement(grid, error_model="planar").fit(e, np.abs(e[:, 2]) < 0.14)
    at_zero, at_right_angle = req.phi(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2 - 1e-3]]))
    assert at_zero > 0.8 and at_right_angle < 0.1
    # success does not depend on the axial error inside the trials' +-20 mm, but nothing
    # is known beyond it: there phi is 0, not the GP's flat extrapolation
    inside, outside = req.phi(np.array([[0.018, 0.0, 0.0], [0.05, 0.0, 0.0]]))
    assert inside > 0.8 and outside == 0.0


def test_eq3_matches_monte_carlo(ring):
    grid, model = ring
    post = model.posterior(np.array([np.cos(2.0), np.sin(2.0)]) * 0.9)

    def phi(e):
        return np.exp(-0.5 * (e[:, 0] / 0.3) ** 2)

    decision = decide(post, phi, grid, threshold=0.5)
    rng = np.random.default_rng(7)
    n = 40_000
    cell = rng.choice(grid.size, n, p=post * grid.cell_volume)
    x = grid.points()[cell, 0] + rng.uniform(-0.5, 0.5, n) * grid.spacing[0]
    for h in (decision.index, (decision.index + 5) % grid.size, (decision.index + 12) % 48):
        e = grid.wrap_errors((x - grid.points()[h, 0])[:, None])
        success = rng.random(n) < phi(e)
        assert decision.probabilities[h] == pytest.approx(success.mean(), abs=0.015)
    assert decision.probability == pytest.approx(decision.probabilities.max())
    assert circular_distance(decision.p_best[0], 2.0) < 0.3


def bimodal_posterior(grid):
    """35% of the mass in a tall narrow mode at 0.2, 65% in a wide one around 0.7."""
    x = grid.points()[:, 0]
    narrow = np.exp(-0.5 * ((x - 0.2) / 0.01) ** 2)
    wide = np.exp(-0.5 * ((x - 0.7) / 0.05) ** 2)
    dens = 0.35 * narrow / (narrow.sum() * grid.cell_volume)
    dens += 0.65 * wide / (wide.sum() * grid.cell_volume)
    return dens


def test_belief_decision_beats_most_likely_pose_on_a_bimodal_posterior():
    grid = StateGrid((0.0,), (1.0,), (100,))
    post = bimodal_posterior(grid)

    def phi(e):  # success iff |x - p| < 0.2
        return (np.abs(e[:, 0]) < 0.2).astype(float)

    belief = decide(post, phi, grid, threshold=0.5)
    baseline = most_likely_decision(post, phi, grid, threshold=0.5)
    assert baseline.p_best[0] == pytest.approx(0.2, abs=0.01)
    assert baseline.probability == 1.0  # a point estimate believes phi(0)
    assert baseline.belief_probability == pytest.approx(0.35, abs=0.02)
    assert belief.p_best[0] == pytest.approx(0.7, abs=0.06)
    # simulate the executions: true x drawn from the belief, success from phi
    rng = np.random.default_rng(8)
    x = grid.points()[rng.choice(grid.size, 20_000, p=post * grid.cell_volume), 0]
    rate_belief = np.mean(np.abs(x - belief.p_best[0]) < 0.2)
    rate_baseline = np.mean(np.abs(x - baseline.p_best[0]) < 0.2)
    assert rate_belief > rate_baseline + 0.2
    assert rate_belief == pytest.approx(belief.probability, abs=0.02)


def test_decide_aborts_below_threshold_with_a_fitted_requirement(step_requirement):
    grid, req = step_requirement
    post = bimodal_posterior(grid)
    probs = success_probabilities(post, req, grid)
    assert probs.shape == (grid.size,) and np.all((probs >= 0) & (probs <= 1))
    best = probs.max()
    assert 0.4 < best < 0.9
    assert not decide(post, req, grid, threshold=best - 0.05).abort
    assert decide(post, req, grid, threshold=best + 0.05).abort
    assert req.matrix(grid) is req.matrix(grid)  # computed once per task model
    flat = np.full(grid.size, 1.0)  # uniform belief on [0, 1]
    assert decide(flat, req, grid).probability < best


def test_calibration_table_of_calibrated_and_miscalibrated_predictors():
    rng = np.random.default_rng(9)
    p = rng.uniform(0, 1, 5000)
    good = calibration_table(p, rng.random(5000) < p, bins=10)
    assert good.count.sum() == 5000 and len(good.count) == 10
    assert good.ece < 0.03
    assert np.all(good.ci_low <= good.observed_rate) and np.all(good.observed_rate <= good.ci_high)
    k = 3
    lo, hi = wilson_interval(int(round(good.observed_rate[k] * good.count[k])), good.count[k])
    assert (good.ci_low[k], good.ci_high[k]) == pytest.approx((lo, hi))
    bad = calibration_table(p, rng.random(5000) < p**3, bins=10)
    assert bad.ece > 0.15
    sparse = calibration_table([0.05, 0.1, 0.95, 1.0], [0, 0, 1, 1], bins=[0, 0.5, 0.9, 1.0])
    assert list(sparse.count) == [2, 0, 2]
    assert np.isnan(sparse.observed_rate[1]) and sparse.mean_predicted[2] == pytest.approx(0.975)


def test_rejection_curve_rises_for_an_informative_predictor():
    rng = np.random.default_rng(10)
    p = rng.uniform(0, 1, 2000)
    y = rng.random(2000) < p
    curve = rejection_curve(p, y, fractions=(0.0, 0.25, 0.5, 0.75))
    assert list(curve.n_accepted) == [2000, 1500, 1000, 500]
    assert curve.success_rate[0] == pytest.approx(y.mean())
    assert np.all(np.diff(curve.success_rate) > 0.03)
    assert curve.threshold[2] == pytest.approx(np.median(p), abs=0.01)
    noise = rejection_curve(rng.random(2000), y, fractions=(0.0, 0.5))
    assert abs(noise.success_rate[1] - noise.success_rate[0]) < 0.05


GRID1 = StateGrid((0.0,), (1.0,), (10,))
GRID2 = StateGrid((0.0, 0.0), (1.0, 1.0), (5, 5))
X20 = np.linspace(0.05, 0.95, 20)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: SensingModel(GRID1).fit(np.empty(0), np.empty((0, 2))), "no training states"),
        (lambda: SensingModel(GRID1).fit(X20[:3], np.ones((3, 2))), "too few"),
        (lambda: SensingModel(GRID1).fit(np.r_[X20[:-1], np.nan], np.ones((20, 2))), "NaN"),
        (lambda: SensingModel(GRID1).fit(X20, np.r_[np.ones(19), np.nan]), "NaN"),
        (lambda: SensingModel(GRID2).fit(X20, np.ones((20, 2))), "shape"),
        (lambda: SensingModel(GRID1).fit(X20, np.ones((19, 2))), "one row per"),
        (lambda: SensingModel(GRID1).fit(X20 + 0.5, np.ones((20, 2))), "outside the grid"),
        (lambda: SensingModel(GRID1).posterior(np.ones(2)), "not fitted"),
        (lambda: TaskRequirement(GRID1).fit(X20, np.ones(20)), "both outcomes"),
        (lambda: TaskRequirement(GRID1).fit(X20, np.full(20, 0.5)), "0/1"),
        (lambda: TaskRequirement(GRID2).fit(X20, X20 > 0.5), "shape"),
        (lambda: TaskRequirement(GRID1).fit(X20[:4], [0, 1, 0, 1]), "too few"),
        (lambda: decide(np.ones(7), np.eye(10), GRID1), "one value per grid cell"),
        (lambda: decide(np.ones(10), np.eye(10), GRID1, threshold=2), "threshold"),
        (lambda: calibration_table([0.5, 1.2], [0, 1]), "within"),
        (lambda: calibration_table([0.5, 0.2], [0, 1, 1]), "outcomes"),
        (lambda: rejection_curve([], []), "no predictions"),
        (lambda: StateGrid((0.0,), (0.0,), (10,)), "upper"),
        (lambda: kde_prior(np.full(20, 0.5), GRID1), "spread"),
    ],
)
def test_degenerate_inputs_raise_data_errors(call, message):
    with pytest.raises(DataError, match=message):
        call()


def test_posterior_rejects_readings_of_the_wrong_length(ring):
    _, model = ring
    with pytest.raises(DataError, match="2 values"):
        model.posterior(np.ones(3))
    with pytest.raises(DataError, match="NaN"):
        model.posterior(np.array([np.nan, 1.0]))


def test_posterior_credible_intervals_cover_held_out_states():
    """Calibrated belief: ~90% intervals of P(x|z) contain the true x of new grasps."""
    from grasplog.analytics.postgrasp.sensing import SensingModel

    rng = np.random.default_rng(4)
    grid = StateGrid((0.0,), (1.0,), (80,))
    x = rng.uniform(0.05, 0.95, (240, 1))
    mu = np.hstack([np.sin(3 * x), x**2, 0.5 * x])
    z = mu + rng.normal(0, 0.08, mu.shape)
    model = SensingModel(grid).fit(x[:160], z[:160])
    post = model.posterior(z[160:]) * grid.cell_volume  # (80 grasps, G) probabilities
    cdf = np.cumsum(post, axis=1)
    pts = grid.points()[:, 0]
    lo = pts[np.argmax(cdf >= 0.05, axis=1)] - grid.spacing[0] / 2
    hi = pts[np.argmax(cdf >= 0.95, axis=1)] + grid.spacing[0] / 2
    truth = x[160:, 0]
    coverage = np.mean((truth >= lo) & (truth <= hi))
    assert coverage >= 0.75, coverage
    assert np.median(hi - lo) < 0.6  # and still informative


def test_planar_requirement_pickles_its_lattice_not_its_matrix():
    import pickle

    grid = StateGrid((-0.03, -0.03, 0.0), (0.03, 0.03, np.pi), (5, 5, 6), (False, False, True))
    rng = np.random.default_rng(0)
    e = rng.uniform(-1, 1, (120, 3)) * [0.02, 0.02, 0.35]
    req = TaskRequirement(grid, error_model="planar").fit(e, np.abs(e[:, 2]) < 0.14)
    matrix = req.matrix(grid)
    again = pickle.loads(pickle.dumps(req))
    assert not again._matrices and grid in again._lattices  # no (G, G) matrix pickled
    again._gp = None  # phi cannot be evaluated any more: the matrix must come from the lattice
    np.testing.assert_array_equal(again.matrix(grid), matrix)
