"""``grasplog view`` and the Rerun logging layer, checked by reading the .rrd back with Rerun.

Everything is read back with Rerun's own tooling (``rerun rrd verify`` and
``rerun.chunk.RrdReader``), not with the writer's bookkeeping.  Derived results of
``derived/replay`` and ``derived/vision`` are small synthetic files written to their
contracts; ``derived/postgrasp`` is fitted and written by the post-grasp framework's own
writers (``derived_results.fit_postgrasp``).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import types
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pytest
import rerun as rr
from derived_results import fit_postgrasp, replay_probability_rows
from grasplog.analytics.postgrasp.files import POSTGRASP_RULES, RULE_LABELS, load_postgrasp
from grasplog.analytics.view.session import APP_ID, log_session
from grasplog.analytics.view.shapes import marker_segments_palm, palm_to_world, project
from grasplog.analytics.view.sources import select_grasp_files
from grasplog.schemas.ground.errors import DataError, GrasplogError, SessionError
from grasplog.schemas.ground.geometry import marker_geometry as marker_shape
from grasplog.schemas.ground.geometry import quat_to_matrix
from grasplog.schemas.recording.layout import grasp_files, load_session
from grasplog.schemas.recording.reader import read_grasp
from helpers import rerun_cli, run_cli
from rerun.chunk import RrdReader

from grasplog.options import parse_grasp_ids

RERUN = rerun_cli()
VISION_STEPS = ("background", "colour", "edges", "markers")


# --------------------------------------------------------------------------- helpers


def rrd_rows(path: Path) -> tuple[dict[str, int], dict[str, int]]:
    """(temporal rows, static rows) per entity path of the recording in an .rrd file."""
    temporal: dict[str, int] = defaultdict(int)
    static: dict[str, int] = defaultdict(int)
    for chunk in RrdReader(path).stream().to_chunks():
        (static if chunk.is_static else temporal)[chunk.entity_path] += chunk.num_rows
    return dict(temporal), dict(static)


def blueprint_views(path: Path) -> dict[str, str]:
    """{view origin: view class} of the default blueprint stored in an .rrd file."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    views = {}
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        cols = {name.split(":")[-1]: name for name in batch.schema.names}
        if "space_origin" in cols and "class_identifier" in cols:
            origin = batch.column(cols["space_origin"]).to_pylist()[-1][0]
            views[origin] = batch.column(cols["class_identifier"]).to_pylist()[-1][0]
    return views


def verify(path: Path) -> None:
    out = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr + out.stdout


def log_to_file(session: Path, path: Path, **kwargs):
    """Run :func:`log_session` into an .rrd file, in this process."""
    rec = rr.RecordingStream(APP_ID)
    rec.save(str(path))
    summary = log_session(session, recording=rec, **kwargs)
    rec.flush()
    rec.disconnect()
    return summary


def encoder_rows(session: Path, ids=None) -> int:
    """Expected signature rows: every raw encoder sample, plus one line break per grasp."""
    files = [p for p in grasp_files(session) if ids is None or read_grasp(p).grasp_id in ids]
    return sum(len(read_grasp(p, images=False).encoder_t) + 1 for p in files)


@pytest.fixture()
def session_copy(tiny_session, tmp_path) -> Path:
    """A private copy of the tiny session, free to receive derived results."""
    dst = tmp_path / "tiny"
    shutil.copytree(tiny_session, dst)
    return dst


@pytest.fixture(scope="module")
def fitted_postgrasp(tmp_path_factory) -> Path:
    """``derived/postgrasp`` fitted once for the module (place and insert)."""
    return fit_postgrasp(tmp_path_factory.mktemp("postgrasp"), tasks=("place", "insert"))


def with_postgrasp(session: Path, fitted: Path) -> Path:
    """``fitted`` copied into ``session``'s ``derived/postgrasp``; returns that folder."""
    out = session / "derived" / "postgrasp"
    if out.exists():
        shutil.rmtree(out)
    shutil.copytree(fitted, out)
    return out


