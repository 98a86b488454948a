"""The palm-camera vision system of the abort paper, Sec. VI-B: how many markers are held,
and where.

Four steps (Fig. 8): :func:`background_subtraction`, :func:`colour_regions`,
:func:`edges_and_lines`, :func:`extract_markers`; :func:`run_pipeline` chains them and maps
each marker to the palm frame.  Pure: arrays in, arrays out (decoding JPEG bytes is the
one convenience, :func:`decode_image`).  What the code adds to the paper's description and
the image -> palm mapping: docs/replay.md, "The vision system".
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.geometry import marker_geometry, quat_to_matrix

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


# -- input checks ---------------------------------------------------------------------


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


# -- camera geometry --------------------------------------------------------------------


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


def _disk(diameter: float) -> np.ndarray:
    d = max(1, int(round(diameter)) | 1)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))


# -- step 1 ------------------------------------------------------------------------------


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


# -- step 2 ------------------------------------------------------------------------------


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
        closed = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _disk(occluder_gap_px))
        dark = hsv[..., 2] <= occluder_val_max
        mask = mask | (closed & dark)
    return remove_small_clusters(mask > 0, min_cluster_px)


# -- step 3 ------------------------------------------------------------------------------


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


# -- step 4 ------------------------------------------------------------------------------


def _sample(mask: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Nearest-pixel lookup of ``mask`` at (..., 2) points; outside the image is False."""
    u = np.rint(pts[..., 0]).astype(int)
    v = np.rint(pts[..., 1]).astype(int)
    h, w = mask.shape
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    out = np.zeros(u.shape, bool)
    out[inside] = mask[v[inside], u[inside]]
    return out


@dataclass
class _LineGeometry:
    """Sample points on both sides of every Hough segment (fixed for one image)."""

    length: np.ndarray  # (N,)
    plus: np.ndarray  # (N, J, K, 2) points at offsets +k along the normal (k < w)
    minus: np.ndarray  # (N, J, K, 2) points at offsets -k
    partner_plus: np.ndarray  # (N, J, P, 2) points about one marker width away, + side
    partner_minus: np.ndarray  # (N, J, P, 2) the same on the - side


def _line_geometry(lines: np.ndarray, width: float, n_along: int = 24, n_across: int = 6):
    p1, p2 = lines[:, :2], lines[:, 2:]
    vec = p2 - p1
    length = np.linalg.norm(vec, axis=1)
    direction = vec / np.maximum(length, 1e-9)[:, None]
    normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    t = (np.arange(n_along) + 0.5) / n_along
    along = (p1[:, None, :] + t[None, :, None] * vec[:, None, :])[:, :, None, :]  # (N, J, 1, 2)

    def offsets(k):
        return k[None, None, :, None] * normal[:, None, None, :]

    band = offsets(np.linspace(1.5, max(2.0, width - 1.5), n_across))
    partner = offsets(np.linspace(0.8 * width, 1.2 * width, 5))
    return _LineGeometry(length, along + band, along - band, along + partner, along - partner)


