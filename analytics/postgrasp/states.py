"""Grasp states ``x``, their labels and sensor readings ``z`` (post-grasp paper, Sec. II-A).

For every recorded grasp that holds exactly one marker, ``x = (x_palm, y_palm, theta)``
is the in-hand state of :mod:`grasplog.schemas.ground.inhand` (``theta``: the direction of the
marker's axis in the palm plane, *not* the polar angle ``HeldMarker.theta`` of the
recording) and ``z`` the five hand encoders at the end of the grasp. Also the state grid
over those states and the seeded sensing / validation split.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from grasplog.analytics.postgrasp.config import LABELS, MIN_SAMPLES, EvalConfig, check_at_least
from grasplog.analytics.postgrasp.grid import StateGrid
from grasplog.schemas.ground.errors import ConfigError, DataError

MIN_SINGLE_GRASPS = 2 * MIN_SAMPLES
"""Fewest single-marker grasps an evaluation needs (sensing and validation)."""


@dataclass
class GraspStates:
    """Single-marker grasps as states, labels and sensor readings (post-grasp paper, Sec. II-A).

    Attributes
    ----------
    x : array, shape (N, 3)
        True ``(x_palm, y_palm, theta)`` of the one held marker (simulator; palm frame;
        metres, metres, radians in ``[0, pi)``; ``theta`` the axis angle ``held.axis_angle``,
        not the polar angle ``held.theta``): what the task physics acts on.
    label : array, shape (N, 3)
        The state the models learn from: ``x`` itself, or the vision estimate.
    z : array, shape (N, m)
        End-of-grasp encoders.
    ids : list of (session_id, grasp_id)
    labels : {"truth", "vision"}
    notes : dict
        Counts of grasps left out while selecting (vision labels).
    """

    x: np.ndarray
    label: np.ndarray
    z: np.ndarray
    ids: list
    labels: str = "truth"
    notes: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.x)

    def subset(self, idx: np.ndarray) -> GraspStates:
        return GraspStates(
            self.x[idx], self.label[idx], self.z[idx], [self.ids[i] for i in idx], self.labels
        )


def inhand_state(held) -> np.ndarray:
    """The state ``x = (x_palm, y_palm, theta)`` of one held marker (a recorded
    ``HeldPose`` or the simulator's ``HeldMarker``): its centre in the palm plane and the
    direction of its axis there, ``theta = held.axis_angle`` (:mod:`grasplog.schemas.ground.inhand`;
    not ``held.theta``, the polar angle of the marker centre)."""
    return np.array([held.position[0], held.position[1], held.axis_angle], dtype=float)


def _vision_poses(session_dirs: Sequence[Path]) -> dict[tuple[str, int], tuple[int, list]]:
    """(session_id, grasp_id) -> (vision count, [(x, y, axis angle), ...])."""
    from grasplog.analytics.vision.files import load_vision_labels

    out = {}
    for d in session_dirs:
        # checks presence, the pose columns and that the table belongs to this recording
        frame = load_vision_labels(d, poses=True)
        for row in frame.iter_rows(named=True):
            poses = list(
                zip(row["marker_x"], row["marker_y"], row["marker_axis_angle"], strict=True)
            )
            out[(row["session_id"], int(row["grasp_id"]))] = (int(row["count"]), poses)
    return out


def grasp_states(
    session_data, labels: str = "truth", session_dirs: Sequence[Path] = ()
) -> GraspStates:
    """States ``x``, their labels and end-of-grasp encoders ``z`` of single-marker grasps.

    Parameters
    ----------
    session_data : schemas.recording.reader.SessionData
    labels : {"truth", "vision"}
        Label ``x`` with the simulator's pose, or with the vision system's estimate
        (``derived/vision/grasps.parquet`` of each session, from ``grasplog vision``).
        With vision labels a grasp is used when the vision system counts one marker
        *and* the hand truly holds one (the physics needs a real single marker); the
        grasps where the two disagree are counted in ``notes``.
    session_dirs : sequence of Path
        The sessions' directories (needed for vision labels).

    Raises
    ------
    DataError
        No grasp holds exactly one marker; vision labels missing.
    """
    if labels not in LABELS:
        raise ConfigError("labels", f"must be one of {', '.join(LABELS)} (got {labels!r})")
    rows = [r for r in session_data.records if r.n_markers == 1 and len(r.held) == 1]
    notes: dict = {}
    vision = None
    if labels == "vision":
        vision = _vision_poses(session_dirs)
        ids_all = {
            (str(r.metadata["session_id"]), int(r.grasp_id)): r for r in session_data.records
        }
        said_one = {k for k, (c, poses) in vision.items() if c == 1 and len(poses) == 1}
        notes["vision_one_but_not_truly_one"] = sum(
            1 for k in said_one if k in ids_all and ids_all[k].n_markers != 1
        )
        before = len(rows)
        rows = [r for r in rows if (str(r.metadata["session_id"]), int(r.grasp_id)) in said_one]
        notes["truly_one_but_vision_not_one"] = before - len(rows)
    if not rows:
        raise DataError("no single-marker grasps: record more grasps")
    x = np.array([inhand_state(r.held[0]) for r in rows], dtype=float)
    ids = [(str(r.metadata["session_id"]), int(r.grasp_id)) for r in rows]
    if vision is None:
        label = x.copy()
    else:
        label = np.array([vision[i][1][0] for i in ids], dtype=float)
        label[:, 2] %= np.pi
    z = np.array([np.asarray(r.encoder_position, dtype=float)[-1] for r in rows])
    return GraspStates(x, label, z, ids, labels, notes)


def state_grid(
    x: np.ndarray,
    shape: Sequence[int] = EvalConfig.grid_shape,
    margin: float = 0.1,
    coverage: tuple[float, float] = (1.0, 99.0),
) -> StateGrid:
    """State grid over the palm positions of ``x``: the ``coverage`` percentiles plus
    ``margin`` of that range each side; the axis angle periodic on ``[0, pi)``."""
    x = np.asarray(x, dtype=float)
    lo, hi = np.percentile(x[:, :2], coverage, axis=0)
    pad = np.maximum(margin * (hi - lo), 1e-3)
    return StateGrid(
        (lo[0] - pad[0], lo[1] - pad[1], 0.0),
        (hi[0] + pad[0], hi[1] + pad[1], np.pi),
        tuple(shape),
        (False, False, True),
    )


def inside_grid(x: np.ndarray, grid: StateGrid) -> np.ndarray:
    """Which states lie inside the grid's bounds (the periodic angle always does)."""
    lo, hi = np.asarray(grid.lower), np.asarray(grid.upper)
    return np.all((x[:, :2] >= lo[:2]) & (x[:, :2] <= hi[:2]), axis=1)


def split_indices(ids: Sequence, n_sensing: int, n_validation: int, seed: int):
    """Seeded disjoint sensing / validation indices (validation gets at most ``n // 2``).

    Each grasp's place in the order comes from a hash of the seed and its id, not from
    its position in the list: two runs over overlapping sets of grasps (truth labels and
    vision labels leave out different grasps) validate on the same grasps wherever both
    have them, so their results can be compared grasp for grasp.
    """
    n = len(ids)
    if n < MIN_SINGLE_GRASPS:
        raise DataError(
            f"{n} single-marker grasps are too few to fit the sensing model and validate "
            f"it; record grasps until at least {MIN_SINGLE_GRASPS} hold exactly one marker"
        )
    check_at_least("n_sensing", n_sensing, MIN_SAMPLES)
    check_at_least("n_validation", n_validation, 1)
    perm = np.argsort([_split_key(seed, i) for i in ids], kind="stable")
    n_val = min(n_validation, n // 2)
    n_sen = min(n_sensing, n - n_val)
    return np.sort(perm[n_val : n_val + n_sen]), np.sort(perm[:n_val])


def _split_key(seed: int, grasp_id) -> int:
    """A seeded pseudo-random rank for one grasp id (stable across runs and platforms)."""
    text = (
        f"{int(seed)}:{grasp_id[0]}:{grasp_id[1]}"
        if isinstance(grasp_id, tuple)
        else (f"{int(seed)}:{grasp_id}")
    )
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "big")
