"""Tests for the Relevance Vector Machine classifier (replay/rvm.py)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from grasplog.replay.rvm import RelevanceVectorClassifier
from scipy.special import expit
from sklearn.exceptions import ConvergenceWarning
from sklearn.svm import SVC
from sklearn.utils.estimator_checks import parametrize_with_checks

RIPLEY_DIR = Path(__file__).resolve().parents[1] / "data" / "ripley"
#: Tipping's Gaussian width for Ripley's data, K = exp(-d^2 / r^2).
RIPLEY_WIDTH = 0.5


def two_gaussians(n_per_class: int, seed: int, separation: float = 3.0):
    """Two isotropic unit Gaussians in 2-D whose means are ``separation`` apart."""
    rng = np.random.default_rng(seed)
    half = separation / 2.0
    X = np.vstack(
        [
            rng.normal([-half, 0.0], 1.0, size=(n_per_class, 2)),
            rng.normal([half, 0.0], 1.0, size=(n_per_class, 2)),
        ]
    )
    y = np.repeat([0, 1], n_per_class)
    return X, y


def _sqdist(A, B):
    """Squared Euclidean distances between the rows of ``A`` and ``B``."""
    return ((A[:, None, :] - B[None, :, :]) ** 2).sum(axis=-1)


def load_ripley():
    """Ripley's synthetic data: (X_train (250, 2), y_train, X_test (1000, 2), y_test)."""
    train = np.loadtxt(RIPLEY_DIR / "synth.tr", skiprows=1)
    test = np.loadtxt(RIPLEY_DIR / "synth.te", skiprows=1)
    return train[:, :2], train[:, 2].astype(int), test[:, :2], test[:, 2].astype(int)


def fit_svc(X, y):
    """The reference SVM, ``SVC(probability=True)`` with the RVM's kernel."""
    with warnings.catch_warnings():  # `probability` is deprecated in scikit-learn 1.9
        warnings.filterwarnings("ignore", "The `probability` parameter", FutureWarning)
        return SVC(probability=True, kernel="rbf", gamma=1 / RIPLEY_WIDTH**2, random_state=0).fit(
            X, y
        )


@pytest.fixture(scope="module")
def gaussians_model():
    X, y = two_gaussians(100, seed=0)
    return RelevanceVectorClassifier().fit(X, y), X, y


# ------------------------------------------------------------- scikit-learn API


@parametrize_with_checks([RelevanceVectorClassifier()])
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def test_single_class_is_a_clear_error():
    X = np.random.default_rng(0).normal(size=(20, 3))
    with pytest.raises(ValueError, match="only one class was given") as info:
        RelevanceVectorClassifier().fit(X, np.ones(20))
    assert "both successes and failures" in str(info.value)


@pytest.mark.parametrize(
    "params",
    [
        {"kernel": "poly"},
        {"kernel_width": 0.0},
        {"kernel_width": "auto"},
        {"solver": "newton"},
        {"predictive": "mean"},
        {"max_iter": 0},
        {"tol": -1.0},
    ],
)
def test_invalid_parameters_raise(params):
    X, y = two_gaussians(10, seed=0)
    with pytest.raises(ValueError, match=next(iter(params))):
        RelevanceVectorClassifier(**params).fit(X, y)


def test_convergence_warning_when_max_iter_is_reached():
    X, y = two_gaussians(50, seed=1)
    with pytest.warns(ConvergenceWarning, match="did not converge"):
        model = RelevanceVectorClassifier(max_iter=3).fit(X, y)
    assert model.n_iter_ == 3


def test_predict_proba_columns_follow_classes():
    X, y = two_gaussians(60, seed=2)
    labels = np.where(y == 1, "success", "failure")
    model = RelevanceVectorClassifier(kernel_width=1.0).fit(X, labels)
    assert list(model.classes_) == ["failure", "success"]
    proba = model.predict_proba(X)
    assert proba[labels == "success", 1].mean() > 0.7
    assert proba[labels == "failure", 0].mean() > 0.7
    np.testing.assert_allclose(proba[:, 1], expit(model.decision_function(X)))
    assert np.array_equal(model.predict(X), model.classes_[proba.argmax(axis=1)])


def test_multiclass_one_vs_rest():
    rng = np.random.default_rng(3)
    centres = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    X = np.vstack([rng.normal(c, 1.0, size=(40, 2)) for c in centres])
    y = np.repeat([0, 1, 2], 40)
    model = RelevanceVectorClassifier(kernel_width=2.0).fit(X, y)
    assert len(model.estimators_) == 3
    proba = model.predict_proba(X)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert np.mean(model.predict(X) == y) > 0.9
    assert model.decision_function(X).shape == (120, 3)
    np.testing.assert_array_equal(model.relevance_vectors_, X[model.relevance_indices_])


