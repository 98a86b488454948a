"""Relevance Vector Machine classifier (sparse Bayesian kernel logistic regression).

The abort-point models M_i of the abort paper (Sec. V) are RVMs: Tipping (2001) with the
Laplace approximation, fitted by the fast marginal-likelihood solver of Tipping & Faul
(2003) (``solver="fast"``) or the original re-estimation (``solver="em"``), predicting with
MacKay's (1992) moderated output.  The model, both solvers, the numerical notes and the
references: docs/replay.md, "The relevance vector machine".
"""

from __future__ import annotations

import warnings
from numbers import Integral, Real

import numpy as np
from grasplog.replay.rvm_laplace import default_width, rbf_kernel
from grasplog.replay.rvm_solvers import SOLVERS
from scipy.special import expit
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.multiclass import OneVsRestClassifier
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data
from threadpoolctl import threadpool_limits

__all__ = ["RelevanceVectorClassifier"]


class RelevanceVectorClassifier(ClassifierMixin, BaseEstimator):
    """Relevance Vector Machine classifier (Tipping 2001) with the fast solver.

    A sparse Bayesian kernel logistic regression: Bernoulli likelihood with logistic
    link, one ARD precision ``alpha_i`` per weight, Laplace approximation of the
    weight posterior and type-II maximum likelihood for ``alpha``. Most weights are
    pruned; the training points whose kernel functions remain are the relevance
    vectors. See the module docstring for the model and the algorithms.

    Binary problems are solved directly; with more than two classes the estimator
    fits one binary RVM per class with :class:`~sklearn.multiclass.OneVsRestClassifier`
    and normalises the one-vs-rest probabilities.

    Parameters
    ----------
    kernel : {"rbf", "linear"} or callable, default="rbf"
        Basis functions centred on the training points. ``"rbf"`` is the Gaussian
        kernel in Tipping's parametrisation ``K(x, y) = exp(-||x - y||^2 / r^2)``
        with ``r = kernel_width`` - note ``r^2``, not ``2 r^2``, in the denominator,
        so it equals ``SVC(kernel="rbf", gamma=1 / r**2)``. ``"linear"`` is
        ``K(x, y) = x . y``. A callable ``kernel(X, Y)`` must return the
        ``(len(X), len(Y))`` matrix of basis-function values.
    kernel_width : float or "scale", default="scale"
        Width ``r`` of the Gaussian kernel (ignored for other kernels). ``"scale"``
        uses ``r = sqrt(n_features * X.var())`` on the training data (``1.0`` if
        ``X`` is constant), the same kernel as ``SVC(gamma="scale")``.
    solver : {"fast", "em"}, default="fast"
        ``"fast"``: sequential add / re-estimate / delete of basis functions using
        the sparsity and quality factors of Tipping & Faul (2003); scales to a few
        thousand samples. ``"em"``: the original re-estimation
        ``alpha_i <- gamma_i / mu_i^2`` of Tipping (2001, Eq. 16) starting from all
        basis functions, ``O(n_samples^3)`` per early iteration.
    predictive : {"moderated", "map"}, default="moderated"
        How :meth:`predict_proba` integrates over the weight posterior.
        ``"moderated"`` uses MacKay's probit approximation of the posterior
        predictive, ``sigma(mu_a / sqrt(1 + pi * var_a / 8))``, with ``mu_a`` and
        ``var_a`` the posterior mean and variance of the log-odds; ``"map"`` uses
        ``sigma(mu_a)`` at the posterior mode (over-confident where the weights are
        uncertain). Both give the same :meth:`predict`.
    max_iter : int, default=3000
        Maximum number of hyperparameter iterations: for ``"fast"`` one add,
        re-estimate or delete move each (most are cheap re-estimations; a few hundred
        samples typically need a few hundred to two thousand), for ``"em"`` one
        update of all ``alpha``. A :class:`~sklearn.exceptions.ConvergenceWarning`
        is issued when it is reached.
    max_basis : int or None, default=None
        At most this many candidate basis functions: kernels centred on a subset of the
        training points drawn with ``random_state`` (``None``: one per training point).
        Each iteration of the fast solver scores every candidate, so this bounds the cost
        of a fit on thousands of samples; relevance vectors stay a handful either way.
    random_state : int, default=0
        Seed of the ``max_basis`` subset.
    tol : float, default=1e-3
        Convergence tolerance on the largest change of ``log(alpha_i)`` among the
        basis functions in the model (and, for ``"fast"``, no add or delete left).

    Attributes
    ----------
    classes_ : ndarray of shape (n_classes,)
        Class labels; ``classes_[1]`` is the positive class of a binary problem.
    relevance_indices_ : ndarray of shape (n_relevance,)
        Increasing indices of the relevance vectors in the training data. For more
        than two classes, the union over the one-vs-rest models.
    relevance_vectors_ : ndarray of shape (n_relevance, n_features)
        The training rows ``X[relevance_indices_]``.
    weights_ : ndarray of shape (n_relevance,)
        Posterior mean ``w_MP`` of the kernel weights, aligned with
        ``relevance_vectors_``. For more than two classes, a list with one array per
        class (aligned with that model's own relevance vectors).
    bias_ : float
        Posterior mean of the bias weight (``0.0`` if the bias was pruned). For more
        than two classes, an ndarray of shape (n_classes,).
    covariance_ : ndarray of shape (n_relevance + 1, n_relevance + 1)
        Laplace posterior covariance ``Sigma`` of ``(bias, weights_)``; row and
        column 0 belong to the bias and are zero when it was pruned. A list per class
        for more than two classes.
    alpha_ : ndarray of shape (n_relevance + 1,)
        Prior precisions of ``(bias, weights_)`` at convergence (``alpha_[0]`` is
        ``inf`` when the bias was pruned). A list per class for more than two
        classes.
    kernel_width_ : float
        The Gaussian width ``r`` used (resolved from ``"scale"``); ``nan`` for other
        kernels.
    n_iter_ : int
        Hyperparameter iterations run. For more than two classes, an ndarray of
        shape (n_classes,).
    n_features_in_ : int
        Number of features seen during :meth:`fit`.
    feature_names_in_ : ndarray of shape (n_features_in_,)
        Feature names, only when ``X`` has string column names.
    estimators_ : list of RelevanceVectorClassifier
        Only for more than two classes: the fitted one-vs-rest binary models.

    Notes
    -----
    :meth:`decision_function` returns the log-odds of the positive class under the
    chosen ``predictive``, so that ``predict_proba[:, 1] = sigmoid(decision)``.

    :meth:`fit` limits BLAS to one thread while it runs: the solver performs thousands
    of small or skinny matrix products, for which threading costs more than it gains.

    With the Laplace approximation the marginal likelihood has local optima; which
    one is reached depends on the order of the moves, so the fast and EM solvers can
    end with slightly different relevance vectors on the same data.

    References
    ----------
    M. E. Tipping (2001). Sparse Bayesian learning and the relevance vector machine.
    JMLR 1:211-244.

    M. E. Tipping and A. C. Faul (2003). Fast marginal likelihood maximisation for
    sparse Bayesian models. AISTATS.

    Examples
    --------
    >>> import numpy as np
    >>> from grasplog.replay.rvm import RelevanceVectorClassifier
    >>> rng = np.random.default_rng(0)
    >>> X = np.r_[rng.normal(-1, 1, (50, 2)), rng.normal(1, 1, (50, 2))]
    >>> y = np.r_[np.zeros(50), np.ones(50)]
    >>> clf = RelevanceVectorClassifier(kernel_width=1.0).fit(X, y)
    >>> clf.relevance_vectors_.shape[0] < 10
    True
    """

    def __init__(
        self,
        kernel="rbf",
        kernel_width="scale",
        solver="fast",
        predictive="moderated",
        max_iter=3000,
        tol=1e-3,
        max_basis=None,
        random_state=0,
    ):
        self.kernel = kernel
        self.kernel_width = kernel_width
        self.solver = solver
        self.predictive = predictive
        self.max_iter = max_iter
        self.tol = tol
        self.max_basis = max_basis
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting

    def fit(self, X, y):
        """Fit the RVM by type-II maximum likelihood under the Laplace approximation.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Training inputs.
        y : array-like of shape (n_samples,)
            Class labels; at least two distinct classes (e.g. grasp success and
            failure).

        Returns
        -------
        self : RelevanceVectorClassifier
            The fitted estimator.

        Raises
        ------
        ValueError
            If ``y`` holds a single class, or a parameter is invalid.
        """
        self._check_params()
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        self.classes_ = np.unique(y)
        if self.classes_.size < 2:
            raise ValueError(
                f"{type(self).__name__} needs two classes, but only one class was given "
                f"(every label is {self.classes_[0]!r}); both successes and failures are "
                "needed to fit a probability of success."
            )
        self.kernel_width_ = (
            (default_width(X) if self.kernel_width == "scale" else float(self.kernel_width))
            if self.kernel == "rbf"
            else float("nan")
        )
        if self.classes_.size > 2:
            return self._fit_one_vs_rest(X, y)
        return self._fit_binary(X, (y == self.classes_[1]).astype(np.float64))

    def _check_params(self) -> None:
        if not (callable(self.kernel) or self.kernel in ("rbf", "linear")):
            raise ValueError(f"kernel must be 'rbf', 'linear' or a callable, got {self.kernel!r}.")
        width = self.kernel_width
        if not (
            width == "scale"
            if isinstance(width, str)
            else isinstance(width, Real) and np.isfinite(width) and width > 0
        ):
            raise ValueError(f"kernel_width must be 'scale' or a positive float, got {width!r}.")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {sorted(SOLVERS)}, got {self.solver!r}.")
        if self.predictive not in ("moderated", "map"):
            raise ValueError(f"predictive must be 'moderated' or 'map', got {self.predictive!r}.")
        if not isinstance(self.max_iter, Integral) or self.max_iter < 1:
            raise ValueError(f"max_iter must be a positive integer, got {self.max_iter!r}.")
        if self.max_basis is not None and (
            not isinstance(self.max_basis, Integral) or self.max_basis < 1
        ):
            raise ValueError(
                f"max_basis must be None or a positive integer, got {self.max_basis!r}."
            )
        if not isinstance(self.tol, Real) or not self.tol > 0:
            raise ValueError(f"tol must be a positive float, got {self.tol!r}.")

    def _kernel(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        if self.kernel == "rbf":
            return rbf_kernel(X, Y, self.kernel_width_)
        if self.kernel == "linear":
            return X @ Y.T
        K = np.asarray(self.kernel(X, Y), dtype=np.float64)
        if K.shape != (X.shape[0], Y.shape[0]):
            raise ValueError(
                f"kernel callable returned shape {K.shape}, expected {(X.shape[0], Y.shape[0])}."
            )
        return K

    def _fit_binary(self, X: np.ndarray, t: np.ndarray):
        centres = np.arange(X.shape[0])
        if self.max_basis is not None and X.shape[0] > self.max_basis:
            rng = np.random.default_rng(self.random_state)
            centres = np.sort(rng.choice(X.shape[0], self.max_basis, replace=False))
        Phi = np.hstack([np.ones((X.shape[0], 1)), self._kernel(X, X[centres])])
        norms = np.linalg.norm(Phi, axis=0)
        norms[norms == 0.0] = 1.0
        # The loop runs thousands of small or skinny products; BLAS threads cost more
        # than they gain there (10-20x slower measured on a busy 2-core machine).
        with threadpool_limits(limits=1, user_api="blas"):
            result = SOLVERS[self.solver](Phi / norms, t, self.max_iter, self.tol)
        if not result.converged:
            warnings.warn(
                f"{type(self).__name__} did not converge in max_iter={self.max_iter} "
                "iterations; increase max_iter or tol.",
                ConvergenceWarning,
                stacklevel=3,
            )
        self.n_iter_ = result.n_iter

        # Undo the column scaling: w = w_scaled / norm, Sigma / (norm norm^T),
        # alpha * norm^2, then embed into (bias, kernel weights) coordinates.
        active = result.active
        has_bias = active.size > 0 and active[0] == 0
        rv = active[1:] - 1 if has_bias else active - 1
        slots = np.r_[0, np.arange(1, rv.size + 1)] if has_bias else np.arange(1, rv.size + 1)
        scale = norms[active]
        mean = np.zeros(rv.size + 1)
        mean[slots] = result.post.mean / scale
        cov = np.zeros((rv.size + 1, rv.size + 1))
        cov[np.ix_(slots, slots)] = result.post.covariance() / np.outer(scale, scale)
        alpha = np.full(rv.size + 1, np.inf)
        alpha[slots] = result.alpha * scale**2

        rv = centres[rv]
        self.relevance_indices_ = rv
        self.relevance_vectors_ = X[rv].copy()
        self.bias_ = float(mean[0])
        self.weights_ = mean[1:]
        self.covariance_ = cov
        self.alpha_ = alpha
        return self

    def _fit_one_vs_rest(self, X: np.ndarray, y: np.ndarray):
        binary = type(self)(**self.get_params(deep=False))
        ovr = OneVsRestClassifier(binary).fit(X, y)
        self.estimators_ = list(ovr.estimators_)
        self._ovr = ovr
        self.relevance_indices_ = np.unique(
            np.concatenate([e.relevance_indices_ for e in self.estimators_])
        )
        self.relevance_vectors_ = X[self.relevance_indices_].copy()
        self.weights_ = [e.weights_ for e in self.estimators_]
        self.bias_ = np.array([e.bias_ for e in self.estimators_])
        self.covariance_ = [e.covariance_ for e in self.estimators_]
        self.alpha_ = [e.alpha_ for e in self.estimators_]
        self.n_iter_ = np.array([e.n_iter_ for e in self.estimators_])
        return self

    # --------------------------------------------------------------- prediction

    def _one_vs_rest(self, method: str, X):
        """``method`` of the fitted one-vs-rest model (more than two classes) on ``X``."""
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return getattr(self._ovr, method)(X)

    def _log_odds_moments(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance of the log-odds ``a(x)`` (binary model)."""
        basis = np.hstack([np.ones((X.shape[0], 1)), self._kernel(X, self.relevance_vectors_)])
        mean = basis @ np.r_[self.bias_, self.weights_]
        var = np.einsum("ij,jk,ik->i", basis, self.covariance_, basis)
        return mean, np.maximum(var, 0.0)

    def decision_function(self, X):
        """Log-odds of the positive class ``classes_[1]`` under the predictive.

        With ``predictive="moderated"`` this is ``kappa(var_a) * mu_a`` with
        ``kappa = (1 + pi * var_a / 8)^(-1/2)`` (MacKay's approximation); with
        ``"map"`` it is ``mu_a``, the log-odds at the posterior mode. Its sign
        gives :meth:`predict` either way.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Inputs.

        Returns
        -------
        ndarray of shape (n_samples,) or (n_samples, n_classes)
            Log-odds; one column per class (one-vs-rest) for more than two classes.
        """
        check_is_fitted(self)
        if self.classes_.size > 2:
            return self._one_vs_rest("decision_function", X)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        mean, var = self._log_odds_moments(X)
        if self.predictive == "map":
            return mean
        return mean / np.sqrt(1.0 + np.pi * var / 8.0)

    def predict_proba(self, X):
        """Predictive class probabilities, columns ordered as ``classes_``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Inputs.

        Returns
        -------
        ndarray of shape (n_samples, n_classes)
            For a binary problem ``[1 - p, p]`` with ``p = sigmoid(decision)``; for
            more than two classes the one-vs-rest probabilities normalised per row.
        """
        check_is_fitted(self)
        if self.classes_.size > 2:
            return self._one_vs_rest("predict_proba", X)
        p = expit(self.decision_function(X))
        return np.column_stack([1.0 - p, p])

    def predict_log_proba(self, X):
        """Logarithm of :meth:`predict_proba`, computed stably for binary problems.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Inputs.

        Returns
        -------
        ndarray of shape (n_samples, n_classes)
            Log-probabilities, columns ordered as ``classes_``.
        """
        check_is_fitted(self)
        if self.classes_.size > 2:
            with np.errstate(divide="ignore"):
                return np.log(self.predict_proba(X))
        z = self.decision_function(X)
        return np.column_stack([-np.logaddexp(0.0, z), -np.logaddexp(0.0, -z)])

    def predict(self, X):
        """Most probable class for each input.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Inputs.

        Returns
        -------
        ndarray of shape (n_samples,)
            Predicted labels from ``classes_``.
        """
        check_is_fitted(self)
        if self.classes_.size > 2:
            return self._one_vs_rest("predict", X)
        return self.classes_[(self.decision_function(X) > 0.0).astype(int)]
