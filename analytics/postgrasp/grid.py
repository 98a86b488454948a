"""The regular state grid ``X`` of the post-grasp paper (Sec. II-A) and checks of state arrays.

Densities, requirements and Eq. 3 (post-grasp paper) are all evaluated on the cell centres
of a :class:`StateGrid` of dimension ``d = 1..3``; periodic dimensions (angles) wrap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from grasplog.analytics.postgrasp.config import MIN_SAMPLES
from grasplog.schemas.ground.errors import DataError

"""Fewest training samples any model here accepts."""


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


def as_states(x: np.ndarray, grid: StateGrid, what: str = "states") -> np.ndarray:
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


def check_count(n: int, what: str) -> None:
    if n < MIN_SAMPLES:
        raise DataError(
            f"{what}: {n} samples are too few to fit a model; record at least {MIN_SAMPLES}"
        )
