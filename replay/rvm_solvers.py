"""The relevance vector machine's solvers: Tipping & Faul's (2003) fast marginal-likelihood
maximisation (sparsity and quality factors, add / re-estimate / delete moves) and the
original re-estimation of Tipping (2001).  The maths: docs/replay.md, "The relevance
vector machine"."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from grasplog.replay.rvm_laplace import (
    ALIGNMENT_MAX,
    ALPHA_MAX,
    EPS,
    Laplace,
    posterior_mode,
    tri_solve,
)


def _sparsity_quality(
    Phi: np.ndarray,
    Phi_sq: np.ndarray,
    t: np.ndarray,
    active: np.ndarray,
    alpha: np.ndarray,
    post: Laplace,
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
        Z = tri_solve(post.chol, np.ascontiguousarray(products[:, 1:].T))
        S -= np.einsum("ij,ij->j", Z, Z)
        np.maximum(S, EPS, out=S)
        S[active], Q[active] = _in_model_factors(S[active], Q[active], alpha, post)
    return S, Q


def _active_sparsity_quality(
    Phi_active: np.ndarray, t: np.ndarray, alpha: np.ndarray, post: Laplace
) -> tuple[np.ndarray, np.ndarray]:
    """``s_i, q_i`` of the basis functions in the model only, without a pass over all
    candidates: ``Phi_active^T B Phi_active`` is already known from the Newton step."""
    Q = Phi_active.T @ (t - post.y)
    Z = tri_solve(post.chol, post.gram)
    S = np.maximum(np.diag(post.gram) - np.einsum("ij,ij->j", Z, Z), EPS)
    return _in_model_factors(S, Q, alpha, post)


def _in_model_factors(
    S: np.ndarray, Q: np.ndarray, alpha: np.ndarray, post: Laplace
) -> tuple[np.ndarray, np.ndarray]:
    """``s_i = alpha_i S_i / (alpha_i - S_i)``, ``q_i = alpha_i Q_i / (alpha_i - S_i)``.

    For well-determined weights (``gamma_i = 1 - alpha_i Sigma_ii > 1/2``) ``S_i`` is
    a small difference of large numbers, and the equivalent forms
    ``s_i = 1 / Sigma_ii - alpha_i`` and ``q_i = w_i / Sigma_ii`` are used instead.
    """
    sigma_diag = post.covariance_diagonal()
    determined = alpha * sigma_diag < 0.5
    denominator = np.maximum(alpha - S, EPS)
    s = np.where(determined, 1.0 / sigma_diag - alpha, alpha * S / denominator)
    q = np.where(determined, post.mean / sigma_diag, alpha * Q / denominator)
    return np.maximum(s, EPS), q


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


@dataclass
class _Fit:
    active: np.ndarray  # indices of basis columns kept, increasing
    alpha: np.ndarray
    post: Laplace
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
    post = posterior_mode(Phi[:, active], t, alpha, np.zeros(0))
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
        post = posterior_mode(Phi[:, active], t, alpha, w)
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
        post = posterior_mode(Phi[:, active], t, alpha, w)
        sigma_diag = post.covariance_diagonal()
        gamma = np.clip(1.0 - alpha * sigma_diag, EPS, 1.0)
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
    post = posterior_mode(Phi[:, active], t, alpha, w)
    return _Fit(active, alpha, post, n_iter, converged)


SOLVERS = {"fast": _fit_fast, "em": _fit_em}
