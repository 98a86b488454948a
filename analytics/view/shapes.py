"""Geometry the view draws: the hand's shapes, finger and marker capsules, projections.

Marker sizes come from :func:`grasplog.schemas.ground.geometry.marker_geometry` (the scene model),
the hand's from ``schemas/ground/assets/p2_hand.xml`` through MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from grasplog.analytics.view.sources import vision_poses
from grasplog.schemas.ground.geometry import HAND_XML, MarkerGeometry, quat_to_matrix
from grasplog.schemas.recording.reader import GraspRecord


def xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Quaternion(s) from (w, x, y, z), as recorded, to Rerun's (x, y, z, w)."""
    q = np.asarray(q_wxyz, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def project(points_world: np.ndarray, camera_k: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) of world points for a pinhole camera (optical convention)."""
    r = quat_to_matrix(camera_pose[3:])
    cam = (np.asarray(points_world, dtype=float) - camera_pose[:3]) @ r  # R^T (p - t)
    uvw = cam @ np.asarray(camera_k).T
    return uvw[:, :2] / uvw[:, 2:3]


def palm_to_world(points_palm: np.ndarray, palm_pose: np.ndarray) -> np.ndarray:
    """World coordinates (N, 3) of points given in the palm frame."""
    return np.asarray(points_palm, dtype=float) @ quat_to_matrix(palm_pose[3:]).T + palm_pose[:3]


@dataclass(frozen=True)
class HandShape:
    """The P2 hand's drawable geometry in the wrist (hand body) frame."""

    palm: tuple[float, float, float]  # radius, half-height, z of the centre
    wrist: tuple[float, float, float]
    finger_base: np.ndarray  # (4, 3) hinge positions
    finger_axis: np.ndarray  # (4, 3) hinge axes
    finger_radius: float
    finger_length: float


def hand_shape() -> HandShape:
    """Read the hand geometry from ``schemas/ground/assets/p2_hand.xml`` with MuJoCo."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(HAND_XML))

    def cyl(name: str) -> tuple[float, float, float]:
        g = m.geom(name)
        return float(g.size[0]), float(g.size[1]), float(g.pos[2])

    fingers = [f"finger_{i}" for i in range(4)]
    g0 = m.geom(fingers[0])
    return HandShape(
        palm=cyl("palm"),
        wrist=cyl("wrist"),
        finger_base=np.array([m.body(f).pos for f in fingers]),
        finger_axis=np.array([m.joint(f).axis for f in fingers]),
        finger_radius=float(g0.size[0]),
        finger_length=2.0 * float(g0.size[1]),
    )


def _axis_angle_quaternions(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w) of rotations by ``angles`` about one ``axis``."""
    half = np.asarray(angles, dtype=float)[:, None] / 2.0
    return np.hstack([np.sin(half) * np.asarray(axis)[None, :], np.cos(half)])


def finger_capsules(shape: HandShape, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Finger capsules in the hand frame for finger angles (W, 4).

    Returns the tip positions (W, 4, 3), where each capsule starts, and the rotations
    (W, 4, 4) as (x, y, z, w): a finger hangs along -z from its hinge at angle 0 and turns
    about the hinge axis, so the capsule's +z runs from the tip back to the hinge.
    """
    angles = np.asarray(angles, dtype=float)
    tips = np.empty(angles.shape + (3,))
    quats = np.empty(angles.shape + (4,))
    for i, (base, axis) in enumerate(zip(shape.finger_base, shape.finger_axis, strict=True)):
        q = _axis_angle_quaternions(axis, angles[:, i])
        down = np.stack([quat_to_matrix(np.roll(qi, 1))[:, 2] for qi in q])  # R e_z
        tips[:, i] = base - shape.finger_length * down
        quats[:, i] = q
    return tips, quats


def marker_segments_palm(
    centres: np.ndarray, directions: np.ndarray, shape: MarkerGeometry
) -> np.ndarray:
    """(N, 2, 3) end points of marker axes in the palm frame."""
    half = shape.half_length + shape.radius
    return np.stack([centres - half * directions, centres + half * directions], axis=1)


def _in_frame(r: GraspRecord, segments_palm: np.ndarray) -> list[np.ndarray]:
    """Palm-frame segments (N, 2, 3) as pixel segments (2, 2) in the grasp's frame."""
    px = project(
        palm_to_world(segments_palm.reshape(-1, 3), r.palm_pose), r.camera_k, r.camera_pose
    )
    return list(px.reshape(-1, 2, 2))


def _has_camera(r: GraspRecord) -> bool:
    return r.palm_pose is not None and r.camera_k is not None and r.camera_pose is not None


def truth_segments(r: GraspRecord, shape: MarkerGeometry) -> list[np.ndarray]:
    """Held markers (ground truth, palm frame) as pixel segments in the frame."""
    if not r.held or not _has_camera(r):
        return []
    centres = np.array([h.position for h in r.held])
    axes = np.array([quat_to_matrix(h.quaternion)[:, 2] for h in r.held])
    return _in_frame(r, marker_segments_palm(centres, axes, shape))


def vision_segments(r: GraspRecord, row: dict | None, shape: MarkerGeometry) -> list[np.ndarray]:
    """Markers from the vision results (palm-plane poses) as pixel segments in the frame."""
    if row is None or not _has_camera(r):
        return []
    poses = np.array(list(vision_poses(row)), dtype=float).reshape(-1, 3)
    if not len(poses):
        return []
    xs, ys, angles = poses.T
    centres = np.column_stack([xs, ys, np.full(len(xs), shape.radius)])
    dirs = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(len(xs))])
    return _in_frame(r, marker_segments_palm(centres, dirs, shape))