def write_replay_results(session: Path, ns=(2, 4)) -> dict[int, bool]:
    """Synthetic replay results; even grasp ids abort at their first abort point."""

    def values(r, n, i) -> dict:
        even = r.grasp_id % 2 == 0
        return dict(t=i * r.grasp_duration / n, p=0.1 if even else 0.8, cutoff=0.3,
                    aborted=even and i == 1, success=r.success)  # fmt: skip

    rows = replay_probability_rows(session, ns, values)
    aborted = {row["grasp_id"]: row["grasp_id"] % 2 == 0 for row in rows}
    out = session / "derived" / "replay"
    out.mkdir(parents=True, exist_ok=True)
    pl.DataFrame(rows).write_parquet(out / "probabilities.parquet")
    table = {
        "rows": [
            {
                "n": n,
                "tau_tuned": 2.0 - 0.1 * k,
                "tau_holdout": 2.1 - 0.1 * k,
                "tau_holdout_ci": [1.9 - 0.1 * k, 2.3 - 0.1 * k],
                "improvement_tuned": 0.1 * k,
                "improvement_holdout": 0.05 * k,
            }
            for k, n in enumerate((1, *ns))
        ],
        "baseline_tau": 2.17,
    }
    (out / "table.json").write_text(json.dumps(table))
    return aborted


def write_vision_results(session: Path) -> None:
    sid = load_session(session)["session_id"]
    recs = [read_grasp(p, images=False) for p in grasp_files(session)]
    out = session / "derived" / "vision"
    out.mkdir(parents=True, exist_ok=True)
    pl.DataFrame(
        {
            "session_id": [sid] * len(recs),
            "grasp_id": [r.grasp_id for r in recs],
            "count": [r.n_markers for r in recs],
            "confidence": [0.9] * len(recs),
            "truth_count": [r.n_markers for r in recs],
            "marker_x": [[h.position[0] for h in r.held] for r in recs],
            "marker_y": [[h.position[1] for h in r.held] for r in recs],
            "marker_axis_angle": [[h.axis_angle for h in r.held] for r in recs],
        }
    ).write_parquet(out / "grasps.parquet")


def static_text(path: Path, entity: str) -> str:
    """The text of a static TextDocument in an .rrd file."""
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path == entity and chunk.is_static:
            batch = chunk.to_record_batch()
            (col,) = [n for n in batch.schema.names if n.endswith(":text")]
            return batch.column(col).to_pylist()[-1][0]
    raise AssertionError(f"no static {entity} in {path}")


@dataclass
class FakeMarker:
    position: np.ndarray
    axis_angle: float
    line_px: tuple


@dataclass
class FakeResult:
    count: int
    markers: list
    confidence: float
    steps: dict = field(default_factory=dict)


def fake_pipeline(frame_rgb, calibration_rgb, camera_k, camera_pose, palm_pose):
    """Stands in for analytics.vision.pipeline.run_pipeline: one marker, the frame as every step."""
    marker = FakeMarker(np.array([0.0, 0.01]), 0.5, ((10.0, 20.0), (60.0, 80.0)))
    return FakeResult(1, [marker], 0.75, {k: frame_rgb for k in VISION_STEPS})


def install_vision(monkeypatch, run_pipeline) -> None:
    """Make ``import analytics.vision.pipeline`` give ``run_pipeline`` (None: make the import fail)."""
    if run_pipeline is None:
        monkeypatch.setitem(sys.modules, "grasplog.analytics.vision.pipeline", None)
    else:
        module = types.ModuleType("grasplog.analytics.vision.pipeline")
        module.run_pipeline = run_pipeline
        monkeypatch.setitem(sys.modules, "grasplog.analytics.vision.pipeline", module)


# --------------------------------------------------------------------------- the CLI


