"""Relevance Vector Machine classifier (sparse Bayesian kernel logistic regression).

The abort-point models M_i of the abort paper (Sec. V) are RVMs: Tipping (2001) with the
Laplace approximation, fitted by the fast marginal-likelihood solver of Tipping & Faul
(2003) (``solver="fast"``) or the original re-estimation (``solver="em"``), predicting with
MacKay's (1992) moderated output.  The model, both solvers, the numerical notes and the
references: docs/replay.md, "The relevance vector machine".
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
from scipy.linalg import lapack
from scipy.special import expit
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.multiclass import OneVsRestClassifier
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data
from threadpoolctl import threadpool_limits

__all__ = ["RelevanceVectorClassifier"]

#: ``alpha`` above this counts as infinite: the basis function is pruned.
ALPHA_MAX = 1e12
#: Log-odds are clipped to this magnitude before the sigmoid.
LOGIT_CLIP = 30.0
#: Two unit-norm basis columns with a cosine above this are treated as duplicates.
ALIGNMENT_MAX = 1.0 - 1e-6
_NEWTON_MAX_ITER = 50
_NEWTON_TOL = 1e-10
_EPS = 1e-12


# --------------------------------------------------------------------------- kernels


def _rbf_kernel(X: np.ndarray, Y: np.ndarray, width: float) -> np.ndarray:
    """Gaussian kernel in Tipping's parametrisation, ``exp(-||x - y||^2 / width^2)``."""
    sq = (
        np.einsum("ij,ij->i", X, X)[:, None]
        + np.einsum("ij,ij->i", Y, Y)[None, :]
        - 2.0 * (X @ Y.T)
    )
    np.maximum(sq, 0.0, out=sq)
    return np.exp(-sq / width**2)


def _default_width(X: np.ndarray) -> float:
    """The ``kernel_width="scale"`` heuristic, ``r = sqrt(n_features * X.var())``.

    With ``K = exp(-d^2 / r^2)`` this is the same kernel as scikit-learn's
    ``SVC(gamma="scale")``, whose ``gamma = 1 / (n_features * X.var())``.
    """
    var = float(X.var()) * X.shape[1]
    return float(np.sqrt(var)) if var > 0.0 else 1.0


# ------------------------------------------------------------- Laplace approximation


