"""The task requirement ``phi(x - p)`` and its requirement matrices (post-grasp paper, Sec. II-B).

``phi`` is the Bernoulli success parameter of the state-parameterised action ``a_p`` as a
function of the action error; the ``(G, G)`` matrix ``phi(e(x_g, p_h))`` is what Eq. 3
(post-grasp paper) sums over.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from grasplog.analytics.postgrasp.gp import fit_gp, new_gp, subsample
from grasplog.analytics.postgrasp.grid import StateGrid, as_states, check_count
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.inhand import action_error, wrap_axis
from sklearn.gaussian_process import GaussianProcessRegressor


@dataclass
class TaskRequirement:
    """Task requirement ``phi(x - p) = P(a_p = 1 | x)`` (post-grasp paper, Sec. II-B).

    Fitted on trials that executed ``a_p`` with ``p = x + eps`` (``eps`` uniform over
    the state space) and recorded success. ``phi`` is a GP regression of the 0/1
    outcomes on the (wrapped) error ``e = x - p`` with zero prior mean, clipped to
    ``[0, 1]``; see docs/postgrasp.md. Outside the box the trials' errors span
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
        (:func:`grasplog.schemas.ground.inhand.action_error`). The trials' ``errors`` must be formed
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
        e = self.grid.wrap_errors(as_states(errors, self.grid, "trial errors"))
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
        check_count(len(e), "task requirement")
        if y.min() == y.max():
            raise DataError(
                f"task trials all {'succeeded' if y[0] else 'failed'}: phi needs both "
                "outcomes; widen the perturbation eps or record more trials"
            )
        idx = subsample(len(e), self.max_gp_samples, self.seed)
        f = self.grid.error_features(e)
        self._gp = fit_gp(new_gp(f.shape[1], self.seed, normalize_y=False), f[idx], y[idx])
        self.support = (e.min(axis=0), e.max(axis=0))
        self._matrices.clear()
        self._lattices.clear()
        return self

    def phi(self, errors: np.ndarray) -> np.ndarray:
        """Success probability ``phi(e)`` for errors ``e = x - p``, shape ``(N,)``."""
        if self._gp is None:
            raise DataError("TaskRequirement is not fitted: call fit(errors, outcomes) first")
        e = self.grid.wrap_errors(as_states(errors, self.grid, "errors"))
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

    The error of :func:`grasplog.schemas.ground.inhand.action_error` depends on the cell-index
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
