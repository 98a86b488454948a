"""Why the vision system miscounts a grasp (abort paper, Sec. VI-B): the likely cause of each
wrong count, from the simulator's marker poses projected into the palm image."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from grasplog.analytics.vision.camera import (
    camera_in_palm,
    marker_image_size,
)
from grasplog.analytics.vision.params import (
    MARKER_DIAMETER,
    MARKER_LENGTH,
    VisionParams,
    VisionResult,
)
from grasplog.analytics.vision.truth import marker_poses_at_image
from grasplog.schemas.ground.geometry import bin_geometry, quat_to_matrix
from grasplog.schemas.recording.reader import GraspRecord

END_ON_TILT = np.deg2rad(50.0)  # a marker steeper than this is "seen end-on"


def capsule_silhouettes(
    record: GraspRecord, poses: Sequence[tuple[np.ndarray, np.ndarray]], shape: tuple[int, int]
) -> tuple[list[np.ndarray], list[float]]:
    """Image silhouette and mean depth of capsules given as (centre, axis) in the palm frame.

    Each capsule is drawn as discs along its axis, each disc's radius from its depth.
    """
    rot, origin = camera_in_palm(record.camera_pose, record.palm_pose)
    k = record.camera_k
    f = 0.5 * (k[0, 0] + k[1, 1])
    half = 0.5 * (MARKER_LENGTH - MARKER_DIAMETER)
    s = np.linspace(-half, half, 25)
    sil, depth = [], []
    for centre, axis in poses:
        pts = np.asarray(centre)[None, :] + s[:, None] * np.asarray(axis)[None, :]
        cam = (rot.T @ (pts.T - origin[:, None])).T
        m = np.zeros(shape, np.uint8)
        for p in cam:
            if p[2] <= 1e-3:
                continue
            u, v = (k @ p)[:2] / p[2]
            r = f * 0.5 * MARKER_DIAMETER / p[2]
            if -r < u < shape[1] + r and -r < v < shape[0] + r:
                cv2.circle(m, (int(round(u)), int(round(v))), max(1, int(round(r))), 1, -1)
        sil.append(m > 0)
        depth.append(float(cam[:, 2].mean()))
    return sil, depth


def held_masks(
    record: GraspRecord, shape: tuple[int, int]
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Silhouette of each held marker, and the part of it no other held marker hides.

    Markers are painted far to near, so ``exclusive[i]`` is where held marker ``i`` is
    the nearest held marker to the camera.
    """
    poses = [(h.position, quat_to_matrix(h.quaternion)[:, 2]) for h in record.held]
    sil, depth = capsule_silhouettes(record, poses, shape)
    owner = np.full(shape, -1)
    for i in np.argsort(depth)[::-1]:  # far to near
        owner[sil[i]] = i
    return sil, [owner == i for i in range(len(sil))]


def unheld_in_view(record: GraspRecord, yellow: np.ndarray, held_sil: list[np.ndarray]) -> int:
    """How many lifted markers the simulator does not count as held show in the image.

    From the marker snapshots (:func:`marker_poses_at_image`): markers out of the bin
    and not among the held ones (e.g. carried on the back of the palm beyond
    its rim, or falling) whose silhouette, widened by a marker width, covers marker
    colour that no held marker explains.
    """
    try:
        snapshots = marker_poses_at_image(record)
    except Exception:  # the report's diagnosis is best effort; the count stands
        return 0
    w, length = marker_image_size(record.camera_k, record.camera_pose, record.palm_pose)
    grow = np.ones((int(2 * w) | 1, int(2 * w) | 1), np.uint8)
    explained = np.zeros(yellow.shape, bool)
    for s in held_sil:
        explained |= s
    unexplained = yellow & ~(cv2.dilate(explained.astype(np.uint8), grow) > 0)
    r_p = quat_to_matrix(record.palm_pose[3:])
    held = np.array([h.position for h in record.held]).reshape(-1, 3)
    seen: set[int] = set()
    for poses in snapshots:
        in_palm = (poses[:, :3] - record.palm_pose[:3]) @ r_p
        lifted = poses[:, 2] > bin_geometry().wall_top  # above the bin's walls
        if len(held):
            dist = np.linalg.norm(held[None] - in_palm[:, None], axis=2)
            lifted &= np.min(dist, axis=1) > 0.03
        ids = [i for i in np.flatnonzero(lifted) if i not in seen]
        others = [(in_palm[i], r_p.T @ quat_to_matrix(poses[i, 3:])[:, 2]) for i in ids]
        sil, _ = capsule_silhouettes(record, others, yellow.shape)
        for i, s in zip(ids, sil, strict=True):
            if ((cv2.dilate(s.astype(np.uint8), grow) > 0) & unexplained).sum() > 0.1 * w * length:
                seen.add(int(i))
    return len(seen)


