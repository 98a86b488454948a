"""Post-grasp statistical framework (Paolini, Rodriguez, Srinivasa, Mason).

"A Data-Driven Statistical Framework for Post-Grasp Manipulation": the robot learns

* a **sensing model** ``P(x|z)`` of the grasp state ``x`` (pose of the held marker in
  the palm) given the hand's encoders ``z`` at the end of the grasp (Section II-A, Eq. 2),
* a **task requirement** ``phi(x - p)``: the Bernoulli success parameter of the
  state-parameterised action ``a_p`` as a function of the state error (Section II-B),

and combines them into ``P(a_p = 1|z)`` for every candidate ``p`` (Section II-C, Eq. 3),
picking the best action or aborting. Section III's validation (Fig. 4) is covered by
:func:`calibration_table` and :func:`rejection_curve`.

Everything here is pure computation on arrays over a regular :class:`StateGrid` of
dimension ``d = 1..3``; periodic dimensions (angles) are supported throughout: their
differences are wrapped, the prior KDE wraps copies of the data, and the Gaussian
processes see a periodic dimension through a ``(cos, sin)`` embedding.

Modelling choices (documented simplifications)
----------------------------------------------
* The likelihood ``N(z; mu(x), sigma(x)^2)`` is a **diagonal** Gaussian across sensor
  dimensions (one GP per sensor dimension for ``mu`` and one for ``sigma``).
* ``sigma(x)`` comes from a GP on the log squared (in-sample) residuals of the ``mu``
  GP, corrected for the bias ``E[log chi2_1] = digamma(1/2) + log 2`` of the log of a
  squared Gaussian. In-sample residuals are slightly shrunk by the GP's smoothing, so
  ``sigma`` is slightly underestimated when the data are few.
* ``phi`` is a GP **regression** on the 0/1 outcomes with zero prior mean (far from any
  trial the requirement reverts to "fails"), clipped to ``[0, 1]``; the WhiteKernel
  absorbs the Bernoulli noise. This is what the paper calls regressing the Bernoulli
  parameter with a GP; it is faster and deterministic compared with a GP classifier.
* The prior KDE uses Scott's rule on the (unwrapped) data and ignores the boundary of
  non-periodic dimensions; the posterior is normalised on the grid a posteriori, as in
  the paper, so leaked mass does not matter.
* Eq. 3 is evaluated as a Riemann sum over cell centres. The ``(G, G)`` requirement
  matrix ``phi(x_g - p_h)`` is built by evaluating ``phi`` once on the lattice of grid
  differences (at most ``prod(2 n_i - 1)`` points) and indexing; its memory is ``G^2``
  floats, so keep ``G`` below ~5000 cells (e.g. 16 x 16 x 16).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.special import digamma
from scipy.stats import gaussian_kde
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from analytics.stats import wilson_interval
from schemas.ground.errors import DataError
from schemas.ground.inhand import action_error, wrap_axis

MIN_SAMPLES = 5
"""Fewest training samples any model here accepts."""

_LOG_CHI2_1_MEAN = float(digamma(0.5) + np.log(2.0))  # E[log(eps^2)], eps ~ N(0, 1)


# --------------------------------------------------------------------------- state grid


@dataclass(frozen=True)
class StateGrid:
    """Regular grid of cell centres over the state space ``X`` (``d = 1..3``).

    Parameters
    ----------
    lower, upper : sequence of float
        Per-dimension bounds. A periodic dimension has period ``upper - lower``
        (e.g. an axis angle in ``[0, pi)``).
    shape : sequence of int
        Number of cells per dimension.
    periodic : sequence of bool, optional
        Which dimensions wrap around; none by default.

    Notes
    -----
    Grid points are the cell centres ``lower + (i + 1/2) h`` with ``h = (upper -
    lower) / n``; densities on the grid integrate as ``sum(density) * cell_volume``.
    Points are flattened in C order (last dimension fastest).
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    shape: tuple[int, ...]
    periodic: tuple[bool, ...] = ()

    def __post_init__(self) -> None:
        lower = tuple(float(v) for v in np.atleast_1d(self.lower))
        upper = tuple(float(v) for v in np.atleast_1d(self.upper))
        shape = tuple(int(v) for v in np.atleast_1d(self.shape))
        periodic = tuple(bool(v) for v in self.periodic) or (False,) * len(shape)
        if not 1 <= len(shape) <= 3:
            raise DataError(f"StateGrid supports 1 to 3 dimensions, got {len(shape)}")
        if not len(lower) == len(upper) == len(shape) == len(periodic):
            raise DataError(
                "StateGrid: lower, upper, shape and periodic must have one entry per "
                f"dimension (got {len(lower)}, {len(upper)}, {len(shape)}, {len(periodic)})"
            )
        if not all(np.isfinite(lower + upper)) or any(
            u <= lo for lo, u in zip(lower, upper, strict=True)
        ):
            raise DataError("StateGrid: every upper bound must be finite and above its lower")
        if any(n < 2 for n in shape):
            raise DataError("StateGrid: use at least 2 cells per dimension")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "periodic", periodic)

    @property
    def d(self) -> int:
        """Dimension of the state space."""
        return len(self.shape)

    @property
    def size(self) -> int:
        """Number of grid cells ``G``."""
        return int(np.prod(self.shape))

    @property
    def width(self) -> np.ndarray:
        """Per-dimension extent (the period of a periodic dimension)."""
        return np.subtract(self.upper, self.lower)

    @property
    def spacing(self) -> np.ndarray:
        """Per-dimension cell size ``h``."""
        return self.width / np.asarray(self.shape)

    @property
    def cell_volume(self) -> float:
        """Volume ``dx`` of one cell (the Riemann weight of Eq. 3)."""
        return float(np.prod(self.spacing))

    def axes(self) -> list[np.ndarray]:
        """Cell centres along each dimension."""
        return [
            lo + (np.arange(n) + 0.5) * h
            for lo, n, h in zip(self.lower, self.shape, self.spacing, strict=True)
        ]

    def point(self, index: int) -> np.ndarray:
        """The cell centre of flat (C-order) grid index ``index``, shape ``(d,)``."""
        cell = np.unravel_index(int(index), self.shape)
        return np.asarray(self.lower) + (np.asarray(cell) + 0.5) * self.spacing

    def points(self) -> np.ndarray:
        """All cell centres, shape ``(G, d)``."""
        mesh = np.meshgrid(*self.axes(), indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    def wrap_errors(self, errors: np.ndarray) -> np.ndarray:
        """Map differences ``x - p`` of periodic dimensions into ``[-L/2, L/2)``."""
        e = np.array(errors, dtype=float, copy=True)
        for k in range(self.d):
            if self.periodic[k]:
                e[..., k] = self.wrap_errors_1d(e[..., k], k)
        return e

    def wrap_errors_1d(self, e: np.ndarray, k: int) -> np.ndarray:
        """Wrap differences along periodic dimension ``k`` into ``[-L/2, L/2)``."""
        L = self.width[k]
        return (e + L / 2) % L - L / 2

    def wrap_states(self, x: np.ndarray) -> np.ndarray:
        """Map periodic coordinates of states into ``[lower, upper)``."""
        x = np.array(x, dtype=float, copy=True)
        for k in range(self.d):
            if self.periodic[k]:
                x[..., k] = (x[..., k] - self.lower[k]) % self.width[k] + self.lower[k]
        return x

    def features(self, x: np.ndarray) -> np.ndarray:
        """GP input features: scaled coordinates, ``(cos, sin)`` for periodic dims.

        A non-periodic coordinate becomes ``(x - lower) / width``; a periodic one becomes
        ``(cos a, sin a) / (2 pi)`` with ``a = 2 pi (x - lower) / L``, so that small
        differences have the same scale in both cases and an RBF kernel is periodic.
        """
        return self._scaled_features(x - np.asarray(self.lower))

    def error_features(self, errors: np.ndarray) -> np.ndarray:
        """GP input features of action errors: each wrapped error divided by the grid width.

        Unlike :meth:`features`, a periodic dimension is *not* embedded as ``(cos, sin)``:
        an error of half a period is the largest possible error, not one close to zero
        again, and a trial set that only covers small errors must not let ``phi`` learn
        that a half-period error looks like none (``sin`` of twice the tilt does).
        """
        return self.wrap_errors(errors) / self.width

    def _scaled_features(self, offsets: np.ndarray) -> np.ndarray:
        """Offsets divided by the grid width; periodic ones mapped to ``(cos, sin) / 2 pi``."""
        cols = []
        for k in range(self.d):
            u = offsets[:, k] / self.width[k]
            if self.periodic[k]:
                a = 2 * np.pi * u
                cols += [np.cos(a) / (2 * np.pi), np.sin(a) / (2 * np.pi)]
            else:
                cols.append(u)
        return np.stack(cols, axis=1)


# ------------------------------------------------------------------ input validation


def _as_states(x: np.ndarray, grid: StateGrid, what: str = "states") -> np.ndarray:
    """Validate states/errors as a finite ``(N, d)`` float array."""
    x = np.asarray(x, dtype=float)
    if x.ndim == 1 and grid.d == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[1] != grid.d:
        raise DataError(
            f"{what} must have shape (N, {grid.d}) to match the {grid.d}-D StateGrid, got {x.shape}"
        )
    if x.shape[0] == 0:
        raise DataError(f"no {what} given: record some trials first")
    if not np.all(np.isfinite(x)):
        raise DataError(f"{what} contain NaN or infinite values: drop those trials first")
    return x


def _check_count(n: int, what: str) -> None:
    if n < MIN_SAMPLES:
        raise DataError(
            f"{what}: {n} samples are too few to fit a model; record at least {MIN_SAMPLES}"
        )


def _fit_gp(gp: GaussianProcessRegressor, f: np.ndarray, y: np.ndarray) -> GaussianProcessRegressor:
    """Fit ``gp``; hyperparameters at their bounds are expected (irrelevant features)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return gp.fit(f, y)


def _gp(n_features: int, seed: int, normalize_y: bool = True) -> GaussianProcessRegressor:
    """GP regressor with a constant * anisotropic RBF + white-noise kernel."""
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(
        np.full(n_features, 0.2), (1e-3, 1e2)
    ) + WhiteKernel(0.1, (1e-8, 1e1))
    return GaussianProcessRegressor(kernel=kernel, normalize_y=normalize_y, random_state=seed)


def _out_of_fold_residuals(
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
            gp = _gp(f.shape[1], seed)
        else:
            gp = GaussianProcessRegressor(kernel=kernel, normalize_y=True, optimizer=None)
        gp = _fit_gp(gp, f[keep], y[keep])
        resid[part] = y[part] - gp.predict(f[part])
    return resid


def _subsample(n: int, max_samples: int | None, seed: int) -> np.ndarray:
    """Indices of at most ``max_samples`` of ``n`` samples (all, in order, if fewer)."""
    if max_samples is None or n <= max_samples:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, max_samples, replace=False))


# ---------------------------------------------------------- sensing model (Eq. 2)


def kde_prior(x: np.ndarray, grid: StateGrid, bandwidth: float | str | None = None) -> np.ndarray:
    """State prior ``P(x)`` on the grid by kernel density estimation (Section II-A).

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
    x = grid.wrap_states(_as_states(x, grid, "training states"))
    _check_count(len(x), "prior KDE")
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
    """``P(x|z) ∝ N(z; mu(x), sigma(x)^2) P(x)`` on a state grid (Section II-A, Eq. 2).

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
    The likelihood is a diagonal Gaussian across sensor dimensions; see the module notes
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
        x = grid.wrap_states(_as_states(x, grid, "training states"))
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
        _check_count(len(x), "sensing model")
        lo, hi = np.asarray(grid.lower), np.asarray(grid.upper)
        inside = (x >= lo) & (x <= hi)
        if not inside.all():
            raise DataError(
                f"{int((~inside.all(axis=1)).sum())} training states lie outside the grid "
                "bounds: widen the StateGrid or drop them"
            )
        self.prior = kde_prior(x, grid, self.prior_bandwidth)
        idx = _subsample(len(x), self.max_gp_samples, self.seed)
        feats, feats_grid = grid.features(x), grid.features(grid.points())
        self._mu_gps, self._sigma_gps, self._scales = [], [], []
        mu_grid, sigma_grid = [], []
        for j in range(z.shape[1]):
            zj = z[:, j]
            scale = float(np.std(zj)) or 1.0
            gp_mu = _fit_gp(_gp(feats.shape[1], self.seed), feats[idx], zj[idx])
            # residuals of held-out folds: in-sample residuals of a GP are shrunk towards
            # zero (the mean interpolates its own data), which made sigma(x) far too small
            resid = _out_of_fold_residuals(feats[idx], zj[idx], self.seed, gp_mu.kernel_)
            resid2 = resid**2 + (1e-6 * scale) ** 2
            gp_sig = _fit_gp(_gp(feats.shape[1], self.seed), feats[idx], np.log(resid2))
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
        f = self.grid.features(self.grid.wrap_states(_as_states(x, self.grid)))
        return np.stack([gp.predict(f) for gp in self._mu_gps], axis=1)

    def sigma(self, x: np.ndarray) -> np.ndarray:
        """Sensor noise standard deviation ``sigma(x)``, shape ``(N, m)``."""
        self._require_fit()
        f = self.grid.features(self.grid.wrap_states(_as_states(x, self.grid)))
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
        """Posterior density ``P(x|z)`` on the grid (Eq. 2), normalised a posteriori.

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


# ------------------------------------------------------ task requirement (Section II-B)


@dataclass
class TaskRequirement:
    """Task requirement ``phi(x - p) = P(a_p = 1 | x)`` (Section II-B).

    Fitted on trials that executed ``a_p`` with ``p = x + eps`` (``eps`` uniform over
    the state space) and recorded success. ``phi`` is a GP regression of the 0/1
    outcomes on the (wrapped) error ``e = x - p`` with zero prior mean, clipped to
    ``[0, 1]``; see the module notes. Outside the box the trials' errors span
    (:attr:`support`), ``phi`` is 0: no trial says what happens there, and a smooth GP
    would otherwise carry "succeeds" along a dimension the trials never varied enough
    (placing ignores a 20 mm axial error, which says nothing of 60 mm).

    Parameters
    ----------
    grid : StateGrid
        Gives the dimension, scales and periodic dimensions of the errors.
    max_gp_samples : int or None
        At most this many trials train the GP.
    seed : int
    error_model : {"difference", "planar"}
        How the error of action ``p`` for state ``x`` is formed in Eq. 3: the
        coordinate difference ``x - p`` (the paper's), or, for the planar in-hand state
        ``(x_palm, y_palm, theta)``, the true marker seen from the believed one
        (:func:`schemas.ground.inhand.action_error`). The trials' ``errors`` must be formed
        the same way.
    """

    grid: StateGrid
    max_gp_samples: int | None = 1000
    seed: int = 0
    error_model: str = "difference"
    _gp: GaussianProcessRegressor | None = field(default=None, init=False, repr=False)
    _matrices: dict = field(default_factory=dict, init=False, repr=False)
    _lattices: dict = field(default_factory=dict, init=False, repr=False)
    #: ``(lower, upper)`` per error component: the box of the trials' errors
    support: tuple | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if self.error_model not in ERROR_MODELS:
            raise DataError(
                f"error_model must be one of {', '.join(ERROR_MODELS)}, got {self.error_model!r}"
            )

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_matrices"] = {}  # (G, G): large, and quick to gather again from the lattice
        return state

    def __setstate__(self, state: dict) -> None:
        state.setdefault("_lattices", {})
        self.__dict__.update(state)

    def errors(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Errors of actions ``p`` for true states ``x`` under :attr:`error_model`."""
        if self.error_model == "planar":
            return action_error(x, p)
        return self.grid.wrap_errors(np.asarray(x, dtype=float) - np.asarray(p, dtype=float))

    def fit(self, errors: np.ndarray, outcomes: np.ndarray) -> TaskRequirement:
        """Fit ``phi`` from trial errors ``e = x - p`` (shape ``(N, d)``) and 0/1 outcomes."""
        e = self.grid.wrap_errors(_as_states(errors, self.grid, "trial errors"))
        y = np.asarray(outcomes)
        if y.shape != (len(e),):
            raise DataError(
                f"outcomes must have one value per trial (shape ({len(e)},)), got {y.shape}"
            )
        if y.dtype != bool:
            y = y.astype(float)
            if not np.all(np.isin(y, (0.0, 1.0))):
                raise DataError("outcomes must be 0/1 or boolean (success of each trial)")
        y = y.astype(float)
        _check_count(len(e), "task requirement")
        if y.min() == y.max():
            raise DataError(
                f"task trials all {'succeeded' if y[0] else 'failed'}: phi needs both "
                "outcomes; widen the perturbation eps or record more trials"
            )
        idx = _subsample(len(e), self.max_gp_samples, self.seed)
        f = self.grid.error_features(e)
        self._gp = _fit_gp(_gp(f.shape[1], self.seed, normalize_y=False), f[idx], y[idx])
        self.support = (e.min(axis=0), e.max(axis=0))
        self._matrices.clear()
        self._lattices.clear()
        return self

    def phi(self, errors: np.ndarray) -> np.ndarray:
        """Success probability ``phi(e)`` for errors ``e = x - p``, shape ``(N,)``."""
        if self._gp is None:
            raise DataError("TaskRequirement is not fitted: call fit(errors, outcomes) first")
        e = self.grid.wrap_errors(_as_states(errors, self.grid, "errors"))
        phi = np.clip(self._gp.predict(self.grid.error_features(e)), 0.0, 1.0)
        lo, hi = self.support
        tol = 1e-9 * self.grid.width
        inside = np.all((e >= lo - tol) & (e <= hi + tol), axis=1)
        return np.where(inside, phi, 0.0)

    def matrix(self, grid: StateGrid) -> np.ndarray:
        """Cached ``(G, G)`` matrix ``phi(x_g - p_h)`` (see :func:`requirement_matrix`)."""
        if grid not in self._matrices:
            if self.error_model == "planar":  # keep the small lattice: it pickles cheaply
                if grid not in self._lattices:
                    self._lattices[grid] = planar_lattice(self.phi, grid)
                self._matrices[grid] = planar_requirement_matrix(self._lattices[grid], grid)
            else:
                self._matrices[grid] = requirement_matrix(self.phi, grid, self.error_model)
        return self._matrices[grid]


ERROR_MODELS = ("difference", "planar")


def requirement_matrix(
    phi: Callable[[np.ndarray], np.ndarray], grid: StateGrid, error_model: str = "difference"
) -> np.ndarray:
    """Matrix ``Phi[g, h] = phi(e(x_g, p_h))`` over all grid states ``x_g`` and actions ``p_h``.

    With ``error_model="difference"`` ``e = x - p``: ``phi`` is evaluated once on the
    lattice of possible grid differences (``2n - 1`` values per non-periodic dimension,
    ``n`` per periodic one, wrapped) and the matrix is gathered from it, so a GP is
    evaluated on at most ``8 G`` points, not ``G^2``. With ``"planar"`` see
    :func:`planar_requirement_matrix`. The matrix is float32 (Eq. 3 needs no more).
    """
    if error_model == "planar":
        return planar_requirement_matrix(phi, grid)
    if error_model != "difference":
        raise DataError(f"error_model must be one of {', '.join(ERROR_MODELS)}")
    lattice = []
    for k, (n, h) in enumerate(zip(grid.shape, grid.spacing, strict=True)):
        steps = np.arange(n) if grid.periodic[k] else np.arange(-(n - 1), n)
        lattice.append(steps * h)
    mesh = np.meshgrid(*lattice, indexing="ij")
    values = np.asarray(phi(grid.wrap_errors(np.stack([m.ravel() for m in mesh], 1))), float)
    if values.shape != (mesh[0].size,):
        raise DataError("phi must return one probability per error row")
    values = values.reshape(mesh[0].shape)
    cells = np.unravel_index(np.arange(grid.size), grid.shape)
    index = []
    for k, n in enumerate(grid.shape):
        diff = cells[k][:, None] - cells[k][None, :]
        index.append(diff % n if grid.periodic[k] else diff + (n - 1))
    return values[tuple(index)].astype(np.float32)


def _check_planar_grid(grid: StateGrid) -> None:
    if grid.d != 3 or grid.periodic != (False, False, True) or not np.isclose(grid.width[2], np.pi):
        raise DataError(
            "the planar error model needs the in-hand grid (x_palm, y_palm, theta) with "
            "theta periodic over pi"
        )


def planar_requirement_matrix(
    phi: Callable[[np.ndarray], np.ndarray] | np.ndarray, grid: StateGrid
) -> np.ndarray:
    """``Phi[g, h] = phi(action_error(x_g, p_h))`` on the planar in-hand grid (float32).

    The error of :func:`schemas.ground.inhand.action_error` depends on the cell-index
    differences in ``x`` and ``y``, rotated by the action's angle ``theta_h``, and on the
    (periodic) index difference in ``theta``: so ``phi`` is evaluated on
    ``n_t (2 n_x - 1)(2 n_y - 1) n_t`` points (:func:`planar_lattice`) and the matrix
    gathered block by block (one block of columns per action angle). ``phi`` may also be
    those lattice values, already evaluated.
    """
    _check_planar_grid(grid)
    nx, ny, nt = grid.shape
    values = phi if isinstance(phi, np.ndarray) else planar_lattice(phi, grid)
    if values.shape != (nt, 2 * nx - 1, 2 * ny - 1, nt):
        raise DataError(f"lattice values of shape {values.shape} do not fit the grid {grid.shape}")
    ix, iy, it = np.unravel_index(np.arange(grid.size), grid.shape)
    matrix = np.empty((grid.size, grid.size), dtype=np.float32)
    for jt in range(nt):
        cols = np.flatnonzero(it == jt)  # actions with angle index jt
        jx, jy = ix[cols], iy[cols]
        matrix[:, cols] = values[jt][
            ix[:, None] - jx[None, :] + (nx - 1),
            iy[:, None] - jy[None, :] + (ny - 1),
            (it[:, None] - jt) % nt,
        ]
    return matrix


def planar_lattice(phi: Callable[[np.ndarray], np.ndarray], grid: StateGrid) -> np.ndarray:
    """``phi`` on every distinct action error of the planar grid, shape
    ``(n_t, 2 n_x - 1, 2 n_y - 1, n_t)``: [action angle index, x and y index difference,
    angle index difference mod n_t] (float32; the costly part of the requirement matrix)."""
    _check_planar_grid(grid)
    nx, ny, nt = grid.shape
    hx, hy, _ = grid.spacing
    dx = np.arange(-(nx - 1), nx) * hx
    dy = np.arange(-(ny - 1), ny) * hy
    dt = wrap_axis(np.arange(nt) * grid.spacing[2])  # (i_t - j_t) mod n_t
    DX, DY, DT = np.meshgrid(dx, dy, dt, indexing="ij")
    out = np.empty((nt, *DX.shape), dtype=np.float32)
    for jt, th in enumerate(grid.axes()[2]):
        c, s = np.cos(th), np.sin(th)
        e = np.stack([DX * c + DY * s, -DX * s + DY * c, DT], axis=-1).reshape(-1, 3)
        values = np.asarray(phi(e), dtype=float)
        if values.shape != (len(e),):
            raise DataError("phi must return one probability per error row")
        out[jt] = values.reshape(DX.shape)
    return out


# -------------------------------------------------------- decision (Section II-C, Eq. 3)


@dataclass(frozen=True)
class Decision:
    """Outcome of the action choice for one grasp.

    Attributes
    ----------
    p_best : array, shape (d,)
        Chosen action parameter (a grid state).
    probability : float
        Success probability the decision rule claims for ``p_best``.
    abort : bool
        ``probability < threshold``: do not execute the task.
    probabilities : array, shape (G,)
        ``P(a_p = 1|z)`` of Eq. 3 for every grid action ``p``.
    index : int
        Grid index of ``p_best``.
    """

    p_best: np.ndarray
    probability: float
    abort: bool
    probabilities: np.ndarray
    index: int

    @property
    def belief_probability(self) -> float:
        """Eq. 3 probability of ``p_best`` under the full belief."""
        return float(self.probabilities[self.index])


Requirement = TaskRequirement | np.ndarray | Callable[[np.ndarray], np.ndarray]


def _matrix_of(requirement: Requirement, grid: StateGrid) -> np.ndarray:
    if isinstance(requirement, TaskRequirement):
        return requirement.matrix(grid)
    if callable(requirement):
        return requirement_matrix(requirement, grid)
    m = np.asarray(requirement)
    if m.dtype != np.float32:  # our own matrices are float32: use them as they are, no copy
        m = m.astype(float)
    if m.shape != (grid.size, grid.size):
        raise DataError(f"requirement matrix must be ({grid.size}, {grid.size}), got {m.shape}")
    return m


def _check_posterior(posterior: np.ndarray, grid: StateGrid) -> np.ndarray:
    post = np.asarray(posterior, dtype=float)
    if post.shape[-1:] != (grid.size,):
        raise DataError(
            f"posterior must have one value per grid cell ({grid.size}), got {post.shape}"
        )
    if not np.all(np.isfinite(post)) or np.any(post < 0):
        raise DataError("posterior must be finite and non-negative")
    return post


def success_probabilities(
    posterior: np.ndarray, requirement: Requirement, grid: StateGrid
) -> np.ndarray:
    """Eq. 3: ``P(a_p = 1|z) = sum_g phi(x_g - p) P(x_g|z) dx`` for every grid ``p``.

    Parameters
    ----------
    posterior : array, shape (G,) or (B, G)
        Posterior density on the grid (as from :meth:`SensingModel.posterior`).
    requirement : TaskRequirement, callable ``phi(errors)`` or (G, G) matrix
    grid : StateGrid

    Returns
    -------
    array, shape (G,) or (B, G)
    """
    post = _check_posterior(posterior, grid)
    matrix = _matrix_of(requirement, grid)
    out = post.astype(matrix.dtype, copy=False) @ matrix  # float32 keeps (G, G) uncopied
    return np.clip(out.astype(float) * grid.cell_volume, 0.0, 1.0)


def _check_threshold(threshold: float) -> float:
    if not 0.0 <= threshold <= 1.0:
        raise DataError(f"abort threshold must be a probability in [0, 1], got {threshold}")
    return float(threshold)


def decide(
    posterior: np.ndarray,
    requirement: Requirement,
    grid: StateGrid,
    threshold: float = 0.5,
    probabilities: np.ndarray | None = None,
) -> Decision:
    """Choose the action ``a_p`` most likely to succeed, or abort (Section II-C, Eq. 3).

    ``p_best = argmax_p P(a_p = 1|z)``; abort when even that probability is below
    ``threshold``. ``probabilities``: Eq. 3 for this posterior if already computed
    (:func:`success_probabilities`), so that both rules can share it.
    """
    threshold = _check_threshold(threshold)
    probs = _eq3(posterior, requirement, grid, probabilities)
    best = int(np.argmax(probs))
    return Decision(
        p_best=grid.point(best),
        probability=float(probs[best]),
        abort=bool(probs[best] < threshold),
        probabilities=probs,
        index=best,
    )


def most_likely_decision(
    posterior: np.ndarray,
    requirement: Requirement,
    grid: StateGrid,
    threshold: float = 0.5,
    probabilities: np.ndarray | None = None,
) -> Decision:
    """Baseline of the paper's comparison: act on the most likely pose alone.

    ``p = argmax_x P(x|z)`` and the claimed success probability is ``phi(0)`` (a point
    estimate believes it is exactly right); abort when ``phi(0) < threshold``. The Eq. 3
    probability of that action under the full belief is ``Decision.belief_probability``
    (``probabilities`` as in :func:`decide`).
    """
    threshold = _check_threshold(threshold)
    post = _check_posterior(posterior, grid).reshape(-1)
    matrix = _matrix_of(requirement, grid)
    best = int(np.argmax(post))
    claimed = float(matrix[best, best])  # phi(x_g - x_g) = phi(0)
    return Decision(
        p_best=grid.point(best),
        probability=claimed,
        abort=bool(claimed < threshold),
        probabilities=_eq3(post, matrix, grid, probabilities),
        index=best,
    )


def _eq3(posterior, requirement, grid: StateGrid, probabilities) -> np.ndarray:
    """Eq. 3 of one posterior: the given ``probabilities`` (checked) or computed."""
    if probabilities is None:
        post = _check_posterior(posterior, grid).reshape(-1)
        return success_probabilities(post, requirement, grid)
    probs = np.asarray(probabilities, dtype=float)
    if probs.shape != (grid.size,):
        raise DataError(f"probabilities must have one value per grid cell ({grid.size})")
    return probs


# ------------------------------------------------------- evaluation (Section III, Fig. 4)


def _check_predictions(predicted: np.ndarray, outcomes: np.ndarray) -> tuple[np.ndarray, ...]:
    p = np.asarray(predicted, dtype=float).reshape(-1)
    y = np.asarray(outcomes).reshape(-1)
    if p.size == 0:
        raise DataError("no predictions given: run some validation trials first")
    if y.shape != p.shape:
        raise DataError(f"{p.size} predictions but {y.size} outcomes: give one outcome each")
    if not np.all(np.isfinite(p)) or np.any((p < 0) | (p > 1)):
        raise DataError("predicted probabilities must be finite and within [0, 1]")
    y = y.astype(float)
    if not np.all(np.isin(y, (0.0, 1.0))):
        raise DataError("outcomes must be 0/1 or boolean")
    return p, y


@dataclass(frozen=True)
class CalibrationTable:
    """Predicted vs experimental success per probability bin (Section III, Fig. 4 centre).

    All arrays have one entry per bin; empty bins have ``count == 0`` and NaN statistics.
    ``ece`` is the expected calibration error ``sum_b n_b / N |rate_b - mean_b|``.
    """

    edges: np.ndarray
    count: np.ndarray
    mean_predicted: np.ndarray
    observed_rate: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    ece: float


def calibration_table(
    predicted: np.ndarray, outcomes: np.ndarray, bins: int | Sequence[float] = 10
) -> CalibrationTable:
    """Bin trials by predicted success probability and compare with observed outcomes.

    Parameters
    ----------
    predicted : array, shape (N,)
        Predicted success probabilities (e.g. ``Decision.probability``).
    outcomes : array, shape (N,)
        0/1 observed success of the same trials.
    bins : int or sequence of float
        Number of equal-width bins on ``[0, 1]``, or increasing bin edges covering the
        predictions. The last bin includes its right edge.

    Returns
    -------
    CalibrationTable
        With Wilson 95% intervals of each bin's observed rate.
    """
    p, y = _check_predictions(predicted, outcomes)
    if np.ndim(bins) == 0:
        if int(bins) < 1:
            raise DataError("bins must be a positive number of bins")
        edges = np.linspace(0.0, 1.0, int(bins) + 1)
    else:
        edges = np.asarray(bins, dtype=float)
        if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
            raise DataError("bin edges must be an increasing sequence of at least 2 values")
        if p.min() < edges[0] or p.max() > edges[-1]:
            raise DataError("bin edges must cover all predictions")
    which = np.clip(np.searchsorted(edges, p, side="right") - 1, 0, len(edges) - 2)
    nb = len(edges) - 1
    count = np.bincount(which, minlength=nb)
    succ = np.bincount(which, weights=y, minlength=nb)
    psum = np.bincount(which, weights=p, minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_pred = np.where(count > 0, psum / count, np.nan)
        rate = np.where(count > 0, succ / count, np.nan)
    ci = np.array(
        [wilson_interval(int(round(s)), int(n)) for s, n in zip(succ, count, strict=True)]
    )
    filled = count > 0
    ece = float(np.sum(count[filled] / p.size * np.abs(rate[filled] - mean_pred[filled])))
    return CalibrationTable(edges, count, mean_pred, rate, ci[:, 0], ci[:, 1], ece)


@dataclass(frozen=True)
class RejectionCurve:
    """Success rate of the accepted trials as low-probability ones are rejected (Fig. 4 right).

    One entry per rejected fraction: ``n_accepted``, ``success_rate`` (NaN when nothing
    is accepted), Wilson 95% interval, and ``threshold`` (lowest accepted prediction).
    """

    fractions: np.ndarray
    n_accepted: np.ndarray
    success_rate: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    threshold: np.ndarray


def rejection_curve(
    predicted: np.ndarray,
    outcomes: np.ndarray,
    fractions: Sequence[float] = (0.0, 0.25, 0.5, 0.75),
) -> RejectionCurve:
    """Reject the lowest-predicted fraction of trials and report the rest's success rate.

    Rejecting fraction ``f`` of ``N`` trials drops the ``floor(f N)`` trials with the
    lowest predicted probability (ties are broken by trial order: a stable sort).
    """
    p, y = _check_predictions(predicted, outcomes)
    f = np.asarray(fractions, dtype=float).reshape(-1)
    if f.size == 0 or np.any((f < 0) | (f > 1)) or not np.all(np.isfinite(f)):
        raise DataError("rejected fractions must be within [0, 1]")
    order = np.argsort(p, kind="stable")
    ps, ys = p[order], y[order]
    n_rej = np.floor(f * p.size + 1e-9).astype(int)
    n_acc = p.size - n_rej
    rate, lo, hi, thr = (np.full(f.size, np.nan) for _ in range(4))
    for i, r in enumerate(n_rej):
        if n_acc[i] == 0:
            continue
        s = int(ys[r:].sum())
        rate[i] = s / n_acc[i]
        lo[i], hi[i] = wilson_interval(s, int(n_acc[i]))
        thr[i] = ps[r]
    return RejectionCurve(f, n_acc, rate, lo, hi, thr)
