"""The simulator's ground truth for the vision system (abort paper, Sec. VI-B): a grasp's frames,
its held markers in the palm frame, and the pose errors the report measures."""

from __future__ import annotations

import numpy as np
from grasplog.analytics.vision.camera import (
    decode_image,
    palm_to_pixels,
    pixels_to_palm,
)
from grasplog.analytics.vision.params import (
    PLANE_HEIGHT,
    VisionInputError,
)
from grasplog.analytics.vision.results import TruthMarker
from grasplog.schemas.ground.errors import RecordingError
from grasplog.schemas.ground.geometry import quat_to_matrix
from grasplog.schemas.recording.reader import GraspRecord, marker_array


def frames_of(record: GraspRecord) -> tuple[np.ndarray, np.ndarray]:
    """Decode a grasp's palm frame and calibration image to RGB, with clear errors."""
    where = f"{record.path.name} (grasp {record.grasp_id})"
    if record.image_jpeg is None:
        raise RecordingError(f"{where}: no palm-camera frame recorded")
    if record.calibration_jpeg is None:
        raise RecordingError(
            f"{where}: no empty-hand calibration image recorded; the vision system "
            "subtracts it (Sec. VI-B step 1)"
        )
    try:
        frame = decode_image(record.image_jpeg, "palm-camera frame")
        calibration = decode_image(record.calibration_jpeg, "calibration image")
    except VisionInputError as e:
        raise RecordingError(f"{where}: {e}") from e
    return frame, calibration


def truth_markers(record: GraspRecord) -> list[TruthMarker]:
    out = []
    for h in record.held:
        axis = quat_to_matrix(h.quaternion)[:, 2]
        out.append(
            TruthMarker(
                [float(v) for v in h.position],
                [float(v) for v in axis],
                float(h.axis_angle),
                float(h.tilt),
            )
        )
    return out


def plane_errors_mm(record: GraspRecord, height: float = PLANE_HEIGHT) -> list[float]:
    """Error of the palm-plane assumption alone: project each true centre, back-project.

    The difference (mm, in the palm plane) between a marker's true centre and where the
    back-projection onto ``z = height`` puts its image, i.e. the error a perfect
    detector would still make.
    """
    if not record.held:
        return []
    centres = np.array([h.position for h in record.held])
    uv = palm_to_pixels(centres, record.camera_k, record.camera_pose, record.palm_pose)
    xy = pixels_to_palm(uv, record.camera_k, record.camera_pose, record.palm_pose, height)
    return [float(v) for v in 1e3 * np.linalg.norm(xy - centres[:, :2], axis=1)]


def wrong_class(count: int, truth: int) -> bool:
    """Is ``count`` wrong in {0, 1, 2+} or, for two or more true markers, in {2, 3, 4+}?"""
    return _class012(count) != _class012(truth) or (
        truth >= 2 and _class234(count) != _class234(truth)
    )


def marker_poses_at_image(record: GraspRecord) -> tuple[np.ndarray, np.ndarray]:
    """World poses (N, 7) of every marker near the image time, from the 10 Hz snapshots.

    The last ``/bin/markers`` snapshot can be up to 0.1 s older than the image; a
    marker falling or sliding off the hand moves centimetres in that time.  Returns the
    last snapshot and its linear extrapolation to the image time from the last two
    snapshots (orientations: the last); the truth is near one or the other.
    """
    snaps = record.marker_snapshots  # read with the grasp, the last two
    if not snaps:
        return np.zeros((0, 7)), np.zeros((0, 7))
    decode = marker_array

    t1, last = snaps[-1][0], decode(snaps[-1][1])
    ahead = last.copy()
    if len(snaps) == 2 and record.image_time is not None and t1 > snaps[0][0]:
        t0, before = snaps[0][0], decode(snaps[0][1])
        ahead[:, :3] += (last[:, :3] - before[:, :3]) * (record.image_time - t1) / (t1 - t0)
    return last, ahead


def _class012(n: int) -> int:
    return min(n, 2)


def _class234(n: int) -> int:
    """0: fewer than 2, 1: two, 2: three, 3: four or more."""
    return 0 if n < 2 else min(n, 4) - 1
