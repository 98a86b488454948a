"""The palm camera's images and geometry for the vision system (abort paper, Sec. VI-B): input
checks, and the mapping between image pixels and the palm-parallel plane (docs/replay.md,
"The vision system")."""

from __future__ import annotations

import cv2
import numpy as np
from grasplog.analytics.vision.params import (
    MARKER_DIAMETER,
    MARKER_LENGTH,
    PLANE_HEIGHT,
    VisionInputError,
)
from grasplog.schemas.ground.geometry import quat_to_matrix


def decode_image(data: bytes | None, what: str = "image") -> np.ndarray:
    """Decode JPEG/PNG bytes to an RGB uint8 array.

    Raises
    ------
    VisionInputError
        The bytes are missing, empty or not a decodable image.
    """
    if data is None or len(data) == 0:
        raise VisionInputError(f"{what} is missing or empty")
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise VisionInputError(f"{what} is corrupt ({len(data)} bytes that do not decode)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def check_image(image: np.ndarray | None, what: str = "frame") -> np.ndarray:
    """Return ``image`` as a contiguous (H, W, 3) uint8 array, or raise a clear error."""
    if image is None:
        raise VisionInputError(f"no {what}: the vision system needs one (Sec. VI-B)")
    image = np.asarray(image)
    if image.size == 0:
        raise VisionInputError(f"{what} is empty (shape {image.shape})")
    if image.ndim != 3 or image.shape[2] != 3:
        raise VisionInputError(f"{what} must be an RGB image (H, W, 3), got shape {image.shape}")
    if image.dtype != np.uint8:
        raise VisionInputError(f"{what} must be uint8, got {image.dtype}")
    return np.ascontiguousarray(image)


def check_camera(camera_k: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    """Check that the pinhole matrix ``K`` fits an image of ``shape`` (H, W, ...)."""
    if camera_k is None:
        raise VisionInputError("no camera intrinsics K in the recording")
    k = np.asarray(camera_k, dtype=float)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)):
        raise VisionInputError(f"camera K must be a finite 3x3 matrix, got shape {k.shape}")
    h, w = shape[:2]
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    if fx <= 0 or fy <= 0 or not np.allclose(k[2], [0, 0, 1]) or abs(k[1, 0]) > 1e-9:
        raise VisionInputError(f"camera K is not a pinhole matrix: {k.tolist()}")
    if not (0.25 * w <= cx <= 0.75 * w and 0.25 * h <= cy <= 0.75 * h):
        raise VisionInputError(
            f"camera K (principal point {cx:.0f}, {cy:.0f}) does not fit a {w}x{h} image; "
            f"it looks like the intrinsics of a {2 * cx:.0f}x{2 * cy:.0f} image"
        )
    return k


def _pose(pose7: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(pose7, dtype=float)
    if p.shape != (7,) or not np.all(np.isfinite(p)) or np.linalg.norm(p[3:]) < 1e-9:
        raise VisionInputError(f"{what} must be (x, y, z, qw, qx, qy, qz), got {p!r}")
    return quat_to_matrix(p[3:]), p[:3]


def camera_in_palm(camera_pose: np.ndarray, palm_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and origin of the optical camera frame expressed in the palm frame."""
    r_c, t_c = _pose(camera_pose, "camera pose")
    r_p, t_p = _pose(palm_pose, "palm pose")
    return r_p.T @ r_c, r_p.T @ (t_c - t_p)


def pixels_to_palm(
    uv: np.ndarray,
    camera_k: np.ndarray,
    camera_pose: np.ndarray,
    palm_pose: np.ndarray,
    height: float = PLANE_HEIGHT,
) -> np.ndarray:
    """Back-project pixels onto the palm-parallel plane ``z = height`` (palm frame).

    Parameters
    ----------
    uv : (N, 2) pixel coordinates (column, row).
    camera_k : (3, 3) pinhole intrinsics.
    camera_pose, palm_pose : (7,) world poses (camera in the optical convention).
    height : metres above the palm face.

    Returns
    -------
    (N, 2) palm-frame (x, y) in metres.
    """
    rot, origin = camera_in_palm(camera_pose, palm_pose)
    uv = np.atleast_2d(np.asarray(uv, dtype=float))
    rays = np.linalg.solve(camera_k, np.vstack([uv.T, np.ones(len(uv))]))  # camera frame
    rays = rot @ rays  # palm frame
    dz = rays[2]
    if np.any(np.abs(dz) < 1e-9):
        raise VisionInputError("the camera does not look at the palm plane")
    s = (height - origin[2]) / dz
    if np.any(s <= 0):
        raise VisionInputError("the palm plane is behind the camera: check the camera pose")
    return (origin[:2, None] + s * rays[:2]).T


def palm_to_pixels(
    points: np.ndarray, camera_k: np.ndarray, camera_pose: np.ndarray, palm_pose: np.ndarray
) -> np.ndarray:
    """Project palm-frame points (N, 3) into the image; returns (N, 2) pixels."""
    rot, origin = camera_in_palm(camera_pose, palm_pose)
    cam = rot.T @ (np.atleast_2d(points).T - origin[:, None])
    uvw = camera_k @ cam
    return (uvw[:2] / uvw[2]).T


def marker_image_size(
    camera_k: np.ndarray,
    camera_pose: np.ndarray,
    palm_pose: np.ndarray,
    height: float = PLANE_HEIGHT,
) -> tuple[float, float]:
    """Apparent width and length (pixels) of a marker lying on the plane ``z = height``.

    Uses the depth of the plane point on the palm axis, so the pipeline's pixel
    thresholds follow the recorded camera model rather than hand-copied constants.
    """
    rot, origin = camera_in_palm(camera_pose, palm_pose)
    depth = float((rot.T @ (np.array([0.0, 0.0, height]) - origin))[2])
    if depth <= 0:
        raise VisionInputError("the palm is behind the camera: check the camera pose")
    f = 0.5 * (camera_k[0, 0] + camera_k[1, 1])
    return f * MARKER_DIAMETER / depth, f * MARKER_LENGTH / depth
