"""The vision system's constants and types (abort paper, Sec. VI-B): the marker's size, the
tunable constants of the four steps, and what the steps return."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.geometry import marker_geometry

#: The bin marker (scene.xml, class "marker"): diameter and length, caps included (metres).
MARKER_DIAMETER = marker_geometry().diameter


MARKER_LENGTH = marker_geometry().length


#: Height of the back-projection plane above the palm face (palm-frame z), metres.
PLANE_HEIGHT = 0.009


#: Keys of :attr:`VisionResult.steps`, in pipeline order (Fig. 8 b-e).
STEP_KEYS = ("background", "colour", "edges", "markers")


#: the four steps as ``run_pipeline(..., timings=...)`` reports them
STEP_TIMING_KEYS = ("1 background", "2 colour", "3 edges+Hough", "4 extraction")


class VisionInputError(DataError, ValueError):
    """An image or camera model the vision system cannot work with (one-line message)."""


@dataclass(frozen=True)
class VisionParams:
    """Tunable constants of the four steps (pixel sizes scale with the marker's image size).

    Sizes given as ``*_frac`` are multiples of the marker's apparent width ``w`` (or of
    its apparent area ``w * L``), computed from the camera model, so the pipeline does
    not depend on the image resolution.
    """

    # step 1: background subtraction
    bg_blur: int = 5  # Gaussian kernel, pixels (odd)
    bg_threshold: float = 25.0  # grey levels of difference that count as "not similar"
    # step 2: colour regions (OpenCV HSV: hue 0..180)
    hue_min: int = 15
    hue_max: int = 40
    sat_min: int = 90
    val_min: int = 60
    min_cluster_frac: float = 0.15  # clusters smaller than this * w^2 are removed
    occluder_val_max: int = 70  # brightness of the dark fingers (HSV V)
    occluder_gap_frac: float = 0.7  # finger gaps re-joined, in w (0: off)
    # step 3: edges and lines
    canny_low: int = 40
    canny_high: int = 100
    edge_band_frac: float = 0.2  # keep edges within this * w of colour
    hough_threshold: int = 18  # votes
    min_line_frac: float = 1.5  # minimum Hough segment length, in w
    max_gap_frac: float = 0.8  # largest gap bridged by a Hough segment, in w
    # step 4: marker extraction
    min_edge_score_frac: float = 1.5  # an edge must score this * w (edge pixels of colour)
    min_marker_area_frac: float = 0.1  # colour left for another marker: this * w * L
    open_frac: float = 0.25  # opening disk diameter after each subtraction, in w
    max_width_frac: float = 1.6  # widest single marker accepted, in w
    max_length_frac: float = 1.5  # farthest a marker's colour is followed, in L
    axis_gap_frac: float = 1.6  # occlusion gaps always bridged along a marker axis, in w
    span_frac: float = 1.1  # collinear colour within this * L along an axis is one marker
    split_frac: float = 1.1  # colour runs longer than this * L are two collinear markers
    merge_frac: float = 1.25  # a collinear piece within this * L (at the marker's scale) merges
    min_blob_width_frac: float = 0.6  # a blob marker is at least this thick, in w
    max_markers: int = 15
    # image -> palm mapping
    plane_height: float = PLANE_HEIGHT


@dataclass
class PixelMarker:
    """One marker found by step 4, in image coordinates (pixels, (u, v) = (column, row))."""

    axis: np.ndarray  # (2, 2) endpoints of the marker axis
    edge: np.ndarray  # (2, 2) endpoints of the chosen edge (= axis for blob markers)
    width: float  # pixels
    score: float  # edge score in pixels of edge length (blob: sqrt of area)
    area: int  # colour pixels the marker explained
    kind: str  # "edge" (found from a Hough line) or "blob" (no line: e.g. seen end-on)

    @property
    def centre(self) -> np.ndarray:
        return self.axis.mean(axis=0)


@dataclass
class VisionMarker:
    """One detected marker in the palm frame."""

    position: np.ndarray  # (2,) metres, palm-frame (x, y) of the marker centre
    axis_angle: float  # radians in [0, pi), marker axis direction in the palm plane
    line_px: tuple[tuple[float, float], tuple[float, float]]  # image endpoints of the axis
    score: float  # evidence, pixels of marker edge (blob markers: sqrt of area)
    kind: str = "edge"  # "edge" or "blob" (no straight edge found, e.g. seen end-on)


@dataclass
class VisionResult:
    """What the vision system says about one palm image."""

    count: int
    markers: list[VisionMarker]
    confidence: float  # 0..1, how clear-cut the count is (see :func:`count_confidence`)
    steps: dict[str, np.ndarray] = field(default_factory=dict)  # STEP_KEYS -> RGB uint8
