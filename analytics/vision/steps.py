"""Steps 1-3 of the vision system (abort paper, Sec. VI-B, Fig. 8 b-d): background
subtraction against the empty-hand image, colour regions, Canny edges and Hough lines."""

from __future__ import annotations

import cv2
import numpy as np


def disk_kernel(diameter: float) -> np.ndarray:
    d = max(1, int(round(diameter)) | 1)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))


def background_subtraction(
    frame: np.ndarray, calibration: np.ndarray, threshold: float = 25.0, blur: int = 5
) -> np.ndarray:
    """Step 1 (Sec. VI-B): foreground mask of pixels unlike the empty-hand calibration image.

    Both images are blurred, the calibration image is scaled per channel by the ratio
    of the images' medians (a global lighting change is "reasonably similar"), and a
    pixel is foreground when any channel differs by more than ``threshold``.

    Returns
    -------
    (H, W) bool, True where the frame differs from the calibration image.
    """
    a = cv2.GaussianBlur(frame, (blur, blur), 0).astype(np.float32)
    b = cv2.GaussianBlur(calibration, (blur, blur), 0).astype(np.float32)
    sub = (slice(None, None, 4), slice(None, None, 4))  # the medians need no more pixels
    gain = np.median(a[sub].reshape(-1, 3), axis=0) / np.maximum(
        np.median(b[sub].reshape(-1, 3), axis=0), 1.0
    )
    d = cv2.absdiff(a, b * np.clip(gain, 0.5, 2.0).astype(np.float32))
    return np.maximum(np.maximum(d[..., 0], d[..., 1]), d[..., 2]) > threshold


def remove_small_clusters(mask: np.ndarray, min_px: int) -> np.ndarray:
    """Drop 8-connected clusters of fewer than ``min_px`` pixels."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_px
    return keep[labels]


def colour_regions(
    frame: np.ndarray,
    foreground: np.ndarray,
    hue: tuple[int, int] = (15, 40),
    sat_min: int = 90,
    val_min: int = 60,
    min_cluster_px: int = 60,
    occluder_val_max: int = 0,
    occluder_gap_px: int = 0,
) -> np.ndarray:
    """Step 2 (Sec. VI-B): brightly coloured foreground pixels, small clusters removed.

    Thresholds the frame in HSV (OpenCV hue 0..180; yellow is about 30), keeps only the
    foreground of step 1 and opens with a 3x3 cross.  With ``occluder_gap_px`` > 0,
    colour split by a dark occluder (a finger of the hand across or along a marker,
    brightness at most ``occluder_val_max``) is re-joined: a closing with a disk of
    that diameter, applied to dark pixels only.  Finally clusters under
    ``min_cluster_px`` pixels are dropped.

    Returns
    -------
    (H, W) bool colour mask.
    """
    hsv = cv2.cvtColor(frame, cv2.COLOR_RGB2HSV)
    lo = np.array([hue[0], sat_min, val_min], np.uint8)
    hi = np.array([hue[1], 255, 255], np.uint8)
    mask = (cv2.inRange(hsv, lo, hi) > 0) & foreground
    mask = cv2.morphologyEx(
        mask.astype(np.uint8), cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    )
    if occluder_gap_px > 0:
        closed = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, disk_kernel(occluder_gap_px))
        dark = hsv[..., 2] <= occluder_val_max
        mask = mask | (closed & dark)
    return remove_small_clusters(mask > 0, min_cluster_px)


def edges_and_lines(
    frame: np.ndarray,
    colour: np.ndarray,
    band_px: int = 4,
    canny: tuple[int, int] = (40, 100),
    hough_threshold: int = 18,
    min_length_px: float = 20.0,
    max_gap_px: float = 16.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Step 3 (Sec. VI-B): Canny edges near the colour regions, and Hough line segments.

    Edges are taken on the brightness (V) and saturation (S) channels, so both the
    outline of a marker and the boundary where one marker occludes another show up;
    only edges within ``band_px`` of a colour region are kept.  The probabilistic Hough
    transform then returns segments ``(u1, v1, u2, v2)``.

    Returns
    -------
    edges : (H, W) bool
    lines : (N, 4) float, pixel endpoints of the Hough segments
    """
    hsv = cv2.cvtColor(cv2.GaussianBlur(frame, (3, 3), 0), cv2.COLOR_RGB2HSV)
    edges = (cv2.Canny(hsv[..., 2], *canny) > 0) | (cv2.Canny(hsv[..., 1], *canny) > 0)
    k = 2 * int(band_px) + 1
    near = cv2.dilate(colour.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    edges &= near > 0
    found = cv2.HoughLinesP(
        edges.astype(np.uint8) * 255,
        rho=1,
        theta=np.pi / 180,
        threshold=int(hough_threshold),
        minLineLength=float(min_length_px),
        maxLineGap=float(max_gap_px),
    )
    lines = np.zeros((0, 4)) if found is None else found.reshape(-1, 4).astype(float)
    return edges, lines