def test_view_saves_a_verified_recording_of_a_session_with_only_recordings(tiny_session, tmp_path):
    out = tmp_path / "tiny.rrd"
    res = run_cli("view", str(tiny_session), "--save", str(out), "--no-vision-steps")
    assert res.returncode == 0, res.stderr
    assert "6 grasps logged" in res.stdout and "no replay results" in res.stdout
    verify(out)
    rows, static = rrd_rows(out)
    assert rows["/grasps/signature"] == encoder_rows(tiny_session)
    for path in (
        "/grasps/camera/frame",
        "/grasps/camera/frame/truth",
        "/grasps/annotations",
        "/session/outcomes/held",
    ):
        assert rows[path] == 6, path
    assert rows["/world/hand"] == rows["/world/hand/fingers"] > 6 * 20  # 10 Hz over ~3.4 s
    assert 6 <= rows["/world/markers"] // 6 <= 10  # 2 Hz
    for path in ("/grasps/camera", "/grasps/camera/calibration", "/world/bin", "/session/summary"):
        assert static[path] == 1, path
    assert not any(p.startswith("/grasps/probability") or "/vision" in p for p in rows)
    views = blueprint_views(out)
    assert views["grasps/plot/signature"] == "2D"  # per-grasp plot: the grasp on screen
    assert views["grasps/camera"] == "2D"
    assert "grasps/probability" not in views


def test_view_limits_to_the_grasps_asked_for(tiny_session, tmp_path):
    out = tmp_path / "two.rrd"
    res = run_cli(
        "view", str(tiny_session), "--grasp", "1", "4", "--save", str(out), "--no-vision-steps"
    )
    assert res.returncode == 0, res.stderr
    rows, _ = rrd_rows(out)
    assert rows["/grasps/camera/frame"] == 2
    assert rows["/grasps/signature"] == encoder_rows(tiny_session, ids={1, 4})


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--grasp", "99"], "no recording of grasp(s) 99"),
        (["--grasp", "x"], "--grasp takes grasp ids"),
        (["--save", "out.txt"], "name it *.rrd"),
        ([], "no display"),
        ([], "serve it to a browser; use --save FILE.rrd or --web"),
    ],
)
def test_view_errors_are_one_line(tiny_session, args, needle):
    env_free = ["env", "-u", "DISPLAY", "-u", "WAYLAND_DISPLAY"]
    cmd = [*env_free, sys.executable, "-m", "grasplog.cli", "view", str(tiny_session), *args]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode != 0
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("grasplog: error:"), res.stderr
    assert needle in lines[0]


def test_parse_grasp_ids():
    assert parse_grasp_ids(()) is None
    assert parse_grasp_ids(("12", "40")) == (12, 40)
    assert parse_grasp_ids(("3-5,1",)) == (1, 3, 4, 5)
    with pytest.raises(GrasplogError):
        parse_grasp_ids(("5-3",))


# --------------------------------------------------------------------------- derived results


def test_replay_and_vision_results_add_their_panels(session_copy, tmp_path, monkeypatch):
    install_vision(monkeypatch, None)
    aborted = write_replay_results(session_copy)
    write_vision_results(session_copy)
    out = tmp_path / "derived.rrd"
    summary = log_to_file(session_copy, out)
    verify(out)
    rows, static = rrd_rows(out)
    assert rows["/grasps/probability/p"] == 6 * (4 + 1)  # n abort points and a line break
    assert rows["/grasps/probability/cutoff"] == 6 * (4 + 2)  # ... and pi_1 from t = 0
    assert rows["/grasps/probability/abort"] == sum(aborted.values())
    assert rows["/session/outcomes/vision_count"] == 6
    assert rows["/grasps/camera/frame/vision"] == 6
    for path in ("/session/tau/tuned", "/session/tau/holdout", "/session/tau/table"):
        assert static[path] == 1
    assert any("vision steps not shown" in n for n in summary.notes)
    views = blueprint_views(out)
    assert views["grasps/plot/probability"] == "2D"
    assert views["session/tau"] == "BarChart"
    assert not any(o.startswith("grasps/camera/vision") for o in views)


