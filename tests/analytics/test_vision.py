"""The vision system (Sec. VI-B): each step on synthetic images with known answers, the
whole pipeline on a recorded session against the simulator, clear errors, and the CLI."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import polars as pl
import pytest
from grasplog.analytics.vision import files as VF
from grasplog.analytics.vision.accuracy import build_report, pose_errors, render_report
from grasplog.analytics.vision.camera import (
    decode_image,
    marker_image_size,
    palm_to_pixels,
    pixels_to_palm,
)
from grasplog.analytics.vision.evaluation import run_session
from grasplog.analytics.vision.extraction import _line_geometry, score_lines
from grasplog.analytics.vision.montage import LABEL_HEIGHT
from grasplog.analytics.vision.params import (
    MARKER_DIAMETER,
    MARKER_LENGTH,
    PLANE_HEIGHT,
    STEP_KEYS,
    VisionInputError,
)
from grasplog.analytics.vision.pipeline import run_pipeline
from grasplog.analytics.vision.results import TABLE_SCHEMA, GraspVision, SessionVision
from grasplog.analytics.vision.steps import background_subtraction, colour_regions, edges_and_lines
from grasplog.analytics.vision.truth import frames_of, wrong_class
from grasplog.schemas.ground.errors import DataError, RecordingError
from grasplog.schemas.recording.layout import grasp_files
from grasplog.schemas.recording.reader import read_grasp
from helpers import run_cli

# -- a synthetic camera: palm plane fronto-parallel, 0.2 m in front of the camera ------------

W, H, F = 200, 160, 200.0
K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1.0]])
DEPTH = 0.2  # metres, camera to the plane z = PLANE_HEIGHT
PALM_POSE = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
# optical frame looking down the palm's -z: rotation of pi about x, i.e. quaternion (0, 1, 0, 0)
CAMERA_POSE = np.array([0.0, 0.0, DEPTH + PLANE_HEIGHT, 0.0, 1.0, 0.0, 0.0])
W_PX = F * MARKER_DIAMETER / DEPTH  # 18 px
YELLOW = (242, 224, 20)


def backdrop(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.full((H, W, 3), 110, np.float32)
    img[::20] = 95  # some texture
    img += rng.normal(0, 3, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def draw_marker(img: np.ndarray, centre_xy, angle: float, length: float = MARKER_LENGTH):
    """Draw a flat marker (a round-capped yellow bar) at palm-plane centre and axis angle."""
    c = np.array([centre_xy[0], centre_xy[1], PLANE_HEIGHT])
    half = 0.5 * (length - MARKER_DIAMETER) * np.array([np.cos(angle), np.sin(angle), 0])
    ends = palm_to_pixels(np.stack([c - half, c + half]), K, CAMERA_POSE, PALM_POSE)
    a, b = (tuple(int(round(v)) for v in e) for e in ends)
    cv2.line(img, a, b, YELLOW, int(round(W_PX)), cv2.LINE_AA)
    return ends


def image_angle(ends: np.ndarray) -> float:
    d = ends[1] - ends[0]
    return float(np.arctan2(d[1], d[0]) % np.pi)


def angle_diff(a: float, b: float) -> float:
    d = abs(a - b) % np.pi
    return min(d, np.pi - d)


@pytest.fixture
def one_marker():
    cal = backdrop()
    frame = cal.copy()
    ends = draw_marker(frame, (0.01, -0.005), np.deg2rad(30))
    return frame, cal, ends


# -- camera geometry ------------------------------------------------------------------------------


def test_pixels_and_palm_plane_round_trip():
    pts = np.array([[0.0, 0.0, PLANE_HEIGHT], [0.03, -0.02, PLANE_HEIGHT]])
    uv = palm_to_pixels(pts, K, CAMERA_POSE, PALM_POSE)
    assert np.allclose(uv[0], [W / 2, H / 2])
    assert np.allclose(pixels_to_palm(uv, K, CAMERA_POSE, PALM_POSE), pts[:, :2], atol=1e-12)
    w, length = marker_image_size(K, CAMERA_POSE, PALM_POSE)
    assert w == pytest.approx(18.0) and length == pytest.approx(120.0)


# -- the four steps on synthetic images ------------------------------------------------------------


def test_background_subtraction_keeps_only_the_marker(one_marker):
    frame, cal, _ = one_marker
    drawn = np.any(frame != cal, axis=2)
    fg = background_subtraction(frame, cal)
    inter, union = (fg & drawn).sum(), (fg | drawn).sum()
    assert inter / union > 0.85
    # a global lighting change is "reasonably similar": still only the marker
    brighter = np.clip(frame.astype(int) * 1.15, 0, 255).astype(np.uint8)
    fg2 = background_subtraction(brighter, cal)
    assert (fg2 & ~cv2.dilate(drawn.astype(np.uint8), np.ones((5, 5))).astype(bool)).sum() < 20


def test_colour_regions_find_one_region_and_drop_small_clusters(one_marker):
    frame, cal, _ = one_marker
    frame = frame.copy()
    frame[10:13, 10:13] = YELLOW  # a 9-pixel speck
    fg = background_subtraction(frame, cal)
    colour = colour_regions(frame, fg, min_cluster_px=40)
    n, _ = cv2.connectedComponents(colour.astype(np.uint8))
    assert n - 1 == 1
    assert not colour[10:13, 10:13].any()


def test_hough_finds_the_long_edges_at_the_known_angle(one_marker):
    frame, cal, ends = one_marker
    colour = colour_regions(frame, background_subtraction(frame, cal))
    edges, lines = edges_and_lines(frame, colour, min_length_px=1.5 * W_PX, max_gap_px=10)
    assert edges.any() and len(lines) >= 2
    true = image_angle(ends)
    angles = np.arctan2(lines[:, 3] - lines[:, 1], lines[:, 2] - lines[:, 0]) % np.pi
    along = [ln for ln, a in zip(lines, angles, strict=True) if angle_diff(a, true) < np.deg2rad(3)]
    assert along, f"no line at {np.degrees(true):.1f} deg: {np.degrees(angles)}"
    # the long edges lie half a marker width either side of the axis
    d = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    n = np.array([-d[1], d[0]])
    offsets = [float((0.5 * (ln[:2] + ln[2:]) - ends[0]) @ n) for ln in along]
    assert min(offsets) < -0.3 * W_PX and max(offsets) > 0.3 * W_PX


def test_extraction_counts_one_marker_at_the_right_pose(one_marker):
    frame, cal, _ = one_marker
    res = run_pipeline(frame, cal, K, CAMERA_POSE, PALM_POSE)
    assert res.count == 1
    m = res.markers[0]
    assert angle_diff(m.axis_angle, np.deg2rad(30)) < np.deg2rad(2)
    assert np.linalg.norm(m.position - [0.01, -0.005]) < 0.0015
    assert m.kind == "edge" and m.score > 0
    assert res.confidence > 0.5
    assert list(res.steps) == list(STEP_KEYS)
    for img in res.steps.values():
        assert img.shape == frame.shape and img.dtype == np.uint8


def test_two_crossing_markers_count_two():
    cal = backdrop(1)
    frame = cal.copy()
    draw_marker(frame, (0.0, 0.0), np.deg2rad(20))
    draw_marker(frame, (0.005, 0.0), np.deg2rad(110))
    res = run_pipeline(frame, cal, K, CAMERA_POSE, PALM_POSE)
    assert res.count == 2
    found = sorted(np.degrees(m.axis_angle) for m in res.markers)
    assert found[0] == pytest.approx(20, abs=3) and found[1] == pytest.approx(110, abs=3)


def test_no_marker_counts_zero_with_confidence():
    cal = backdrop(2)
    res = run_pipeline(cal.copy(), cal, K, CAMERA_POSE, PALM_POSE)
    assert res.count == 0 and res.markers == [] and res.confidence == 1.0


def test_score_prefers_an_edge_with_colour_on_one_side():
    colour = np.zeros((60, 100), bool)
    colour[20:38, 10:90] = True  # an 18-px-wide bar
    lines = np.array([[10, 20, 90, 20], [10, 29, 90, 29], [10, 57, 90, 57]], float)
    geom = _line_geometry(lines, 18.0)
    score, side = score_lines(geom, colour)
    assert np.argmax(score) == 0  # the edge, not the middle (colour both sides) or outside
    assert side[0] == 1  # colour is on +normal = +v side of a left-to-right segment
    assert score[1] < 0.2 * score[0] and score[2] == 0


# -- clear errors ----------------------------------------------------------------------------------


def test_errors_are_clear(one_marker):
    frame, cal, _ = one_marker
    with pytest.raises(VisionInputError, match="calibration"):
        run_pipeline(frame, None, K, CAMERA_POSE, PALM_POSE)
    with pytest.raises(VisionInputError, match="empty"):
        run_pipeline(np.zeros((0, 0, 3), np.uint8), cal, K, CAMERA_POSE, PALM_POSE)
    with pytest.raises(VisionInputError, match="must come from the same camera"):
        run_pipeline(frame[:100], cal, K, CAMERA_POSE, PALM_POSE)
    big_k = K.copy()
    big_k[:2, 2] *= 4  # the intrinsics of an image four times as large
    with pytest.raises(VisionInputError, match="does not fit a 200x160 image"):
        run_pipeline(frame, cal, big_k, CAMERA_POSE, PALM_POSE)
    with pytest.raises(VisionInputError, match="RGB"):
        run_pipeline(frame[..., 0], cal[..., 0], K, CAMERA_POSE, PALM_POSE)
    with pytest.raises(VisionInputError, match="corrupt"):
        decode_image(b"\xff\xd8 not a jpeg")
    with pytest.raises(VisionInputError, match="missing or empty"):
        decode_image(b"")
    err = VisionInputError("x")
    assert isinstance(err, DataError) and isinstance(err, ValueError)


# -- the report's arithmetic ---------------------------------------------------------------------


def _row(gid: int, truth: int, count: int) -> GraspVision:
    return GraspVision("s", gid, count, 1.0, truth, [0.0] * count, [0.0] * count, [0.0] * count)


def test_confusion_matrices_and_accuracies():
    pairs = [(0, 0), (1, 1), (1, 2), (2, 2), (2, 3), (3, 3), (5, 4), (4, 1), (6, 9)]
    rows = [_row(i, t, c) for i, (t, c) in enumerate(pairs)]
    result = SessionVision(session_dir=None, session_id="s", rows=rows, damaged=[])
    r = build_report(result)
    assert r.confusion_012 == [[1, 0, 0], [0, 1, 1], [0, 1, 5]]
    # rows truth 2, 3, 4+; columns vision 0-1, 2, 3, 4+
    assert r.confusion_234 == [[0, 1, 1, 0], [0, 0, 1, 0], [1, 0, 0, 2]]
    assert (r.accuracy_012.correct, r.accuracy_012.n) == (7, 9)
    assert (r.accuracy_234.correct, r.accuracy_234.n) == (4, 6)
    assert r.paper_012.correct == 265 and r.paper_234.n == 133
    assert wrong_class(3, 2) and not wrong_class(9, 6) and not wrong_class(4, 5)


# -- a recorded session against the simulator -----------------------------------------------------


@pytest.fixture(scope="module")
def session_vision(tiny_session):
    result = run_session(tiny_session, workers=1)
    return result, build_report(result)


def test_counts_and_poses_on_a_recorded_session(session_vision):
    result, report = session_vision
    assert len(result.rows) == 6 and not result.damaged
    right = sum(min(r.count, 2) == min(r.truth_count, 2) for r in result.rows)
    assert right >= 5, [(r.grasp_id, r.truth_count, r.count) for r in result.rows]
    assert report.grasps == 6 and np.sum(report.confusion_012) == 6
    pos, ang = pose_errors(result.rows)
    assert pos, "the tiny session should hold a singulated grasp"
    assert np.median(pos) < 5.0 and np.median(ang) < 5.0
    text = render_report(report)
    assert "265/266" in text and "126/133" in text and "position error" in text


def test_derived_table_round_trip_and_missing_table(session_vision, tiny_session, tmp_path):
    result, report = session_vision
    table = VF.save_results(result, report, tmp_path)
    df = pl.read_parquet(table)
    assert df.columns == list(TABLE_SCHEMA)
    assert dict(df.schema) == TABLE_SCHEMA and df.height == 6
    labels = VF.load_vision_labels(tiny_session, table)
    assert labels.columns[:3] == ["session_id", "grasp_id", "count"]
    assert labels["count"].to_list() == df.sort("grasp_id")["count"].to_list()
    with pytest.raises(DataError, match="grasplog vision"):
        VF.load_vision_labels(tiny_session, tmp_path / "absent.parquet")


def test_corrupt_or_missing_image_in_a_recording_is_a_clear_error(tiny_session):
    record = read_grasp(grasp_files(tiny_session)[0], images=True)
    with pytest.raises(RecordingError, match="corrupt"):
        frames_of(dataclasses.replace(record, image_jpeg=b"\xff\xd8\xff garbage"))
    with pytest.raises(RecordingError, match="calibration image"):
        frames_of(dataclasses.replace(record, calibration_jpeg=None))


# -- the command line ------------------------------------------------------------------------------


def test_cli_report_and_step_images(tiny_session, tmp_path):
    out = run_cli("vision", str(tiny_session), "--workers", "1", "-q", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "265/266" in out.stdout and "{2, 3, 4+}" in out.stdout
    assert (tmp_path / VF.TABLE_FILE).is_file() and (tmp_path / VF.REPORT_FILE).is_file()
    out = run_cli("vision", str(tiny_session), "--grasp", "0", "--save-dir", str(tmp_path))
    assert out.returncode == 0, out.stderr
    png = tmp_path / "grasp_000000_vision.png"
    assert str(png) in out.stdout
    img = cv2.imread(str(png))
    strip = LABEL_HEIGHT  # a label above each tile, the colour legend below
    assert img.shape == (2 * (240 + strip) + strip, 3 * 320, 3)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["/nonexistent/session"], "no such directory"),
        (["{session}", "--grasp", "x"], "--grasp takes grasp ids"),
        (["{session}", "--grasp", "999"], "no grasp 999"),
    ],
)
def test_cli_errors_are_one_line(tiny_session, args, needle):
    out = run_cli("vision", *[a.format(session=tiny_session) for a in args])
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
