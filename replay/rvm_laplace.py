"""The Laplace approximation of the relevance vector machine (Tipping 2001, Sec. 4 / Appendix): the
RBF kernel, the posterior mode of the weights by Newton iterations, and its curvature.
The maths: docs/replay.md, "The relevance vector machine"."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack
from scipy.special import expit

#: ``alpha`` above this counts as infinite: the basis function is pruned.
ALPHA_MAX = 1e12


#: Log-odds are clipped to this magnitude before the sigmoid.
LOGIT_CLIP = 30.0


#: Two unit-norm basis columns with a cosine above this are treated as duplicates.
ALIGNMENT_MAX = 1.0 - 1e-6


_NEWTON_MAX_ITER = 50


_NEWTON_TOL = 1e-10


EPS = 1e-12


def rbf_kernel(X: np.ndarray, Y: np.ndarray, width: float) -> np.ndarray:
    """Gaussian kernel in Tipping's parametrisation, ``exp(-||x - y||^2 / width^2)``."""
    sq = (
        np.einsum("ij,ij->i", X, X)[:, None]
        + np.einsum("ij,ij->i", Y, Y)[None, :]
        - 2.0 * (X @ Y.T)
    )
    np.maximum(sq, 0.0, out=sq)
    return np.exp(-sq / width**2)


def default_width(X: np.ndarray) -> float:
    """The ``kernel_width="scale"`` heuristic, ``r = sqrt(n_features * X.var())``.

    With ``K = exp(-d^2 / r^2)`` this is the same kernel as scikit-learn's
    ``SVC(gamma="scale")``, whose ``gamma = 1 / (n_features * X.var())``.
    """
    var = float(X.var()) * X.shape[1]
    return float(np.sqrt(var)) if var > 0.0 else 1.0


def _cholesky(H: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a symmetric positive (semi-)definite ``H``.

    Retries with a diagonal jitter growing from ``1e-10 * mean(diag(H))`` by factors
    of ten when the plain factorisation fails.
    """
    chol, info = lapack.dpotrf(H, lower=1)
    if info == 0:
        return chol
    scale = max(float(np.mean(np.diag(H))), EPS)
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


def tri_solve(chol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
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
class Laplace:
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


def posterior_mode(Phi: np.ndarray, t: np.ndarray, alpha: np.ndarray, w0: np.ndarray) -> Laplace:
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
            return Laplace(w, gram, chol, y, b)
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
    return Laplace(w, gram, chol, y, b)