POSTGRASP_STATIC = ("prior", "posterior", "posterior/truth", "table")
POSTGRASP_PER_TASK = (
    "phi/lateral_tilt",
    "phi/axial_tilt",
    "phi/axial_lateral",
    "example",
    "example/best",
    "calibration/axes",
    "calibration/belief",
    "calibration/belief/ci",
    "calibration/most_likely",
    "calibration/most_likely/ci",
    "calibration/legend",
)


def test_postgrasp_results_add_static_entities_and_a_tab(
    session_copy, tmp_path, monkeypatch, fitted_postgrasp
):
    install_vision(monkeypatch, None)
    before = tmp_path / "before.rrd"
    summary = log_to_file(session_copy, before, world=False)
    rows, static = rrd_rows(before)
    assert not any(p.startswith("/postgrasp") for p in [*rows, *static])
    assert not any(o.startswith("postgrasp") for o in blueprint_views(before))
    assert any("no post-grasp results" in n for n in summary.notes)

    post = with_postgrasp(session_copy, fitted_postgrasp)
    out = tmp_path / "postgrasp.rrd"
    log_to_file(session_copy, out, world=False)
    verify(out)
    rows, static = rrd_rows(out)
    expected = [f"/postgrasp/{p}" for p in POSTGRASP_STATIC] + [
        f"/postgrasp/{t}/{p}" for t in ("place", "insert") for p in POSTGRASP_PER_TASK
    ]
    for path in expected:
        assert static.get(path) == 1, path
    assert {p for p in static if p.startswith("/postgrasp")} == set(expected)
    assert not any(p.startswith("/postgrasp") for p in rows)  # nothing on a timeline
    views = blueprint_views(out)
    for origin in ("postgrasp/prior", "postgrasp/posterior", "postgrasp/insert/calibration"):
        assert views[origin] == "2D", origin
    assert views["postgrasp/place/phi/axial_tilt"] == "2D"
    assert views["postgrasp/table"] == "TextDocument"
    table = static_text(out, "/postgrasp/table")
    written = json.loads((post / "postgrasp.json").read_text())["tasks"]
    for task in ("place", "insert"):
        for rule in POSTGRASP_RULES:
            r = written[task][rule]  # what the writer wrote, read without the view's reader
            cells = [f"{c['success_rate']:.2f} (n={c['n_accepted']})" for c in r["rejection"]]
            row = f"| {task} | {RULE_LABELS[rule]} | {r['ece']:.3f} | " + " | ".join(cells)
            assert row in table, (row, table)


def test_damaged_postgrasp_results_are_a_note_not_an_error(session_copy, fitted_postgrasp):
    out = with_postgrasp(session_copy, fitted_postgrasp)
    res, note = load_postgrasp(session_copy)
    assert res is not None and note == "", note  # the writer's files read back
    (out / "postgrasp_grids.npz").write_bytes(b"not a zip")
    res, note = load_postgrasp(session_copy)
    assert res is None and "postgrasp_grids.npz is unreadable" in note
    with_postgrasp(session_copy, fitted_postgrasp)
    (out / "postgrasp.json").unlink()
    res, note = load_postgrasp(session_copy)
    assert res is None and "postgrasp.json not found" in note
    assert "grasplog postgrasp run SESSION" in note


def test_abort_points_choose_the_model_set(session_copy, tmp_path, monkeypatch):
    install_vision(monkeypatch, None)
    write_replay_results(session_copy)
    out = tmp_path / "n2.rrd"
    log_to_file(session_copy, out, abort_points=2, world=False)
    rows, _ = rrd_rows(out)
    assert rows["/grasps/probability/p"] == 6 * (2 + 1)
    assert not any(p.startswith("/world/") for p in rows)
    with pytest.raises(DataError, match="it has n = 2, 4"):
        log_to_file(session_copy, tmp_path / "n3.rrd", abort_points=3)


