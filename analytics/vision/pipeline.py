"""The palm-camera vision system of the abort paper, Sec. VI-B: how many markers are held,
and where.

Four steps (Fig. 8): :func:`~grasplog.analytics.vision.steps.background_subtraction`,
:func:`~grasplog.analytics.vision.steps.colour_regions`,
:func:`~grasplog.analytics.vision.steps.edges_and_lines` and
:func:`~grasplog.analytics.vision.extraction.extract_markers`; :func:`run_pipeline` chains
them and maps each marker to the palm frame.  Pure: arrays in, arrays out (decoding JPEG
bytes is the one convenience, :func:`~grasplog.analytics.vision.camera.decode_image`).  What
the code adds to the paper's description and the image -> palm mapping: docs/replay.md,
"The vision system"."""

from __future__ import annotations

import time

import numpy as np
from grasplog.analytics.vision.camera import (
    check_camera,
    check_image,
    marker_image_size,
    pixels_to_palm,
)
from grasplog.analytics.vision.drawing import _masked, draw_edges, draw_markers
from grasplog.analytics.vision.extraction import count_confidence, extract_markers
from grasplog.analytics.vision.params import (
    STEP_TIMING_KEYS,
    VisionInputError,
    VisionMarker,
    VisionParams,
    VisionResult,
)
from grasplog.analytics.vision.steps import background_subtraction, colour_regions, edges_and_lines


def run_pipeline(
    frame_rgb: np.ndarray,
    calibration_rgb: np.ndarray,
    camera_k: np.ndarray,
    camera_pose: np.ndarray,
    palm_pose: np.ndarray,
    params: VisionParams | None = None,
    timings: dict[str, float] | None = None,
) -> VisionResult:
    """Count the held markers in one palm image and locate them in the palm frame.

    Parameters
    ----------
    frame_rgb : (H, W, 3) uint8 palm-camera frame after the lift.
    calibration_rgb : (H, W, 3) uint8 empty-hand calibration image of the same camera.
    camera_k : (3, 3) recorded pinhole intrinsics.
    camera_pose : (7,) world pose of the camera (optical: +z forward, +x right, +y down).
    palm_pose : (7,) world pose of the palm frame when the image was taken.
    params : VisionParams, optional
    timings : dict, optional
        If given, the seconds spent in each of the four steps are added to it under
        :data:`STEP_TIMING_KEYS` (for benchmarks; the drawing of the step images is not
        counted).

    Returns
    -------
    VisionResult
        ``count``, ``markers`` (palm-frame position and axis angle, image axis, score),
        ``confidence`` and ``steps``, the output image of each step (:data:`STEP_KEYS`).

    Raises
    ------
    VisionInputError
        No calibration image, an empty or non-RGB image, frame and calibration of
        different sizes, or a ``K`` that does not fit the image size.
    """
    p = params or VisionParams()
    frame = check_image(frame_rgb, "frame")
    calibration = check_image(calibration_rgb, "calibration image")
    if frame.shape != calibration.shape:
        raise VisionInputError(
            f"frame is {frame.shape[1]}x{frame.shape[0]} but the calibration image is "
            f"{calibration.shape[1]}x{calibration.shape[0]}: they must come from the same camera"
        )
    k = check_camera(camera_k, frame.shape)
    w_px, l_px = marker_image_size(k, camera_pose, palm_pose, p.plane_height)

    clock = [time.perf_counter()]

    def lap(key: str) -> None:
        now = time.perf_counter()
        if timings is not None:
            timings[key] = timings.get(key, 0.0) + now - clock[0]
        clock[0] = now

    foreground = background_subtraction(frame, calibration, p.bg_threshold, p.bg_blur)
    lap(STEP_TIMING_KEYS[0])
    colour = colour_regions(
        frame,
        foreground,
        (p.hue_min, p.hue_max),
        p.sat_min,
        p.val_min,
        int(p.min_cluster_frac * w_px**2),
        p.occluder_val_max,
        int(round(p.occluder_gap_frac * w_px)),
    )
    lap(STEP_TIMING_KEYS[1])
    edges, lines = edges_and_lines(
        frame,
        colour,
        max(1, int(round(p.edge_band_frac * w_px))),
        (p.canny_low, p.canny_high),
        p.hough_threshold,
        p.min_line_frac * w_px,
        p.max_gap_frac * w_px,
    )
    lap(STEP_TIMING_KEYS[2])
    found, remaining = extract_markers(colour, lines, w_px, l_px, p, edges)
    lap(STEP_TIMING_KEYS[3])

    markers = []
    for m in found:
        ends = pixels_to_palm(m.axis, k, camera_pose, palm_pose, p.plane_height)
        dx, dy = ends[1] - ends[0]
        markers.append(
            VisionMarker(
                position=ends.mean(axis=0),
                axis_angle=float(np.arctan2(dy, dx) % np.pi),
                line_px=(tuple(map(float, m.axis[0])), tuple(map(float, m.axis[1]))),
                score=m.score,
                kind=m.kind,
            )
        )
    a_min = p.min_marker_area_frac * w_px * l_px
    steps = {
        "background": _masked(frame, foreground),
        "colour": _masked(frame, colour),
        "edges": draw_edges(colour, edges, lines),
        "markers": draw_markers(frame, found),
    }
    return VisionResult(
        count=len(markers),
        markers=markers,
        confidence=count_confidence(found, int(remaining.sum()), a_min),
        steps=steps,
    )
