"""The 3D world of ``grasplog view``: the bin, the hand at its recorded pose, the markers.

Sizes: the bin and markers from :mod:`grasplog.schemas.ground.geometry` (the scene model), the
hand from :func:`grasplog.analytics.view.shapes.hand_shape`.  Decimated: hand 10 Hz, markers 2 Hz.
"""

from __future__ import annotations

import numpy as np
import rerun as rr
from grasplog.analytics.view import paths
from grasplog.analytics.view.shapes import HandShape, finger_capsules, hand_shape, xyzw
from grasplog.analytics.view.sources import GraspView
from grasplog.analytics.view.style import BIN_COLOUR, CHANNEL_COLOURS, HAND_COLOUR, MARKER_COLOUR
from grasplog.analytics.view.timelines import trace_indexes
from grasplog.schemas.ground.geometry import bin_geometry, marker_geometry, quat_to_matrix


def log_world_static(rec) -> HandShape:
    """Bin, palm, wrist, finger and marker shapes: scene geometry, logged once."""
    b = bin_geometry()
    h, floor, wall = b.half_inner, b.floor_top, b.wall_top
    rr.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, recording=rec)
    rr.log(
        paths.BIN,
        rr.Boxes3D(
            centers=[[0, 0, floor / 2], [h, 0, wall / 2], [-h, 0, wall / 2]]
            + [[0, h, wall / 2], [0, -h, wall / 2]],
            half_sizes=[[h, h, floor / 2]]
            + [[0.005, h, wall / 2]] * 2
            + [[h, 0.005, wall / 2]] * 2,
            colors=BIN_COLOUR,
            radii=0.0015,
        ),
        static=True,
        recording=rec,
    )
    shape = hand_shape()
    (pr, ph, pz), (wr, wh, wz) = shape.palm, shape.wrist
    rr.log(
        paths.HAND,
        rr.Cylinders3D(
            lengths=[2 * ph, 2 * wh],
            radii=[pr, wr],
            centers=[[0, 0, pz], [0, 0, wz]],
            colors=HAND_COLOUR,
        ),
        static=True,
        recording=rec,
    )
    rr.log(
        paths.FINGERS,
        rr.Capsules3D(colors=[CHANNEL_COLOURS[f"finger_{i}"] for i in range(4)]),
        static=True,
        recording=rec,
    )
    rr.log(
        paths.MARKERS,
        rr.Capsules3D(colors=MARKER_COLOUR),
        static=True,
        recording=rec,
    )
    return shape


def log_world(views: list[GraspView], shape: HandShape, rec) -> None:
    """Wrist pose, finger angles and marker poses of a batch, columnar."""
    have = [v for v in views if v.world is not None]
    if not have:
        return
    pose = np.concatenate([v.world.wrist_pose for v in have])
    idx = trace_indexes(have, [v.world.wrist_t for v in have])
    rr.send_columns(
        paths.HAND,
        indexes=idx,
        columns=rr.Transform3D.columns(translation=pose[:, :3], quaternion=xyzw(pose[:, 3:])),
        recording=rec,
    )
    angles = np.concatenate([finger_angles(v) for v in have])  # (W, 4)
    tips, quats = finger_capsules(shape, angles)
    rows, k = len(angles), len(shape.finger_base)
    rr.send_columns(
        paths.FINGERS,
        indexes=idx,
        columns=rr.Capsules3D.columns(
            lengths=np.full(rows * k, shape.finger_length),
            radii=np.full(rows * k, shape.finger_radius),
            translations=tips.reshape(-1, 3),
            quaternions=quats.reshape(-1, 4),
        ).partition(np.full(rows, k)),
        recording=rec,
    )
    _log_markers(have, rec)


def _log_markers(views: list[GraspView], rec) -> None:
    """Every marker's pose as a capsule (a capsule starts at one end cap, not its centre)."""
    shape = marker_geometry()
    poses = np.concatenate([v.world.marker_pose.reshape(-1, 7) for v in views])
    counts = np.concatenate([[v.world.marker_pose.shape[1]] * len(v.world.marker_t) for v in views])
    axes = np.stack([quat_to_matrix(q)[:, 2] for q in poses[:, 3:]])
    k = len(poses)
    rr.send_columns(
        paths.MARKERS,
        indexes=trace_indexes(views, [v.world.marker_t for v in views]),
        columns=rr.Capsules3D.columns(
            lengths=np.full(k, 2 * shape.half_length),
            radii=np.full(k, shape.radius),
            translations=poses[:, :3] - shape.half_length * axes,
            quaternions=xyzw(poses[:, 3:]),
        ).partition(counts),
        recording=rec,
    )


def finger_angles(view: GraspView) -> np.ndarray:
    """(W, 4) finger encoder angles at the decimated wrist-pose times."""
    r = view.record
    cols = [r.channels.index(f"finger_{i}") for i in range(4)]
    return np.stack(
        [np.interp(view.world.wrist_t, r.encoder_t, r.encoder_position[:, c]) for c in cols],
        axis=1,
    )