def test_vision_steps_come_from_the_pipeline_on_the_fly(tiny_session, tmp_path, monkeypatch):
    install_vision(monkeypatch, fake_pipeline)
    out = tmp_path / "steps.rrd"
    log_to_file(tiny_session, out, world=False)
    rows, _ = rrd_rows(out)
    for key in VISION_STEPS:
        assert rows[f"/grasps/camera/vision/{key}"] == 6
    assert rows["/grasps/camera/frame/vision"] == 6
    views = blueprint_views(out)
    assert all(views[f"grasps/camera/vision/{k}"] == "2D" for k in VISION_STEPS)


def test_the_real_pipeline_runs_on_every_grasp_of_the_view(tiny_session, tmp_path):
    """The view hands the real pipeline what it needs (the palm pose read with the poses)."""
    out = tmp_path / "real.rrd"
    summary = log_to_file(tiny_session, out, world=True)
    assert not [n for n in summary.notes if "vision pipeline failed" in n or "unusable" in n], (
        summary.notes
    )
    rows, _ = rrd_rows(out)
    assert all(rows[f"/grasps/camera/vision/{key}"] == 6 for key in VISION_STEPS)


def test_a_failing_pipeline_is_noted_and_does_not_stop_the_view(
    tiny_session, tmp_path, monkeypatch
):
    def broken(*args):
        raise RuntimeError("boom")

    install_vision(monkeypatch, broken)
    summary = log_to_file(tiny_session, tmp_path / "broken.rrd", world=False)
    assert len(summary.grasps) == 6
    assert any("failed on 6 grasp(s)" in n and "boom" in n for n in summary.notes)


def test_unknown_grasps_and_non_sessions_are_errors(tiny_session, tmp_path):
    with pytest.raises(SessionError, match="no recording of grasp"):
        select_grasp_files(tiny_session, [0, 1000])
    with pytest.raises(SessionError, match="not a grasplog session"):
        log_to_file(tmp_path, tmp_path / "x.rrd")


# --------------------------------------------------------------------------- geometry


def test_projection_puts_the_optical_axis_on_the_principal_point():
    k = np.array([[250.0, 0, 160], [0, 250.0, 120], [0, 0, 1]])
    camera = np.array([0.1, 0.2, 0.3, 1.0, 0, 0, 0])  # looking along world +z
    px = project(np.array([[0.1, 0.2, 1.3], [0.2, 0.2, 1.3]]), k, camera)
    np.testing.assert_allclose(px, [[160, 120], [185, 120]])