def partner_fractions(geom: _LineGeometry, edges: np.ndarray | None) -> np.ndarray:
    """(N, 2) fraction of each segment with an edge one marker width away, (+, -) sides.

    A fully visible marker shows both of its long edges a width apart: such edges are
    preferred, so that the front marker of an overlapping pair is taken first.
    """
    if edges is None or len(geom.length) == 0:
        return np.zeros((len(geom.length), 2))
    thick = cv2.dilate(edges.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    plus = _sample(thick, geom.partner_plus).any(axis=2).mean(axis=1)
    minus = _sample(thick, geom.partner_minus).any(axis=2).mean(axis=1)
    return np.stack([plus, minus], axis=1)


def score_lines(
    geom: _LineGeometry, colour: np.ndarray, partner: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Score each segment as a marker edge by the colour on each of its sides (step 4).

    A marker edge has a marker's width of colour on one side and none on the other.  At
    each sample along the segment, ``f`` is the colour fraction of the band (one marker
    width) on the marker side and ``g`` that of the near band (half a width) on the
    other side; ``score = length * mean(f * (1 - g)) * (1 + partner)``, in pixels of
    clean edge, where ``partner`` (:func:`partner_fractions`) is the fraction of the
    segment whose opposite marker edge is seen one width away.  A segment cutting
    across colour (both sides coloured) scores nothing.

    Returns
    -------
    score : (N,) best score of each segment
    side : (N,) +1 or -1, the side (along the segment normal) that holds the marker
    """
    if len(geom.length) == 0:
        return np.zeros(0), np.zeros(0, int)
    if partner is None:
        partner = np.zeros((len(geom.length), 2))
    plus = _sample(colour, geom.plus)
    minus = _sample(colour, geom.minus)
    near = plus.shape[2] // 2
    f_plus, f_minus = plus.mean(axis=2), minus.mean(axis=2)  # (N, J) colour fractions
    n_plus, n_minus = plus[:, :, :near].mean(axis=2), minus[:, :, :near].mean(axis=2)
    s_plus = (f_plus * (1.0 - n_minus)).mean(axis=1) * (1.0 + partner[:, 0])
    s_minus = (f_minus * (1.0 - n_plus)).mean(axis=1) * (1.0 + partner[:, 1])
    side = np.where(s_plus >= s_minus, 1, -1)
    return geom.length * np.maximum(s_plus, s_minus), side


def _runs(occupied: np.ndarray, max_gap: int) -> list[tuple[int, int]]:
    """(start, stop) index runs of True, merging runs separated by at most ``max_gap``."""
    idx = np.flatnonzero(occupied)
    if len(idx) == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > max_gap + 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    stops = np.concatenate([idx[breaks], [idx[-1]]]) + 1
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def refine_edge(colour: np.ndarray, line: np.ndarray, side: int, w_nominal: float) -> np.ndarray:
    """Move a Hough segment onto the colour boundary it stands for (least squares).

    Along the segment, the boundary is where the colour starts (looking from the
    non-colour side) within half a marker width of the segment; a line fitted to those
    boundary points, with outliers over 2 px dropped once, replaces the segment.

    Returns
    -------
    (2, 2) refined endpoints (same extent along the segment as ``line``).
    """
    p1, p2 = line[:2].astype(float), line[2:].astype(float)
    length = float(np.linalg.norm(p2 - p1))
    d = (p2 - p1) / max(length, 1e-9)
    n = side * np.array([-d[1], d[0]])
    t = np.linspace(0.0, length, max(4, int(length / 2)))
    half = int(np.ceil(0.5 * w_nominal))
    o = np.arange(-half, half + 1, dtype=float)
    pts = p1 + t[:, None, None] * d + o[None, :, None] * n
    inside = _sample(colour, pts)
    solid = inside[:, :-3] & inside[:, 1:-2] & inside[:, 2:-1] & inside[:, 3:]
    has = solid.any(axis=1)
    if has.sum() < 4:
        return np.array([p1, p2])
    tt, bb = t[has], o[np.argmax(solid[has], axis=1)]
    fit = np.polyfit(tt, bb, 1)
    good = np.abs(np.polyval(fit, tt) - bb) <= 2.0
    if good.sum() >= 4:
        fit = np.polyfit(tt[good], bb[good], 1)
    b0, b1 = np.polyval(fit, [0.0, length])
    return np.array([p1 + b0 * n, p2 + b1 * n])


def _axis_extent(
    t: np.ndarray, occupied: np.ndarray, length: float, max_gap: int, span: float
) -> tuple[float, float]:
    """Extent of a marker along its axis from the colour sampled on the axis.

    Starts from the run of colour (gaps up to ``max_gap`` bridged, e.g. a finger across
    the marker) that overlaps the edge segment ``[0, length]`` most, then adds further
    collinear runs on either side while the whole stays within ``span`` (a marker's
    length): a finger lying along the marker can hide a long middle part.
    """
    runs = _runs(occupied, max_gap)
    if not runs:
        return 0.0, length
    seg = (t >= 0) & (t <= length)
    overlaps = [int((occupied[a:b] & seg[a:b]).sum()) for a, b in runs]
    i = j = int(np.argmax(overlaps))
    while True:
        left = t[runs[j][1] - 1] - t[runs[i - 1][0]] if i > 0 else np.inf
        right = t[runs[j + 1][1] - 1] - t[runs[i][0]] if j + 1 < len(runs) else np.inf
        if min(left, right) > span:
            break
        if left <= right:
            i -= 1
        else:
            j += 1
    return float(t[runs[i][0]]), float(t[runs[j][1] - 1])


def _best_window(
    t: np.ndarray, occupied: np.ndarray, t0: float, t1: float, span: float, length: float
) -> tuple[float, float]:
    """The ``span``-long window of ``[t0, t1]`` holding the most colour, ties to the edge."""
    inside = (t >= t0) & (t <= t1)
    occ = (occupied & inside).astype(float)
    n = max(1, int(round(span)))
    csum = np.concatenate([[0.0], np.cumsum(occ)])
    counts = csum[n:] - csum[:-n]  # colour in [t[i], t[i + n - 1]]
    starts = t[: len(counts)]
    centre = starts + 0.5 * n - 0.5 * length
    valid = (starts >= t0 - 1) & (starts + n - 1 <= t1 + 1)
    if not valid.any():
        return t0, t1
    key = np.where(valid, counts - 1e-3 * np.abs(centre), -np.inf)
    i = int(np.argmax(key))
    return float(starts[i]), float(starts[i] + n - 1)


def _measure_width(colour, edges, p1, d, n, length, w_nominal, w_max) -> float:
    """A marker's width from its edge: the opposite edge, or the colour run across it.

    At samples along the edge, walk across the colour.  When the opposite edge (a Canny
    edge 0.75-1.3 nominal widths away) is seen at a third of the samples or more, the
    width is its median distance.  Otherwise it is the median run of colour, cut where
    a Canny edge is met past 0.75 of the nominal width (the boundary to an adjacent,
    parallel marker), clipped to [0.7 w, w_max].
    """
    t = np.linspace(0.05, 0.95, 16) * length
    k = np.arange(1, int(np.ceil(2.5 * w_nominal)) + 1)
    pts = p1 + t[:, None, None] * d + k[None, :, None] * n  # (J, K, 2)
    inside = _sample(colour, pts)
    run = np.cumprod(inside, axis=1).sum(axis=1)
    if edges is not None:
        hit = _sample(edges, pts) & (k >= 0.75 * w_nominal)[None, :]
        first = np.where(hit.any(axis=1), np.argmax(hit, axis=1), len(k))
        near = (k[np.minimum(first, len(k) - 1)] <= 1.3 * w_nominal) & (first < len(k))
        if near.mean() >= 1 / 3:
            return float(np.clip(np.median(k[first[near]]) + 0.5, 0.7 * w_nominal, w_max))
        run = np.minimum(run, first)
    run = run[run >= 0.3 * w_nominal].astype(float)
    if len(run) == 0:
        return w_nominal
    return float(np.clip(np.median(run) + 1.0, 0.7 * w_nominal, w_max))


def marker_from_edge(
    colour: np.ndarray,
    line: np.ndarray,
    side: int,
    score: float,
    w_nominal: float,
    params: VisionParams,
    l_nominal: float,
    edges: np.ndarray | None = None,
) -> tuple[PixelMarker, np.ndarray]:
    """The marker whose edge is ``line`` (colour on ``side``), and its image region.

    The segment is first moved onto the colour boundary (:func:`refine_edge`).  The
    marker's width is measured across the colour from the edge (to the opposite edge
    when it is seen), its axis runs half a width inside the edge, and its extent is the
    run of colour along that axis, bridging occlusion gaps (a finger across the marker)
    up to a marker's length ``L`` at the marker's apparent scale; a run longer than
    ``split_frac * L`` is two collinear markers, of which the one around the edge is
    kept (:func:`_best_window`).

    Returns
    -------
    marker : PixelMarker
    region : (H, W) bool, the marker's rectangle (to subtract from the colour)
    """
    p1, p2 = refine_edge(colour, line, side, w_nominal)
    length = float(np.linalg.norm(p2 - p1))
    d = (p2 - p1) / max(length, 1e-9)
    n = side * np.array([-d[1], d[0]])
    width = _measure_width(
        colour, edges, p1, d, n, length, w_nominal, params.max_width_frac * w_nominal
    )
    a0 = p1 + 0.5 * width * n
    # perspective: a marker that looks wider is nearer the camera and looks longer too
    l_expected = l_nominal * max(1.0, width / w_nominal)
    reach = params.max_length_frac * l_expected
    t = np.arange(-reach, length + reach + 1.0)
    across = np.array([-0.25, 0.0, 0.25]) * width
    pts = a0 + t[:, None, None] * d + across[None, :, None] * n
    occupied = _sample(colour, pts).any(axis=1)
    t0, t1 = _axis_extent(
        t, occupied, length, int(params.axis_gap_frac * w_nominal), params.span_frac * l_expected
    )
    if t1 - t0 > params.split_frac * l_expected:  # longer than one marker: two collinear
        t0, t1 = _best_window(t, occupied, t0, t1, l_expected, length)
    axis = np.array([a0 + t0 * d, a0 + t1 * d])
    region = _rectangle(colour.shape, axis, width + 4.0)
    area = int((region & colour).sum())
    return PixelMarker(axis, np.array([p1, p2]), width, float(score), area, "edge"), region


def _rectangle(shape, axis: np.ndarray, width: float) -> np.ndarray:
    """Filled rectangle of ``width`` around the segment ``axis`` (2, 2)."""
    d = axis[1] - axis[0]
    length = np.linalg.norm(d)
    d = d / max(length, 1e-9) if length > 0 else np.array([1.0, 0.0])
    n = np.array([-d[1], d[0]])
    h = 0.5 * width
    ends = np.array([axis[0] - 2 * d, axis[1] + 2 * d])
    poly = np.array([ends[0] + h * n, ends[1] + h * n, ends[1] - h * n, ends[0] - h * n])
    img = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(img, np.rint(poly).astype(np.int32), 1)
    return img > 0


def marker_from_blob(colour: np.ndarray) -> tuple[PixelMarker, np.ndarray]:
    """Fallback marker when colour is left but no line scores as a marker edge.

    Takes the largest colour cluster (e.g. a marker seen end-on, Sec. VI-B's one
    failure), with its principal axis as the axis.
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(colour.astype(np.uint8), connectivity=8)
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    region = labels == biggest
    v, u = np.nonzero(region)
    pts = np.stack([u, v], axis=1).astype(float)
    centre = pts.mean(axis=0)
    cov = np.cov((pts - centre).T) if len(pts) > 2 else np.eye(2)
    _, evecs = np.linalg.eigh(cov)
    d = evecs[:, -1]
    proj = (pts - centre) @ d
    axis = np.array([centre + proj.min() * d, centre + proj.max() * d])
    inner = cv2.distanceTransform(region.astype(np.uint8), cv2.DIST_L2, 3)
    width = 2.0 * float(inner.max())  # thickness: diameter of the largest inscribed disk
    area = int(region.sum())
    return PixelMarker(axis, axis.copy(), width, float(np.sqrt(area)), area, "blob"), region


def clean_colour(colour: np.ndarray, open_px: float, min_cluster_px: int) -> np.ndarray:
    """Remove slivers thinner than ``open_px`` and clusters under ``min_cluster_px``."""
    opened = cv2.morphologyEx(colour.astype(np.uint8), cv2.MORPH_OPEN, _disk(open_px)) > 0
    return remove_small_clusters(opened, min_cluster_px)


def extract_markers(
    colour: np.ndarray,
    lines: np.ndarray,
    width_px: float,
    length_px: float,
    params: VisionParams | None = None,
    edges: np.ndarray | None = None,
) -> tuple[list[PixelMarker], np.ndarray]:
    """Step 4 (Sec. VI-B): iteratively take the most likely marker and subtract it.

    Each round re-scores every Hough segment on the colour that is left
    (:func:`score_lines`), takes the best edge as a marker (:func:`marker_from_edge`),
    subtracts the marker's region and cleans the rest (:func:`clean_colour`).  It stops
    when less colour is left than ``min_marker_area_frac`` of a marker's image area.
    When enough colour is left but no segment scores as an edge (a marker seen end-on
    has no long straight edge), the largest cluster is taken as a marker
    (:func:`marker_from_blob`).

    Parameters
    ----------
    colour : (H, W) bool colour mask of step 2.
    lines : (N, 4) Hough segments of step 3.
    width_px, length_px : apparent size of a marker lying on the palm.

    Returns
    -------
    markers : list of PixelMarker, most likely first
    remaining : (H, W) bool colour left unexplained
    """
    p = params or VisionParams()
    a_min = p.min_marker_area_frac * width_px * length_px
    min_cluster = int(p.min_cluster_frac * width_px**2)
    geom = _line_geometry(lines, width_px)
    partner = partner_fractions(geom, edges)
    remaining = clean_colour(colour, p.open_frac * width_px, min_cluster)
    markers: list[PixelMarker] = []
    for _ in range(4 * p.max_markers):  # rounds, including those that explain colour away
        if remaining.sum() < a_min or len(markers) >= p.max_markers:
            break
        scores, sides = score_lines(geom, remaining, partner)
        best = int(np.argmax(scores)) if len(scores) else -1
        marker = None
        if best >= 0 and scores[best] >= p.min_edge_score_frac * width_px:
            marker, region = marker_from_edge(
                remaining,
                lines[best],
                int(sides[best]),
                scores[best],
                width_px,
                p,
                length_px,
                edges,
            )
            if marker.area < a_min:
                remaining &= ~region  # too little colour for a marker: explained away
                remaining = clean_colour(remaining, p.open_frac * width_px, min_cluster)
                continue
        if marker is None:
            marker, region = marker_from_blob(remaining)
            if marker.width < p.min_blob_width_frac * width_px:
                remaining &= ~region  # fragments thinner than a marker: explained away
                remaining = clean_colour(remaining, p.open_frac * width_px, min_cluster)
                continue
        host = _collinear_host(markers, marker, width_px, length_px, p)
        if host is None:
            markers.append(marker)
        else:  # the rest of a marker already found (longer than expected: near the camera)
            markers[host] = _merge(markers[host], marker)
        remaining &= ~cv2.dilate(region.astype(np.uint8), _disk(3)).astype(bool)
        remaining = clean_colour(remaining, p.open_frac * width_px, min_cluster)
    return markers, remaining


def _collinear_host(
    markers: list[PixelMarker], new: PixelMarker, w: float, length: float, p: VisionParams
) -> int | None:
    """Index of a found marker that ``new`` continues along its axis, if any.

    ``new`` continues marker ``m`` when both of its axis ends lie within half of ``m``'s
    width from ``m``'s axis line and the two together are no longer than one marker
    at ``m``'s apparent scale: ``merge_frac * L * max(1, width(m) / w)`` (a marker nearer the
    camera looks both wider and longer).
    """
    for i, m in enumerate(markers):
        d = m.axis[1] - m.axis[0]
        norm = np.linalg.norm(d)
        if norm < 1e-9:
            continue
        d = d / norm
        rel = new.axis - m.axis[0]
        lateral = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])
        if np.any(lateral > 0.5 * max(m.width, w)):
            continue
        t = np.concatenate([[0.0, norm], rel @ d])
        if np.ptp(t) <= p.merge_frac * length * max(1.0, m.width / w):
            return i
    return None


