"""Step 4 of the vision system (abort paper, Sec. VI-B, Fig. 8 e): markers extracted from
the Hough lines and the colour regions, one after another, and the confidence of the count."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np
from grasplog.analytics.vision.params import PixelMarker, VisionParams
from grasplog.analytics.vision.steps import disk_kernel, remove_small_clusters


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
    opened = cv2.morphologyEx(colour.astype(np.uint8), cv2.MORPH_OPEN, disk_kernel(open_px)) > 0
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
        remaining &= ~cv2.dilate(region.astype(np.uint8), disk_kernel(3)).astype(bool)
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