# ------------------------------------------------------------------ behaviour


def test_probabilities_are_calibrated_on_two_gaussians(gaussians_model):
    model, _, _ = gaussians_model
    X_test, y_test = two_gaussians(1000, seed=10)
    p = model.predict_proba(X_test)[:, 1]
    assert p[y_test == 1].mean() > 0.8
    assert p[y_test == 0].mean() < 0.2
    # Reliability: in each decile of predicted probability the observed frequency of
    # class 1 stays close to the mean prediction.
    edges = np.quantile(p, np.linspace(0, 1, 11))
    bins = np.clip(np.searchsorted(edges, p, side="right") - 1, 0, 9)
    for k in range(10):
        in_bin = bins == k
        assert abs(y_test[in_bin].mean() - p[in_bin].mean()) < 0.1


def test_moderated_probability_matches_monte_carlo_predictive(gaussians_model):
    """MacKay's ``sigma(mu_a / sqrt(1 + pi var_a / 8))`` is close to the posterior
    predictive ``E[sigma(a)]`` under the Laplace posterior ``N(weights, covariance_)``,
    estimated by sampling; the MAP probability ``sigma(mu_a)`` is not."""
    model, _, _ = gaussians_model
    X_test, _ = two_gaussians(200, seed=11)
    K = np.exp(-_sqdist(X_test, model.relevance_vectors_) / model.kernel_width_**2)
    Phi = np.hstack([np.ones((len(X_test), 1)), K])
    mean = np.r_[model.bias_, model.weights_]
    draws = np.random.default_rng(0).multivariate_normal(
        mean, model.covariance_, size=20000, method="eigh"
    )
    monte_carlo = expit(Phi @ draws.T).mean(axis=1)
    assert np.abs(model.predict_proba(X_test)[:, 1] - monte_carlo).max() < 0.02
    assert np.abs(expit(Phi @ mean) - monte_carlo).max() > 0.03


def test_moderated_probabilities_are_less_extreme_than_map(gaussians_model):
    model, X, y = gaussians_model
    X_far = np.array([[-6.0, 5.0], [6.0, -5.0], [0.5, 8.0]])
    moderated = model.predict_proba(X_far)[:, 1]
    map_model = RelevanceVectorClassifier(predictive="map").fit(X, y)
    at_mode = map_model.predict_proba(X_far)[:, 1]
    assert np.all(np.abs(moderated - 0.5) <= np.abs(at_mode - 0.5))
    np.testing.assert_array_equal(model.predict(X_far), map_model.predict(X_far))


def test_model_is_sparse(gaussians_model):
    model, X, _ = gaussians_model
    assert 1 <= model.relevance_indices_.size <= 0.1 * X.shape[0]


def test_relevance_vectors_are_training_rows(gaussians_model):
    model, X, _ = gaussians_model
    np.testing.assert_array_equal(model.relevance_vectors_, X[model.relevance_indices_])
    assert np.all(np.diff(model.relevance_indices_) > 0)
    n_rv = model.relevance_indices_.size
    assert model.weights_.shape == (n_rv,)
    assert model.covariance_.shape == (n_rv + 1, n_rv + 1)
    assert model.alpha_.shape == (n_rv + 1,)


def test_fit_is_deterministic():
    X, y = two_gaussians(80, seed=4)
    X_test, _ = two_gaussians(50, seed=5)
    first = RelevanceVectorClassifier().fit(X, y)
    second = RelevanceVectorClassifier().fit(X.copy(), y.copy())
    np.testing.assert_array_equal(first.relevance_indices_, second.relevance_indices_)
    np.testing.assert_array_equal(first.weights_, second.weights_)
    np.testing.assert_array_equal(first.predict_proba(X_test), second.predict_proba(X_test))


def test_weights_are_the_laplace_posterior_mode(gaussians_model):
    """Gradient of Tipping (2001) Eq. 24 vanishes at ``w_MP`` and ``Sigma`` is the
    inverse negative Hessian of Eq. 25, in the estimator's own (unscaled) coordinates."""
    model, X, y = gaussians_model
    kept = np.isfinite(model.alpha_)
    K = np.exp(-_sqdist(X, model.relevance_vectors_) / model.kernel_width_**2)
    Phi = np.hstack([np.ones((len(X), 1)), K])
    w = np.r_[model.bias_, model.weights_]
    p = expit(Phi @ w)
    gradient = Phi.T @ (y - p) - np.where(kept, model.alpha_, 0.0) * w
    np.testing.assert_allclose(gradient[kept], 0.0, atol=1e-6)
    Phi_k = Phi[:, kept]
    hessian = (Phi_k.T * (p * (1 - p))) @ Phi_k + np.diag(model.alpha_[kept])
    np.testing.assert_allclose(
        model.covariance_[np.ix_(kept, kept)] @ hessian, np.eye(kept.sum()), atol=1e-6
    )


