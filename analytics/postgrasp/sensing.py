"""The sensing model ``P(x|z)``: prior KDE and GP likelihood (post-grasp paper, Eq. 2).

The belief over the in-hand state ``x`` given the end-of-grasp encoders ``z``; the
modelling choices (diagonal likelihood, ``sigma(x)`` from log squared residuals, KDE
bandwidth) are in docs/postgrasp.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from grasplog.analytics.postgrasp.gp import fit_gp, new_gp, out_of_fold_residuals, subsample
from grasplog.analytics.postgrasp.grid import StateGrid, as_states, check_count
from grasplog.schemas.ground.errors import DataError
from scipy.special import digamma
from scipy.stats import gaussian_kde

_LOG_CHI2_1_MEAN = float(digamma(0.5) + np.log(2.0))  # E[log(eps^2)], eps ~ N(0, 1)


def kde_prior(x: np.ndarray, grid: StateGrid, bandwidth: float | str | None = None) -> np.ndarray:
    """State prior ``P(x)`` on the grid by kernel density estimation (post-grasp paper, Sec. II-A).

    Parameters
    ----------
    x : array, shape (N, d)
        Training states.
    grid : StateGrid
    bandwidth : float or str, optional
        ``bw_method`` of :class:`scipy.stats.gaussian_kde` (Scott's rule by default).

    Returns
    -------
    array, shape (G,)
        Density normalised so that ``sum * grid.cell_volume == 1``.

    Notes
    -----
    The kernel covariance is fitted on the data as given; periodic dimensions are then
    handled by summing the kernel over the copies of the data shifted by ``-L, 0, +L``.
    """
    x = grid.wrap_states(as_states(x, grid, "training states"))
    check_count(len(x), "prior KDE")
    centred = x.copy()
    for k in range(grid.d):
        if grid.periodic[k]:  # bandwidth from the data unwrapped around its circular mean
            a = 2 * np.pi * (x[:, k] - grid.lower[k]) / grid.width[k]
            mean = np.angle(np.exp(1j * a).mean()) * grid.width[k] / (2 * np.pi)
            centred[:, k] = grid.wrap_errors_1d(x[:, k] - grid.lower[k] - mean, k)
    try:
        cov = np.atleast_2d(gaussian_kde(centred.T, bw_method=bandwidth).covariance)
        inv = np.linalg.inv(cov)
    except np.linalg.LinAlgError as exc:
        raise DataError(
            "prior KDE: the training states do not spread in every dimension (singular "
            "covariance); vary the state in all grid dimensions or drop a dimension"
        ) from exc
    shifts = [(-1, 0, 1) if grid.periodic[k] else (0,) for k in range(grid.d)]
    offsets = np.stack([m.ravel() for m in np.meshgrid(*shifts, indexing="ij")], 1)
    copies = np.concatenate([x + o * grid.width for o in offsets])
    pts = grid.points()
    density = np.zeros(len(pts))
    for start in range(0, len(pts), 512):
        diff = pts[start : start + 512, None, :] - copies[None, :, :]
        m2 = np.einsum("gni,ij,gnj->gn", diff, inv, diff)
        density[start : start + 512] = np.exp(-0.5 * m2).sum(axis=1)
    total = density.sum() * grid.cell_volume
    if not total > 0:
        raise DataError("prior KDE is zero on the whole grid: do the states lie inside it?")
    return density / total


@dataclass
class SensingModel:
    """``P(x|z) ∝ N(z; mu(x), sigma(x)^2) P(x)`` on a state grid (post-grasp paper, Eq. 2).

    Parameters
    ----------
    grid : StateGrid
        Where the posterior is evaluated.
    prior_bandwidth : float or str, optional
        KDE bandwidth (``bw_method`` of :class:`scipy.stats.gaussian_kde`).
    max_gp_samples : int or None
        GP fits cost ``O(N^3)``; at most this many (randomly chosen) samples train the
        GPs. The prior KDE always uses all samples.
    seed : int
        Seed of the subsample and of the GP optimiser.

    Notes
    -----
    The likelihood is a diagonal Gaussian across sensor dimensions; see docs/postgrasp.md
    for how ``sigma(x)`` is estimated.
    """

    grid: StateGrid
    prior_bandwidth: float | str | None = None
    max_gp_samples: int | None = 1000
    seed: int = 0
    prior: np.ndarray | None = field(default=None, init=False)
    mu_grid: np.ndarray | None = field(default=None, init=False)
    #: likelihood std on the grid: sensor noise sigma(x) combined with the GP's own
    #: uncertainty about mu(x) (large away from the training states)
    sigma_grid: np.ndarray | None = field(default=None, init=False)
    _mu_gps: list = field(default_factory=list, init=False, repr=False)
    _sigma_gps: list = field(default_factory=list, init=False, repr=False)
    _scales: list = field(default_factory=list, init=False, repr=False)

    def fit(self, x: np.ndarray, z: np.ndarray) -> SensingModel:
        """Fit ``P(x)``, ``mu(x)`` and ``sigma(x)`` from training grasps.

        Parameters
        ----------
        x : array, shape (N, d)
            True states (ground-truth pose of the held marker), inside the grid bounds.
        z : array, shape (N, m)
            Sensor values (end-of-grasp encoders) of the same grasps.
        """
        grid = self.grid
        x = grid.wrap_states(as_states(x, grid, "training states"))
        z = np.asarray(z, dtype=float)
        if z.ndim == 1:
            z = z[:, None]
        if z.ndim != 2 or z.shape[0] != x.shape[0]:
            raise DataError(
                f"sensor values must have shape (N, m) with N = {x.shape[0]} (one row per "
                f"training state), got {z.shape}"
            )
        if not np.all(np.isfinite(z)):
            raise DataError("sensor values contain NaN or infinite values: drop those grasps")
        check_count(len(x), "sensing model")
        lo, hi = np.asarray(grid.lower), np.asarray(grid.upper)
        inside = (x >= lo) & (x <= hi)
        if not inside.all():
            raise DataError(
                f"{int((~inside.all(axis=1)).sum())} training states lie outside the grid "
                "bounds: widen the StateGrid or drop them"
            )
        self.prior = kde_prior(x, grid, self.prior_bandwidth)
        idx = subsample(len(x), self.max_gp_samples, self.seed)
        feats, feats_grid = grid.features(x), grid.features(grid.points())
        self._mu_gps, self._sigma_gps, self._scales = [], [], []
        mu_grid, sigma_grid = [], []
        for j in range(z.shape[1]):
            zj = z[:, j]
            scale = float(np.std(zj)) or 1.0
            gp_mu = fit_gp(new_gp(feats.shape[1], self.seed), feats[idx], zj[idx])
            # residuals of held-out folds: in-sample residuals of a GP are shrunk towards
            # zero (the mean interpolates its own data), which made sigma(x) far too small
            resid = out_of_fold_residuals(feats[idx], zj[idx], self.seed, gp_mu.kernel_)
            resid2 = resid**2 + (1e-6 * scale) ** 2
            gp_sig = fit_gp(new_gp(feats.shape[1], self.seed), feats[idx], np.log(resid2))
            self._mu_gps.append(gp_mu)
            self._sigma_gps.append(gp_sig)
            self._scales.append(scale)
            mean, mean_std = gp_mu.predict(feats_grid, return_std=True)
            mu_grid.append(mean)
            noise = self._sigma_from_log(gp_sig.predict(feats_grid), scale)
            # the likelihood also carries the uncertainty of mu(x) itself, large where no
            # training grasp was seen (grid edges), so those cells cannot win by accident
            sigma_grid.append(np.hypot(noise, mean_std))
        self.mu_grid = np.stack(mu_grid, axis=1)
        self.sigma_grid = np.stack(sigma_grid, axis=1)
        return self

    @staticmethod
    def _sigma_from_log(log_r2: np.ndarray, scale: float) -> np.ndarray:
        """``sigma`` from the predicted ``E[log r^2]``, bias-corrected and floored."""
        return np.maximum(np.exp(0.5 * (log_r2 - _LOG_CHI2_1_MEAN)), 1e-6 * scale)

    def _require_fit(self) -> None:
        if self.mu_grid is None:
            raise DataError("SensingModel is not fitted: call fit(x, z) first")

    @property
    def n_sensors(self) -> int:
        """Number ``m`` of sensor dimensions."""
        self._require_fit()
        return self.mu_grid.shape[1]

    def mu(self, x: np.ndarray) -> np.ndarray:
        """Mean sensor value ``mu(x)``, shape ``(N, m)``."""
        self._require_fit()
        f = self.grid.features(self.grid.wrap_states(as_states(x, self.grid)))
        return np.stack([gp.predict(f) for gp in self._mu_gps], axis=1)

    def sigma(self, x: np.ndarray) -> np.ndarray:
        """Sensor noise standard deviation ``sigma(x)``, shape ``(N, m)``."""
        self._require_fit()
        f = self.grid.features(self.grid.wrap_states(as_states(x, self.grid)))
        return np.stack(
            [
                self._sigma_from_log(gp.predict(f), s)
                for gp, s in zip(self._sigma_gps, self._scales, strict=True)
            ],
            axis=1,
        )

    def _as_sensors(self, z: np.ndarray) -> tuple[np.ndarray, bool]:
        z = np.asarray(z, dtype=float)
        single = z.ndim == 1
        z = np.atleast_2d(z)
        if z.ndim != 2 or z.shape[1] != self.n_sensors:
            raise DataError(
                f"sensor readings must have {self.n_sensors} values (as in training), "
                f"got shape {np.shape(z)}"
            )
        if not np.all(np.isfinite(z)):
            raise DataError("sensor readings contain NaN or infinite values")
        return z, single

    def log_likelihood(self, z: np.ndarray) -> np.ndarray:
        """``log N(z; mu(x_g), sigma(x_g)^2)`` at every grid cell, shape ``(G,)`` or ``(B, G)``."""
        self._require_fit()
        zz, single = self._as_sensors(z)
        u = (zz[:, None, :] - self.mu_grid[None]) / self.sigma_grid[None]
        ll = -0.5 * np.sum(u**2, axis=2) - np.sum(np.log(self.sigma_grid), axis=1)[None]
        ll -= 0.5 * self.n_sensors * np.log(2 * np.pi)
        return ll[0] if single else ll

    def posterior(self, z: np.ndarray) -> np.ndarray:
        """Posterior density ``P(x|z)`` on the grid (post-grasp paper, Eq. 2), normalised there.

        Parameters
        ----------
        z : array, shape (m,) or (B, m)

        Returns
        -------
        array, shape (G,) or (B, G)
            ``sum(posterior) * grid.cell_volume == 1`` for every reading.
        """
        ll = np.atleast_2d(self.log_likelihood(z))
        logp = ll + np.log(self.prior + 1e-300)[None]
        logp -= logp.max(axis=1, keepdims=True)
        p = np.exp(logp)
        p /= p.sum(axis=1, keepdims=True) * self.grid.cell_volume
        return p[0] if np.ndim(z) == 1 else p

    def most_likely(self, z: np.ndarray) -> np.ndarray:
        """Grid state of highest posterior density, shape ``(d,)`` or ``(B, d)``."""
        post = self.posterior(z)
        return self.grid.points()[np.argmax(post, axis=-1)]