def _cholesky(H: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a symmetric positive (semi-)definite ``H``.

    Retries with a diagonal jitter growing from ``1e-10 * mean(diag(H))`` by factors
    of ten when the plain factorisation fails.
    """
    chol, info = lapack.dpotrf(H, lower=1)
    if info == 0:
        return chol
    scale = max(float(np.mean(np.diag(H))), _EPS)
    for power in range(-10, 1):
        chol, info = lapack.dpotrf(H + (10.0**power) * scale * np.eye(H.shape[0]), lower=1)
        if info == 0:
            return chol
    raise np.linalg.LinAlgError("Hessian is not positive definite even with jitter.")


def _cho_solve(chol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``H^-1 rhs`` from the lower Cholesky factor of ``H``."""
    if chol.shape[0] == 0:
        return np.zeros_like(rhs)
    return lapack.dpotrs(chol, rhs, lower=1)[0]


def _tri_solve(chol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``L^-1 rhs`` for the lower triangular ``L``."""
    if chol.shape[0] == 0:
        return np.zeros_like(rhs)
    return lapack.dtrtrs(chol, rhs, lower=1)[0]


def _log_joint(a: np.ndarray, t: np.ndarray, w: np.ndarray, alpha: np.ndarray) -> float:
    """Log of ``P(t | w) p(w | alpha)`` up to a constant (Tipping 2001, Eq. 24).

    Uses ``t log y + (1 - t) log(1 - y) = t a - log(1 + e^a)`` for stability.
    """
    a = np.clip(a, -LOGIT_CLIP, LOGIT_CLIP)
    return float(t @ a - np.logaddexp(0.0, a).sum() - 0.5 * (alpha * w) @ w)


@dataclass
class _Laplace:
    """Gaussian (Laplace) approximation of the weight posterior at the mode.

    ``gram`` is ``Phi^T B Phi`` and ``chol`` the lower Cholesky factor of
    ``H = Phi^T B Phi + A``, so that the posterior covariance is ``Sigma = H^-1``
    (Tipping 2001, Eqs. 25-26).
    """

    mean: np.ndarray
    gram: np.ndarray
    chol: np.ndarray
    y: np.ndarray
    b: np.ndarray

    def covariance(self) -> np.ndarray:
        inv_chol = self.inverse_chol()
        return inv_chol.T @ inv_chol

    def inverse_chol(self) -> np.ndarray:
        """``L^-1``, so that ``Sigma = L^-T L^-1``."""
        if self.chol.shape[0] == 0:
            return np.zeros((0, 0))
        return lapack.dtrtri(self.chol, lower=1)[0]

    def covariance_diagonal(self) -> np.ndarray:
        """``diag(Sigma)``, the posterior variances of the weights."""
        inv_chol = self.inverse_chol()
        return np.einsum("ij,ij->j", inv_chol, inv_chol)


def _curvature(
    Phi: np.ndarray, a: np.ndarray, alpha: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``y = sigma(a)``, ``b = y (1 - y)``, ``Phi^T B Phi`` and ``chol(Phi^T B Phi + A)``."""
    y = expit(np.clip(a, -LOGIT_CLIP, LOGIT_CLIP))
    b = y * (1.0 - y)
    gram = (Phi.T * b) @ Phi
    H = gram.copy()
    H.flat[:: H.shape[0] + 1] += alpha
    return y, b, gram, _cholesky(H)


def _posterior_mode(Phi: np.ndarray, t: np.ndarray, alpha: np.ndarray, w0: np.ndarray) -> _Laplace:
    """Find ``w_MP`` by damped Newton / IRLS and return the Laplace approximation.

    Maximises the log joint of Tipping (2001, Eq. 24),
    ``sum_n [t_n log y_n + (1 - t_n) log(1 - y_n)] - w^T A w / 2``, whose gradient is
    ``Phi^T (t - y) - A w`` and whose negative Hessian is ``Phi^T B Phi + A`` (Eq. 25).
    Steps are halved until the objective does not decrease. Once the squared Newton
    decrement is below ``1e-10`` one last full step is taken, so that even weights
    much smaller than the others are accurate to many digits (the ``alpha`` updates
    divide by ``w_i^2``); ``y`` is updated to it, the curvature (which moves by a
    relative ``1e-5`` at most) is kept from the point before.
    """
    w = w0.astype(float, copy=True)
    a = Phi @ w
    objective = None
    for _ in range(_NEWTON_MAX_ITER):
        y, b, gram, chol = _curvature(Phi, a, alpha)
        gradient = Phi.T @ (t - y) - alpha * w
        step = _cho_solve(chol, gradient)
        if gradient @ step < _NEWTON_TOL:  # squared Newton decrement: quadratic regime
            w = w + step
            y = expit(np.clip(Phi @ w, -LOGIT_CLIP, LOGIT_CLIP))
            return _Laplace(w, gram, chol, y, b)
        if objective is None:
            objective = _log_joint(a, t, w, alpha)
        lr = 1.0
        while True:
            w_new = w + lr * step
            a_new = Phi @ w_new
            objective_new = _log_joint(a_new, t, w_new, alpha)
            if objective_new >= objective or lr < 1e-8:
                break
            lr *= 0.5
        w, a, objective = w_new, a_new, objective_new
    y, b, gram, chol = _curvature(Phi, a, alpha)
    return _Laplace(w, gram, chol, y, b)


# ------------------------------------------------- Tipping & Faul (2003) statistics


def _sparsity_quality(
    Phi: np.ndarray,
    Phi_sq: np.ndarray,
    t: np.ndarray,
    active: np.ndarray,
    alpha: np.ndarray,
    post: _Laplace,
) -> tuple[np.ndarray, np.ndarray]:
    """Sparsity factors ``s_i`` and quality factors ``q_i`` of all basis functions.

    Tipping & Faul (2003) define, with ``C = B^-1 + Phi A^-1 Phi^T`` the covariance of
    the (linearised) marginal likelihood and ``C_-i`` the same without basis ``i``,
    ``s_i = phi_i^T C_-i^-1 phi_i`` and ``q_i = phi_i^T C_-i^-1 t_hat``. They are
    obtained from ``S_i = phi_i^T C^-1 phi_i`` and ``Q_i = phi_i^T C^-1 t_hat``, which
    under the Laplace approximation are

    ``S_i = phi_i^T B phi_i - phi_i^T B Phi Sigma Phi^T B phi_i`` and
    ``Q_i = phi_i^T B t_hat - phi_i^T B Phi Sigma Phi^T B t_hat = phi_i^T (t - y)``

    (the last identity holds at the posterior mode, where ``Phi^T (t - y) = A w_MP``).
    For a basis function outside the model ``s_i = S_i`` and ``q_i = Q_i``; inside it,
    see :func:`_in_model_factors`. Costs one pass over ``Phi`` and ``Phi**2``.
    """
    # One pass over Phi gives Q = Phi^T (t - y) and Phi^T B Phi_active together.
    products = Phi.T @ np.column_stack([t - post.y, Phi[:, active] * post.b[:, None]])
    Q = products[:, 0]
    S = Phi_sq.T @ post.b
    if active.size:
        Z = _tri_solve(post.chol, np.ascontiguousarray(products[:, 1:].T))
        S -= np.einsum("ij,ij->j", Z, Z)
        np.maximum(S, _EPS, out=S)
        S[active], Q[active] = _in_model_factors(S[active], Q[active], alpha, post)
    return S, Q


def _active_sparsity_quality(
    Phi_active: np.ndarray, t: np.ndarray, alpha: np.ndarray, post: _Laplace
) -> tuple[np.ndarray, np.ndarray]:
    """``s_i, q_i`` of the basis functions in the model only, without a pass over all
    candidates: ``Phi_active^T B Phi_active`` is already known from the Newton step."""
    Q = Phi_active.T @ (t - post.y)
    Z = _tri_solve(post.chol, post.gram)
    S = np.maximum(np.diag(post.gram) - np.einsum("ij,ij->j", Z, Z), _EPS)
    return _in_model_factors(S, Q, alpha, post)


def _in_model_factors(
    S: np.ndarray, Q: np.ndarray, alpha: np.ndarray, post: _Laplace
) -> tuple[np.ndarray, np.ndarray]:
    """``s_i = alpha_i S_i / (alpha_i - S_i)``, ``q_i = alpha_i Q_i / (alpha_i - S_i)``.

    For well-determined weights (``gamma_i = 1 - alpha_i Sigma_ii > 1/2``) ``S_i`` is
    a small difference of large numbers, and the equivalent forms
    ``s_i = 1 / Sigma_ii - alpha_i`` and ``q_i = w_i / Sigma_ii`` are used instead.
    """
    sigma_diag = post.covariance_diagonal()
    determined = alpha * sigma_diag < 0.5
    denominator = np.maximum(alpha - S, _EPS)
    s = np.where(determined, 1.0 / sigma_diag - alpha, alpha * S / denominator)
    q = np.where(determined, post.mean / sigma_diag, alpha * Q / denominator)
    return np.maximum(s, _EPS), q


def _ell(alpha: np.ndarray, s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Part of the log marginal likelihood that depends on one ``alpha_i``.

    ``l(alpha_i) = [log alpha_i - log(alpha_i + s_i) + q_i^2 / (alpha_i + s_i)] / 2``
    (Tipping & Faul 2003, Sec. 2); ``l(inf) = 0``.
    """
    return 0.5 * (-np.log1p(s / alpha) + q**2 / (alpha + s))


@dataclass
class _Move:
    kind: str  # "add", "reestimate", "delete" or "converged"
    index: int = -1
    alpha: float = np.inf
    gain: float = 0.0  # increase of the log marginal likelihood
    best_add_gain: float = -np.inf  # largest gain of any addition on offer


def _choose_move(
    s: np.ndarray,
    q: np.ndarray,
    active: np.ndarray,
    alpha: np.ndarray,
    blocked: np.ndarray,
    tol: float,
) -> _Move:
    """Pick the add / re-estimate / delete move with the largest likelihood gain.

    With ``theta_i = q_i^2 - s_i`` the optimal ``alpha_i`` is ``s_i^2 / theta_i`` if
    ``theta_i > 0`` and infinite otherwise (Tipping & Faul 2003, Sec. 3), giving:
    re-estimate (in model, ``theta_i > 0``), add (out of model, ``theta_i > 0``) or
    delete (in model, ``theta_i <= 0``). The gain of each move is
    ``l(alpha_new) - l(alpha_old)``. Candidates in ``blocked`` (duplicates of a basis
    function already in the model) are never added. Iteration has converged when no
    basis function is to be added or deleted and every re-estimate changes
    ``log alpha`` by less than ``tol``.
    """
    theta = q**2 - s
    positive = theta > 0.0
    alpha_opt = np.full(s.shape, np.inf)
    alpha_opt[positive] = s[positive] ** 2 / theta[positive]
    alpha_opt[alpha_opt > ALPHA_MAX] = np.inf

    in_model = np.zeros(s.shape, dtype=bool)
    in_model[active] = True
    gain = np.full(s.shape, -np.inf)
    add = ~in_model & ~blocked & np.isfinite(alpha_opt)
    gain[add] = _ell(alpha_opt[add], s[add], q[add])

    new = alpha_opt[active]
    keep = np.isfinite(new)
    ell_new = np.zeros(active.size)
    ell_new[keep] = _ell(new[keep], s[active][keep], q[active][keep])
    gain[active] = ell_new - _ell(alpha, s[active], q[active])

    log_change = np.abs(np.log(new[keep]) - np.log(alpha[keep]))
    if not add.any() and keep.all() and (log_change.size == 0 or log_change.max() < tol):
        return _Move("converged")
    index = int(np.argmax(gain))
    if not np.isfinite(gain[index]):
        return _Move("converged")
    if not in_model[index]:
        kind = "add"
    else:
        kind = "reestimate" if np.isfinite(alpha_opt[index]) else "delete"
    best_add = float(gain[add].max()) if add.any() else -np.inf
    return _Move(kind, index, float(alpha_opt[index]), float(gain[index]), best_add)


# ------------------------------------------------------------------------ solvers


@dataclass
class _Fit:
    active: np.ndarray  # indices of basis columns kept, increasing
    alpha: np.ndarray
    post: _Laplace
    n_iter: int
    converged: bool


def _fit_fast(Phi: np.ndarray, t: np.ndarray, max_iter: int, tol: float) -> _Fit:
    """Sequential sparse Bayesian learning of Tipping & Faul (2003).

    Starts from the empty model (``y = 1/2`` everywhere). Every iteration re-finds the
    posterior mode for the current ``alpha`` (warm-started), computes ``s_i, q_i`` and
    applies the single move with the largest likelihood gain. Scoring all candidates
    costs a pass over ``Phi`` (``O(N^2 n_active)``), scoring only the functions in the
    model costs ``O(N n_active^2)``. So after a full scoring chose a re-estimation, the
    following iterations score only the model's own functions for as long as their
    best gain beats the best addition seen at the last full scoring, no function is
    deleted and their ``alpha`` have not settled; then all candidates are scored
    again. This is a choice of candidate order, which Tipping & Faul leave open; the
    iteration still only stops when a full scoring finds nothing left to do. The
    cosines between every column and the columns in the model are kept up to date so
    that (near-)duplicate basis functions, e.g. from repeated training points, are not
    added twice.
    """
    n_basis = Phi.shape[1]
    Phi_sq = Phi**2
    active = np.zeros(0, dtype=np.intp)
    alpha = np.zeros(0)
    cosines = np.zeros((n_basis, 0))  # Phi^T Phi[:, active], unit-norm columns
    post = _posterior_mode(Phi[:, active], t, alpha, np.zeros(0))
    score_all = True
    best_add_gain = -np.inf
    converged = False
    n_iter = 0
    while n_iter < max_iter:
        n_iter += 1
        if score_all:
            s, q = _sparsity_quality(Phi, Phi_sq, t, active, alpha, post)
            blocked = (cosines > ALIGNMENT_MAX).any(axis=1)
            move = _choose_move(s, q, active, alpha, blocked, tol)
            if move.kind == "converged":
                converged = True
                break
            best_add_gain = move.best_add_gain
            score_all = move.kind != "reestimate"
        else:
            s, q = _active_sparsity_quality(Phi[:, active], t, alpha, post)
            everything = np.arange(active.size)
            move = _choose_move(s, q, everything, alpha, np.zeros(active.size, bool), tol)
            if move.kind == "converged" or move.gain < best_add_gain:
                score_all = True  # nothing better left among the model's own functions
                continue
            move.index = int(active[move.index])
            score_all = move.kind == "delete"
        active, alpha, w, cosines = _apply_move(Phi, move, active, alpha, post.mean, cosines)
        post = _posterior_mode(Phi[:, active], t, alpha, w)
    return _Fit(active, alpha, post, n_iter, converged)


def _apply_move(
    Phi: np.ndarray,
    move: _Move,
    active: np.ndarray,
    alpha: np.ndarray,
    w: np.ndarray,
    cosines: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Add, delete or re-estimate one basis function; new weights start at zero."""
    position = int(np.searchsorted(active, move.index))
    if move.kind == "add":
        return (
            np.insert(active, position, move.index),
            np.insert(alpha, position, move.alpha),
            np.insert(w, position, 0.0),
            np.insert(cosines, position, Phi.T @ Phi[:, move.index], axis=1),
        )
    if move.kind == "delete":
        return (
            np.delete(active, position),
            np.delete(alpha, position),
            np.delete(w, position),
            np.delete(cosines, position, axis=1),
        )
    alpha = alpha.copy()
    alpha[position] = move.alpha
    return active, alpha, w, cosines


def _fit_em(Phi: np.ndarray, t: np.ndarray, max_iter: int, tol: float) -> _Fit:
    """Original re-estimation scheme of Tipping (2001).

    All basis functions start in the model with ``alpha_i = 1`` (unit-norm columns).
    Each iteration finds the Laplace posterior, sets ``gamma_i = 1 - alpha_i Sigma_ii``
    and ``alpha_i <- gamma_i / mu_i^2`` (Tipping 2001, Eq. 16), and prunes ``alpha_i > 1e12``.
    Converged when ``log alpha`` changes by less than ``tol`` for all kept functions.
    """
    n_basis = Phi.shape[1]
    active = np.arange(n_basis)
    alpha = np.ones(n_basis)
    w = np.zeros(n_basis)
    converged = False
    n_iter = 0
    while n_iter < max_iter:
        n_iter += 1
        post = _posterior_mode(Phi[:, active], t, alpha, w)
        sigma_diag = post.covariance_diagonal()
        gamma = np.clip(1.0 - alpha * sigma_diag, _EPS, 1.0)
        with np.errstate(divide="ignore"):
            alpha_new = gamma / post.mean**2
        keep = alpha_new <= ALPHA_MAX
        if not keep.any():  # keep the single most relevant function
            keep[np.argmin(alpha_new)] = True
            alpha_new = np.minimum(alpha_new, ALPHA_MAX)
        change = np.abs(np.log(alpha_new[keep]) - np.log(alpha[keep]))
        done = keep.all() and change.max() < tol
        active, alpha, w = active[keep], alpha_new[keep], post.mean[keep]
        if done:
            converged = True
            break
    post = _posterior_mode(Phi[:, active], t, alpha, w)
    return _Fit(active, alpha, post, n_iter, converged)


_SOLVERS = {"fast": _fit_fast, "em": _fit_em}


# ---------------------------------------------------------------------- estimator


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
    >>> from replay.rvm import RelevanceVectorClassifier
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
            (_default_width(X) if self.kernel_width == "scale" else float(self.kernel_width))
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
        if self.solver not in _SOLVERS:
            raise ValueError(f"solver must be one of {sorted(_SOLVERS)}, got {self.solver!r}.")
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
            return _rbf_kernel(X, Y, self.kernel_width_)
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
            result = _SOLVERS[self.solver](Phi / norms, t, self.max_iter, self.tol)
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