def _merge(host: PixelMarker, part: PixelMarker) -> PixelMarker:
    """``host`` extended along its axis over ``part``."""
    d = host.axis[1] - host.axis[0]
    d = d / np.linalg.norm(d)
    t = np.concatenate(
        [[0.0, float(np.linalg.norm(host.axis[1] - host.axis[0]))], (part.axis - host.axis[0]) @ d]
    )
    axis = np.array([host.axis[0] + t.min() * d, host.axis[0] + t.max() * d])
    return dataclasses.replace(host, axis=axis, area=host.area + part.area)


def count_confidence(markers: list[PixelMarker], remaining_px: int, a_min: float) -> float:
    """How clear-cut the count is, in [0, 1].

    The smallest of: the margin of the stopping rule (``1 - left / a_min``, colour left
    over that nearly made another marker), and for each counted marker the margin by
    which its colour exceeded ``a_min`` (``area / a_min - 1``, capped at 1), halved for
    blob markers (no straight edge).
    """
    margins = [1.0 - min(remaining_px / a_min, 1.0)]
    for m in markers:
        margin = min(m.area / a_min - 1.0, 1.0)
        margins.append(0.5 * margin if m.kind == "blob" else margin)
    return float(np.clip(min(margins), 0.0, 1.0))


# -- drawing the steps -------------------------------------------------------------------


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


# -- the whole pipeline ------------------------------------------------------------------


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