def yellow_fraction(frame: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Share of points along the segment a-b (caps left out) that are highlighter yellow."""
    pts = np.linspace(a, b, 30)[3:-3].round().astype(int)
    inside = (pts >= 0).all(axis=1) & (pts < [frame.shape[1], frame.shape[0]]).all(axis=1)
    rgb = frame[pts[inside, 1], pts[inside, 0]].astype(int)
    yellow = (rgb[:, 0] > 150) & (rgb[:, 1] > 150) & (rgb[:, 2] < 120)
    return yellow.sum() / len(pts)  # points outside the frame count as not yellow


def test_truth_overlay_lands_on_the_held_marker(tiny_session):
    """Along the projected ground-truth marker axis the frame is highlighter yellow.

    Fingers in front of the marker hide part of it, so the test asks for more yellow on
    the projected axis than on the same segment moved 40 px in any direction.
    """
    import cv2

    held = [r for r in map(read_grasp, grasp_files(tiny_session)) if len(r.held) == 1]
    assert held, "the tiny session (TINY_SEED) holds a grasp of exactly one marker"
    best = 0.0
    for r in held:
        frame = cv2.imdecode(np.frombuffer(r.image_jpeg, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
        h = r.held[0]
        axis = quat_to_matrix(h.quaternion)[:, 2][None]
        seg = marker_segments_palm(h.position[None], axis, marker_shape())[0]
        ends = project(palm_to_world(seg, r.palm_pose), r.camera_k, r.camera_pose)
        on = yellow_fraction(frame, *ends)
        moved = [
            yellow_fraction(frame, *(ends + d)) for d in ([40, 0], [-40, 0], [0, 40], [0, -40])
        ]
        assert on > max(moved), (r.grasp_id, on, moved)
        best = max(best, on)
    assert best > 0.2  # fingers hide part of the marker; the relative test above is the key


# --------------------------------------------------------------------------- one grasp at a time


def index_rows(path: Path, entity: str) -> list[dict]:
    """Rows of one entity's temporal chunks: index values (``grasp``, ``session_time``,
    ``grasp_time`` where present) and the component columns, as Python values."""
    out = []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        cols = {}
        for name in batch.schema.names:
            if name in ("log_time", "rerun.controls.RowId"):
                continue
            col = batch.column(name)
            if pa.types.is_duration(col.type):
                col = col.cast(pa.int64())  # nanoseconds
            cols[name] = col.to_pylist()
        for i in range(batch.num_rows):
            out.append({k.split(":")[-1]: v[i] for k, v in cols.items()})
    return out


def _time(value: int) -> float:
    """A duration index read back (integer nanoseconds) in seconds."""
    return value * 1e-9


def test_frame_and_plots_at_the_same_index_belong_to_the_same_grasp(
    session_copy, tmp_path, monkeypatch
):
    """Every panel is a latest-at query at the grasp's index: frame, signature and p(t)
    logged at the same (grasp, session_time) are those of one grasp, and no per-grasp row
    sits on grasp_time, where several grasps would share a time."""
    from grasplog.analytics.view import grasp_plots as gp

    install_vision(monkeypatch, None)
    write_replay_results(session_copy, ns=(4,))
    out = tmp_path / "same.rrd"
    log_to_file(session_copy, out, world=False)
    records = {r.grasp_id: r for r in (read_grasp(p) for p in grasp_files(session_copy))}
    first = records[min(records)]
    frame = gp.signature_frame(first.grasp_duration, first.encoder_position)
    frames = {
        (r["grasp"], _time(r["session_time"])): r for r in index_rows(out, "/grasps/camera/frame")
    }
    sigs = {
        (r["grasp"], _time(r["session_time"])): r for r in index_rows(out, "/grasps/plot/signature")
    }
    probs = {
        (r["grasp"], _time(r["session_time"])): r
        for r in index_rows(out, "/grasps/plot/probability/p_points")
    }
    assert set(frames) == set(sigs) == set(probs) and len(frames) == len(records)
    p_file = pl.read_parquet(session_copy / "derived/replay/probabilities.parquet")
    for (gid, _), row in frames.items():
        rec = records[gid]
        assert bytes(row["blob"][0]) == rec.image_jpeg
        strips = sigs[(gid, _)]["strips"]
        for c, strip in enumerate(strips):
            xy = np.asarray(strip, dtype=float)
            t = xy[:, 0] / gp.PX_PER_S
            value = frame.lo + (1 - xy[:, 1] / gp.HEIGHT) * (frame.hi - frame.lo)
            recorded = np.interp(t, rec.encoder_t, rec.encoder_position[:, c])
            np.testing.assert_allclose(value, recorded, atol=1e-4)
        p = 1 - np.asarray(probs[(gid, _)]["positions"], dtype=float)[:, 1] / gp.HEIGHT
        expected = p_file.filter(pl.col("grasp_id") == gid).sort("abort_point")["p"].to_numpy()
        np.testing.assert_allclose(p, expected, atol=1e-5)
    for entity in ("/grasps/camera/frame", "/grasps/plot/signature", "/grasps/annotations"):
        assert all("grasp_time" not in r for r in index_rows(out, entity)), entity


def test_one_grasp_is_shown_on_its_own_grasp_time(tiny_session, tmp_path):
    out = tmp_path / "g2.rrd"
    res = run_cli(
        "view", str(tiny_session), "--grasp", "2", "--save", str(out), "--no-vision-steps"
    )
    assert res.returncode == 0, res.stderr
    verify(out)
    rec = read_grasp(grasp_path_of(tiny_session, 2))
    (frame,) = index_rows(out, "/grasps/camera/frame")
    assert frame["grasp"] == 2 and _time(frame["grasp_time"]) == pytest.approx(rec.image_time)
    times = [_time(r["grasp_time"]) for r in index_rows(out, "/grasps/signature")]
    assert min(times) > 0 and max(times) <= rec.encoder_t[-1] + 0.06
    assert {r["grasp"] for r in index_rows(out, "/grasps/signature")} == {2}
    assert blueprint_views(out)["grasps/signature"] == "TimeSeries"


def grasp_path_of(session: Path, gid: int) -> Path:
    (path,) = [p for p in grasp_files(session) if read_grasp(p, images=False).grasp_id == gid]
    return path


def test_view_of_one_grasp_of_a_thousand_reads_only_its_file(tiny_session, tmp_path, monkeypatch):
    """--grasp 5 on a 1000-grasp session opens grasp 5's file and no other grasp file."""
    import builtins
    import io

    from grasplog.analytics.view.run import ViewConfig, run_view

    session = tmp_path / "big"
    shutil.copytree(tiny_session, session)
    for gid in range(6, 1000):  # files that are never to be read: not even MCAP
        (session / "grasps" / f"grasp_{gid:06d}.mcap").write_bytes(b"not read")
    opened = []
    real_open = builtins.open

    def spy(file, *args, **kwargs):
        if str(file).endswith(".mcap"):
            opened.append(Path(file).name)
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", spy)
    monkeypatch.setattr(io, "open", spy)
    install_vision(monkeypatch, None)
    run_view(ViewConfig(session=session, save=tmp_path / "g5.rrd", grasps=(5,)))
    assert set(opened) == {"grasp_000005.mcap"}
    monkeypatch.undo()
    assert {r["grasp"] for r in index_rows(tmp_path / "g5.rrd", "/grasps/camera/frame")} == {5}


