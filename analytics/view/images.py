"""Images for the viewer: JPEG decoding and colour-mapped grid maps (post-grasp results)."""

from __future__ import annotations

import cv2
import numpy as np

NO_DATA_RGB = (128, 128, 128)  # cells without data (NaN) in colour-mapped images


def decode_rgb(jpeg: bytes) -> np.ndarray | None:
    """RGB uint8 array of JPEG (or PNG) bytes; None if they do not decode."""
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    return None if img is None else img[:, :, ::-1].copy()


def colormap(values: np.ndarray, vmin: float = 0.0, vmax: float | None = None) -> np.ndarray:
    """RGB uint8 image (viridis) of a 2-D array; ``vmax`` None scales to its maximum.

    NaN cells (no data) are grey, :data:`NO_DATA_RGB`."""
    raw = np.asarray(values, dtype=float)
    v = np.nan_to_num(raw)
    top = float(v.max()) if vmax is None else float(vmax)
    scaled = np.clip((v - vmin) / (top - vmin if top > vmin else 1.0), 0.0, 1.0)
    bgr = cv2.applyColorMap(np.round(255 * scaled).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    rgb = bgr[:, :, ::-1].copy()
    rgb[np.isnan(raw)] = NO_DATA_RGB
    return rgb


def grid_image(values: np.ndarray) -> np.ndarray:
    """A map ``values[i_column_axis, i_row_axis]`` as image rows, the row axis pointing up."""
    return np.flipud(np.asarray(values).T)


def grid_pixel(point: np.ndarray, lower: np.ndarray, upper: np.ndarray, shape) -> np.ndarray:
    """Pixel position ``(u, v)`` of a point of a :func:`grid_image` spanning lower..upper."""
    h = (np.asarray(upper, dtype=float) - lower) / np.asarray(shape)
    return np.array([(point[0] - lower[0]) / h[0], (upper[1] - point[1]) / h[1]])