def failure_kind(record: GraspRecord, frame: np.ndarray, result: VisionResult) -> str:
    """The likely cause of a wrong count, from the ground truth (for the report).

    Checked in order; the first that applies is returned:

    - ``unheld``: (overcounts) as many lifted markers as were counted too many are in
      view but not held by the simulator's definition, e.g. lying on the back of the
      palm beyond its rim, or falling (:func:`unheld_in_view`): the camera sees them,
      the ground truth does not count them;
    - ``end-on``: a held marker points at the camera (tilt over 50 deg), so it has no
      long straight edge (the paper's one {0, 1, 2+} failure);
    - ``hidden``: (undercounts) a held marker shows less than a quarter of its
      silhouette as colour of its own (under other markers, or out of the image);
    - ``finger``: a held marker is more than 40% covered by the hand's dark fingers;
    - ``parallel``: two held markers lie within 15 deg and about one width of each other
      in the image, so their outlines merge (undercount) or fragment (overcount);
    - ``overcount`` / ``undercount``: none of these (fragmented or merged regions).
    """
    shape = frame.shape[:2]
    hsv = cv2.cvtColor(frame, cv2.COLOR_RGB2HSV)
    p = VisionParams()
    yellow = cv2.inRange(
        hsv, np.array([p.hue_min, p.sat_min, p.val_min]), np.array([p.hue_max, 255, 255])
    )
    yellow = yellow > 0
    dark = hsv[..., 2] <= p.occluder_val_max
    sil, excl = held_masks(record, shape)
    excess = result.count - len(record.held)
    if excess > 0 and unheld_in_view(record, yellow, sil) >= excess:
        return "unheld"
    if any(h.tilt > END_ON_TILT for h in record.held):
        return "end-on"
    full = [vision_silhouette_area(record, h) for h in record.held]
    for e, a in zip(excl, full, strict=True):
        if excess < 0 and (e & yellow).sum() < 0.25 * a:
            return "hidden"
    for s in sil:
        if s.sum() and (s & dark).sum() > 0.4 * s.sum():
            return "finger"
    if _parallel_pair(record):
        return "parallel"
    return "overcount" if result.count > len(record.held) else "undercount"


def vision_silhouette_area(record: GraspRecord, held) -> float:
    """Image area (pixels) of a marker lying flat at ``held``'s depth, for the ratios."""
    w, length = marker_image_size(
        record.camera_k, record.camera_pose, record.palm_pose, float(held.position[2])
    )
    return w * length


def _parallel_pair(record: GraspRecord) -> bool:
    held = record.held
    for i in range(len(held)):
        for j in range(i + 1, len(held)):
            a, b = held[i], held[j]
            d_angle = abs(a.axis_angle - b.axis_angle)
            d_angle = min(d_angle, np.pi - d_angle)
            if d_angle > np.deg2rad(15):
                continue
            # distance between the two axes in the palm plane, perpendicular to them
            u = np.array([np.cos(a.axis_angle), np.sin(a.axis_angle)])
            off = (b.position - a.position)[:2]
            if abs(off[0] * u[1] - off[1] * u[0]) < 1.5 * MARKER_DIAMETER:
                return True
    return False