def test_parts_split_a_session_into_recordings(tiny_session, tmp_path):
    out = tmp_path / "parts"
    res = run_cli("view", str(tiny_session), "--parts", str(out), "--part-size", "4", "--no-3d")
    assert res.returncode == 0, res.stderr
    files = sorted(p.name for p in out.iterdir())
    assert files == ["grasps_000000-000003.rrd", "grasps_000004-000005.rrd"]
    for name, ids in zip(files, ({0, 1, 2, 3}, {4, 5}), strict=True):
        verify(out / name)
        assert {r["grasp"] for r in index_rows(out / name, "/grasps/camera/frame")} == ids
    res = run_cli(
        "view", str(tiny_session), "--grasp", "1", "--parts", str(out), "--part-size", "1"
    )
    assert res.returncode == 0, res.stderr
    (frame,) = index_rows(out / "grasp_000001.rrd", "/grasps/camera/frame")
    assert "grasp_time" in frame  # one grasp per file: its own clock
    res = run_cli("view", str(tiny_session), "--parts", str(out), "--save", "x.rrd")
    assert (
        res.returncode != 0
        and "--parts" in res.stderr
        and len(res.stderr.strip().splitlines()) == 1
    )


def test_an_infinite_tau_is_a_red_bar_and_infinity_in_the_table(
    session_copy, tmp_path, monkeypatch
):
    install_vision(monkeypatch, None)
    write_replay_results(session_copy)
    path = session_copy / "derived" / "replay" / "table.json"
    table = json.loads(path.read_text())
    table["rows"][-1]["tau_holdout"] = None  # how table.json stores an infinite tau
    path.write_text(json.dumps(table))
    out = tmp_path / "inf.rrd"
    log_to_file(session_copy, out, world=False)
    _, static = rrd_rows(out)
    assert static["/session/tau/holdout_infinite"] == 1
    assert "/session/tau/tuned_infinite" not in static
    text = static_text(out, "/session/tau/table")
    assert "| ∞ |" in text and "red bar" in text
