"""Gaussian-process regressors shared by the sensing model and the task requirement.

Post-grasp paper, Sec. II-A (``mu(x)``, ``sigma(x)``) and Sec. II-B (``phi``): scikit-learn
GPs with a constant * anisotropic RBF + white-noise kernel (docs/postgrasp.md).
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel


def fit_gp(gp: GaussianProcessRegressor, f: np.ndarray, y: np.ndarray) -> GaussianProcessRegressor:
    """Fit ``gp``; hyperparameters at their bounds are expected (irrelevant features)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return gp.fit(f, y)


def new_gp(n_features: int, seed: int, normalize_y: bool = True) -> GaussianProcessRegressor:
    """GP regressor with a constant * anisotropic RBF + white-noise kernel."""
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(
        np.full(n_features, 0.2), (1e-3, 1e2)
    ) + WhiteKernel(0.1, (1e-8, 1e1))
    return GaussianProcessRegressor(kernel=kernel, normalize_y=normalize_y, random_state=seed)


def out_of_fold_residuals(
    f: np.ndarray, y: np.ndarray, seed: int, kernel=None, folds: int = 5
) -> np.ndarray:
    """``y - mu(f)`` with each sample predicted by a GP that did not see it (k-fold).

    With ``kernel`` (the hyperparameters already fitted on all samples) each fold is one
    GP solve with that kernel kept fixed, not a new hyperparameter search.
    """
    resid = np.empty_like(y, dtype=float)
    order = np.random.default_rng([seed, 0xF0]).permutation(len(y))
    for part in np.array_split(order, min(folds, len(y))):
        keep = np.setdiff1d(order, part)
        if kernel is None:
            gp = new_gp(f.shape[1], seed)
        else:
            gp = GaussianProcessRegressor(kernel=kernel, normalize_y=True, optimizer=None)
        gp = fit_gp(gp, f[keep], y[keep])
        resid[part] = y[part] - gp.predict(f[part])
    return resid


def subsample(n: int, max_samples: int | None, seed: int) -> np.ndarray:
    """Indices of at most ``max_samples`` of ``n`` samples (all, in order, if fewer)."""
    if max_samples is None or n <= max_samples:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, max_samples, replace=False))
