"""The step images of the vision system (Fig. 8 b-e of the abort paper), drawn with OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
from grasplog.analytics.vision.params import PixelMarker


def _masked(frame: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.where(mask[..., None], frame, 0).astype(np.uint8)


def draw_edges(colour: np.ndarray, edges: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """Step-3 image: colour regions dimmed, Canny edges white, Hough segments cyan."""
    img = np.zeros((*colour.shape, 3), np.uint8)
    img[colour] = (70, 60, 10)
    img[edges] = (255, 255, 255)
    for u1, v1, u2, v2 in np.rint(lines).astype(int):
        cv2.line(img, (u1, v1), (u2, v2), (0, 200, 255), 1, cv2.LINE_AA)
    return img


def draw_markers(frame: np.ndarray, markers: list[PixelMarker]) -> np.ndarray:
    """Step-4 image: the frame with each marker's outline, axis and chosen edge drawn."""
    img = frame.copy()
    for i, m in enumerate(markers):
        d = m.axis[1] - m.axis[0]
        length = np.linalg.norm(d)
        d = d / length if length > 0 else np.array([1.0, 0.0])
        n = np.array([-d[1], d[0]]) * 0.5 * m.width
        poly = np.array([m.axis[0] + n, m.axis[1] + n, m.axis[1] - n, m.axis[0] - n])
        colour = (255, 0, 255) if m.kind == "edge" else (255, 80, 0)
        cv2.polylines(img, [np.rint(poly).astype(np.int32)], True, colour, 1, cv2.LINE_AA)
        a = np.rint(m.axis).astype(int)
        cv2.line(img, tuple(a[0]), tuple(a[1]), (255, 0, 0), 1, cv2.LINE_AA)
        e = np.rint(m.edge).astype(int)
        cv2.line(img, tuple(e[0]), tuple(e[1]), (0, 255, 0), 2, cv2.LINE_AA)
        c = np.rint(m.centre).astype(int)
        cv2.putText(
            img,
            str(i + 1),
            (int(c[0]) + 3, int(c[1]) - 3),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    cv2.putText(
        img,
        f"count {len(markers)}",
        (4, 14),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.45,
        (255, 255, 255),
        1,
        cv2.LINE_AA,
    )
    return img