def test_alphas_are_a_fixed_point_of_the_reestimation(gaussians_model):
    """At convergence the fast solver satisfies Tipping (2001) Eq. 16,
    ``alpha_i = gamma_i / mu_i^2`` with ``gamma_i = 1 - alpha_i Sigma_ii``."""
    model, _, _ = gaussians_model
    kept = np.isfinite(model.alpha_)
    alpha = model.alpha_[kept]
    mean = np.r_[model.bias_, model.weights_][kept]
    gamma = 1.0 - alpha * np.diag(model.covariance_)[kept]
    np.testing.assert_allclose(gamma / mean**2, alpha, rtol=5e-3)


def test_callable_and_linear_kernels():
    X, y = two_gaussians(60, seed=6)
    rbf = RelevanceVectorClassifier(kernel_width=1.3).fit(X, y)
    custom = RelevanceVectorClassifier(kernel=lambda A, B: np.exp(-_sqdist(A, B) / 1.3**2)).fit(
        X, y
    )
    np.testing.assert_array_equal(rbf.relevance_indices_, custom.relevance_indices_)
    np.testing.assert_allclose(rbf.predict_proba(X), custom.predict_proba(X), atol=1e-10)
    linear = RelevanceVectorClassifier(kernel="linear").fit(X, y)
    assert np.mean(linear.predict(X) == y) > 0.85
    assert np.isnan(linear.kernel_width_)


def test_scale_width_heuristic():
    X, y = two_gaussians(30, seed=7)
    model = RelevanceVectorClassifier().fit(X, y)
    assert model.kernel_width_ == pytest.approx(np.sqrt(X.shape[1] * X.var()))


def test_em_solver_agrees_with_fast_solver():
    X, y, X_test, y_test = load_ripley()
    idx = np.random.default_rng(4).choice(len(X), 100, replace=False)
    errors = {}
    for solver in ("fast", "em"):
        model = RelevanceVectorClassifier(kernel_width=RIPLEY_WIDTH, solver=solver).fit(
            X[idx], y[idx]
        )
        errors[solver] = np.mean(model.predict(X_test) != y_test)
        assert 2 <= model.relevance_indices_.size <= 10
    assert errors["em"] <= 0.13
    assert abs(errors["em"] - errors["fast"]) <= 0.02


# ------------------------------------------------------ Ripley (Tipping 2001)


def test_ripley_100_points_matches_tipping():
    """Tipping (2001): 100 of the 250 points, r = 0.5 -> 9.3% error with 4 vectors
    (SVM: 10.6%, 38 vectors). Which 100 points matters: over the first 10 seeds the
    error ranges over about 8-12% for the RVM and about the same for the SVM, so the
    error is asserted on the mean over 10 subsets and loosely per subset."""
    X, y, X_test, y_test = load_ripley()
    rvm_errors, svc_errors = [], []
    for seed in range(10):
        idx = np.random.default_rng(seed).choice(len(X), 100, replace=False)
        rvm = RelevanceVectorClassifier(kernel_width=RIPLEY_WIDTH).fit(X[idx], y[idx])
        svc = fit_svc(X[idx], y[idx])
        rvm_errors.append(np.mean(rvm.predict(X_test) != y_test))
        svc_errors.append(np.mean(svc.predict(X_test) != y_test))
        n_rv = rvm.relevance_indices_.size
        assert 2 <= n_rv <= 10, (seed, n_rv)
        assert n_rv < svc.support_.size, (seed, n_rv, svc.support_.size)
        assert rvm_errors[-1] <= 0.13, (seed, rvm_errors[-1])
    assert np.mean(rvm_errors) <= 0.11, rvm_errors
    assert np.mean(rvm_errors) <= np.mean(svc_errors) + 0.01, (rvm_errors, svc_errors)


def test_ripley_all_250_points():
    X, y, X_test, y_test = load_ripley()
    rvm = RelevanceVectorClassifier(kernel_width=RIPLEY_WIDTH).fit(X, y)
    svc = fit_svc(X, y)
    error = np.mean(rvm.predict(X_test) != y_test)
    assert error <= 0.11
    assert 2 <= rvm.relevance_indices_.size <= 10
    assert rvm.relevance_indices_.size < svc.support_.size
    # Probabilities are informative, not just the decision: low log-loss on the test set.
    p = np.clip(rvm.predict_proba(X_test)[:, 1], 1e-12, 1 - 1e-12)
    log_loss = -np.mean(y_test * np.log(p) + (1 - y_test) * np.log(1 - p))
    assert log_loss < 0.3
