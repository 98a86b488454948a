"""Log a recorded session, and what was derived from it, to Rerun.

The visualisation layer: it *reads* grasp recordings and the derived results under
``<session>/derived/`` (gathered by :mod:`analytics.view.sources`); nothing in the
recorder depends on it.  :func:`log_session` logs into the current (or a given)
recording stream, one ``_log_<stream>()`` function per data source, and sends the
default blueprint of :func:`build_blueprint`, so the first view is already laid out.

Timelines
---------
``grasp``         sequence: the grasp id.  Every per-grasp row carries it; step it to
                  flip through grasps.  The default timeline with several grasps; the
                  viewer opens on the first grasp (a time selection on it, looped).
``session_time``  duration: the grasps laid end to end, grasp ``g`` occupying the slot
                  ``[g * slot, (g + 1) * slot)`` (``slot`` = recorded grasp length
                  rounded up, ~4 s); play it to watch grasp after grasp (the 3D hand
                  moves along its recorded path).
``grasp_time``    duration: seconds within the grasp (0 = start of the descent).  On the
                  time series and the 3D world; with one grasp in view (``--grasp ID``,
                  or ``--parts DIR --part-size 1``) it is that grasp's own clock, on every
                  row, and the default timeline.

Every panel shows the same grasp at any time: the per-grasp rows (frame, overlays,
vision steps, annotations, outcomes and the per-grasp plots of
:mod:`analytics.view.grasp_plots`: signature and p(t) drawn against time within the
grasp) are logged at one index per grasp, ``grasp = g`` and the start of its slot on
``session_time`` (with one grasp also its ``image_time`` on ``grasp_time``), and read
latest-at.  The time series (``grasps/signature``, ``grasps/probability``) are logged at
their sample times, with one NaN row after each grasp so lines break between grasps;
with one grasp they are the plots of the default layout.  The five encoder channels
share one entity (five series of one row each time step): one row id and one set of
timestamps for all of them, a third of the bytes of five entities.

Entity paths
------------
=================================== ========================================= ========
path                                content                                   rows
=================================== ========================================= ========
``grasps/signature``                Scalars, raw encoder positions (rad) over S+1 per
                                    the whole grasp: 5 series ``motor``,      grasp
                                    ``finger_0``..``3`` (S samples, 100 Hz)
``grasps/probability/p``            Scalars, p_i = P(success) of M_i at the   n+1 per
                                    abort points (replay results)             grasp
``grasps/probability/cutoff``       Scalars, cut-off pi_i (step line from     n+2 per
                                    t = 0)                                    grasp
``grasps/probability/abort``        Scalars, p at the abort point where rule  1 per
                                    (1) aborted the grasp (red cross)         aborted
``grasps/plot/signature``           LineStrips2D, the grasp's signature vs    1 per
                                    time in the grasp; ``/axes`` ``/grid``    grasp
                                    ``/labels`` ``/legend`` static
``grasps/plot/probability/<part>``  p(t) (``p``, ``p_points``), cut-off       1 per
                                    (``cutoff``), ``abort``; static axes and  grasp
                                    ``abort_points`` t_i
``grasps/camera``                   Transform3D (camera in world) + Pinhole   static
``grasps/camera/calibration``       EncodedImage, empty-hand calibration      static
``grasps/camera/frame``             EncodedImage, palm-camera JPEG as         1 per
                                    recorded (no re-encoding)                 grasp
``grasps/camera/frame/truth``       LineStrips2D, held markers (ground truth) 1 per
                                    projected into the frame                  grasp
``grasps/camera/frame/vision``      LineStrips2D, markers found by vision     1 per
                                                                              grasp
``grasps/camera/vision/<step>``     EncodedImage (JPEG), vision step images:  1 per
                                    ``background``, ``colour``, ``edges``,    grasp
                                    ``markers`` (Fig. 8), computed on the fly
``grasps/annotations``              TextDocument (markdown): outcome, counts, 1 per
                                    poses, abort decision                     grasp
``world/bin``                       Boxes3D, the bin                          static
``world/hand``                      Transform3D, wrist pose, 10 Hz; palm and  ~34 per
                                    wrist geometry (static)                   grasp
``world/hand/fingers``              Capsules3D, the four fingers at their     ~34 per
                                    encoder angles, 10 Hz (hand frame)        grasp
``world/markers``                   Capsules3D, every marker in the bin, 2 Hz ~8 per
                                                                              grasp
``session/outcomes/<series>``       Scalars per grasp: ``held`` (truth),      1 per
                                    ``vision_count`` (vision results)         grasp
``session/outcome_histogram``       BarChart, grasps by markers held          static
``session/tau/<set>``               BarChart, tau vs n at log2 n: ``tuned``,  static
                                    ``holdout``; ``<set>_infinite``: tau = ∞
``session/tau/table``               TextDocument, the tau-vs-n table          static
``session/summary``                 TextDocument: session, results, notes     static
``postgrasp/prior``                 Image, prior P(x) of the post-grasp       static
                                    paper summed over θ on (x_palm, y_palm)
``postgrasp/posterior``             Image, the example grasp's P(x|z) over    static
                                    (x, y); ``/truth``: its true state
``postgrasp/<task>/phi/<pair>``     Image, slices of φ(e) through e = 0:      static
                                    ``lateral_tilt``, ``axial_tilt``,
                                    ``axial_lateral`` (Fig. 3 centre)
``postgrasp/<task>/example``        Image, the example's P(a_p|z), max over   static
                                    θ; ``/best``: chosen p (Fig. 3 right)
``postgrasp/<task>/calibration``    Points2D per rule (``belief``,            static
                                    ``most_likely``) with Wilson CI strips,
                                    frame, diagonal, ``/legend`` (Fig. 4 centre)
``postgrasp/table``                 TextDocument, ECE and success under       static
                                    rejection per task and rule
=================================== ========================================= ========

The ``postgrasp/`` entities appear when ``grasplog postgrasp run`` has written
``derived/postgrasp/postgrasp_grids.npz`` and ``postgrasp.json``.  Images are viridis
(prior and posterior scaled to their maximum, φ and P(a_p|z) on 0..1), the first axis
to the right and the second up; the calibration plot is in percent, observed up.

Size: frames are logged as the recorded JPEG bytes; vision steps are JPEG-compressed
(and downscaled above ``STEP_MAX_WIDTH``); images go out in chunks of ``BATCH``
grasps, so a viewer decodes only the frames it shows; static data (camera, calibration,
geometry, styles) is logged once; the 3D world is decimated (hand 10 Hz, markers 2 Hz).
About 66 kB per grasp with vision steps, 46 kB without (``bench/bench_view.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.components import AbsoluteTimeRange

from analytics.postgrasp.files import (
    PHI_SLICES,
    POSTGRASP_RULES,
    PostgraspResults,
    calibration_points,
    rejection_points,
)
from analytics.view import grasp_plots as gp
from analytics.view.sources import (
    SLOT_MARGIN,
    STEP_KEYS,
    GraspView,
    HandShape,
    ViewPlan,
    VisionRun,
    VisionRunner,
    colormap,
    decode_rgb,
    finger_angles,
    finger_capsules,
    grid_image,
    grid_pixel,
    hand_shape,
    marker_shape,
    plan_view,
    read_views,
    truth_segments,
    vision_poses,
    vision_segments,
    xyzw,
)
from recorder.scene import BIN_FLOOR_TOP, BIN_HALF_INNER, BIN_WALL_TOP
from schemas.ground.errors import SessionError
from schemas.ground.geometry import quat_to_matrix
from schemas.recording.layout import grasp_files
from schemas.recording.reader import GraspRecord

APP_ID = "grasplog"

GRASP = "grasp"  # sequence timeline: grasp id
GRASP_TIME = "grasp_time"  # duration timeline: seconds within the grasp
SESSION_TIME = "session_time"  # duration timeline: grasps laid end to end

WORLD_EYE = (0.19, -0.7, 0.6)  # metres: 3D eye in front of the bin and the camera
WORLD_TARGET = (0.19, 0.0, 0.15)  # metres: between the bin and the presenting pose

CHANNEL_COLOURS = {
    "motor": (148, 103, 189),  # purple: readable on the viewer's dark and light themes
    "finger_0": (31, 119, 180),
    "finger_1": (255, 127, 14),
    "finger_2": (44, 160, 44),
    "finger_3": (214, 39, 40),
}
P_COLOUR = (66, 135, 245)
CUTOFF_COLOUR = (250, 160, 30)
ABORT_COLOUR = (235, 40, 40)
TRUTH_COLOUR = (40, 220, 90)
VISION_COLOUR = (240, 60, 220)
MARKER_COLOUR = (242, 224, 20)
HAND_COLOUR = (150, 152, 160)
RULE_COLOURS = {"belief": P_COLOUR, "most_likely": CUTOFF_COLOUR}
RULE_NAMES = {"belief": "belief (Eq. 3)", "most_likely": "most-likely pose"}
AXES_COLOUR = (150, 150, 150)
CALIBRATION_SCALE = 100.0  # calibration plot units: percent


@dataclass
class ViewSummary:
    """What :func:`log_session` logged."""

    grasps: list[int]  # grasp ids logged
    skipped: list[tuple[int, str]]  # grasp ids left out, with the reason
    notes: list[str]  # derived results or panels missing, and why
    slot: float  # seconds per grasp on session_time


# --------------------------------------------------------------------------- blueprint


def _whole_session() -> rrb.TimeAxis:
    """A time axis showing the whole timeline, whatever the cursor does."""
    everything = rrb.TimeRange(
        start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    )
    return rrb.TimeAxis(link="Independent", view_range=everything)


def _grasp_plots(plan: ViewPlan) -> rrb.Container:
    """Signature and p(t) of the grasp on screen.

    Several grasps: the per-grasp 2D plots of :mod:`analytics.view.grasp_plots`, one row
    per grasp like the frame, so every panel shows the same grasp at any time.  One grasp:
    time-series plots on its own clock ``grasp_time`` (hover, zoom), the whole grasp shown.
    """
    n = plan.abort_points
    if plan.single:
        everything = rrb.TimeAxis(
            view_range=rrb.TimeRange(
                start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
            )
        )
        views = [
            rrb.TimeSeriesView(
                origin="grasps/signature",
                name="Grasp signature: encoder angle (rad) vs t within the grasp (s)",
                plot_legend=rrb.PlotLegend(corner="LeftTop"),
                axis_x=everything,
            )
        ]
        if plan.has_probability:
            views.append(
                rrb.TimeSeriesView(
                    origin="grasps/probability",
                    name=f"p(t) = P(success) at the n = {n} abort points, cut-off π(t), abort",
                    axis_y=rrb.ScalarAxis(range=(0.0, 1.0)),
                    plot_legend=rrb.PlotLegend(corner="LeftTop"),
                    axis_x=everything,
                )
            )
        return rrb.Vertical(*views, name="Grasp plots")

    def bounds(with_legend: bool) -> rrb.VisualBounds2D:
        right = gp.PX_PER_S * _plot_seconds(plan) + (150 if with_legend else 20)
        return rrb.VisualBounds2D(x_range=(-45.0, right), y_range=(-30.0, gp.HEIGHT + 40.0))

    views = [
        rrb.Spatial2DView(
            origin=gp.SIGNATURE,
            name="Grasp signature: encoder angle (rad) vs t within the grasp (s)",
            visual_bounds=bounds(True),
        )
    ]
    if plan.has_probability:
        views.append(
            rrb.Spatial2DView(
                origin=gp.PROBABILITY,
                name=f"p(t) = P(success) at the n = {n} abort points t_i, cut-off π(t), abort",
                visual_bounds=bounds(True),
            )
        )
    return rrb.Vertical(*views, name="Grasp plots")


def _plot_seconds(plan: ViewPlan) -> float:
    """Seconds on the x axis of the per-grasp plots: the recorded grasp length."""
    scene = plan.session.get("scene", {})
    phases = ("t_descend", "t_close", "t_lift", "t_present", "t_still")
    return sum(float(scene.get(k, 0.0)) for k in phases) or 3.4


def _world_view() -> rrb.View:
    return rrb.Spatial3DView(
        origin="/",
        contents=["+ world/**", "+ grasps/camera", "+ grasps/camera/frame"],
        name="World: hand, markers, palm camera",
        eye_controls=rrb.EyeControls3D(
            position=WORLD_EYE, look_target=WORLD_TARGET, eye_up=(0, 0, 1)
        ),
    )


def _image_views(plan: ViewPlan) -> rrb.Container:
    """The palm-camera frame, the vision steps (Fig. 8) and the 3D world, in a grid."""
    views: list[rrb.View] = [
        rrb.Spatial2DView(
            origin="grasps/camera",
            contents=["+ $origin/frame/**"],
            name="Palm camera (truth green, vision magenta)",
        )
    ]
    if plan.pipeline is not None:
        views += [
            rrb.Spatial2DView(origin=f"grasps/camera/vision/{key}", name=f"Vision: {key}")
            for key in STEP_KEYS
        ]
    if plan.world:
        views.append(_world_view())
    return rrb.Grid(*views, grid_columns=3 if len(views) > 4 else 2, name="Camera")


def _overview_tabs(plan: ViewPlan) -> rrb.Container:
    session = rrb.Horizontal(
        rrb.TimeSeriesView(
            origin="session/outcomes",
            name="Outcome per grasp",
            plot_legend=rrb.PlotLegend(corner="LeftTop"),
            axis_x=_whole_session(),
        ),
        rrb.BarChartView(
            origin="session/outcome_histogram",
            name="Grasps by markers held",
            plot_legend=rrb.PlotLegend(visible=False),
        ),
        rrb.TextDocumentView(origin="session/summary", name="Session"),
        column_shares=[3, 2, 3],
        name="Session overview",
    )
    tabs: list[rrb.Container | rrb.View] = [session]
    tabs.append(rrb.Spatial2DView(origin="grasps/camera/calibration", name="Calibration image"))
    return rrb.Tabs(*tabs, active_tab=0)


def _tau_tab(plan: ViewPlan) -> rrb.Container:
    """Table I: tau vs n as bars at log2 n, with the table (and what ∞ means) beside it."""
    ns = ", ".join(str(r["n"]) for r in plan.tau_table["rows"])
    return rrb.Horizontal(
        rrb.BarChartView(
            origin="session/tau",
            name=f"τ/T (y) vs n (x at log2 n: n = {ns}); blue tuned, orange held-out, red τ = ∞",
            plot_legend=rrb.PlotLegend(corner="RightTop", visible=True),
        ),
        rrb.TextDocumentView(origin="session/tau/table", name="Table I: τ/T per n"),
        column_shares=[3, 2],
        name="Table I: τ vs n",
    )


def _postgrasp_tabs(res: PostgraspResults) -> list[rrb.Container]:
    """Top-level tabs: prior and example posterior (Fig. 2) with the results table, then
    one per task: calibration, the example's P(a_p|z) and the phi slices (Figs. 3-4)."""
    margin = 0.08 * CALIBRATION_SCALE
    bounds = (-margin, CALIBRATION_SCALE + margin)
    example = res.example_name
    per_task = [
        rrb.Grid(
            rrb.Spatial2DView(
                origin=f"postgrasp/{t}/calibration",
                name=f"{t}: observed vs predicted success % (belief blue, most-likely orange)",
                visual_bounds=rrb.VisualBounds2D(x_range=bounds, y_range=bounds),
            ),
            rrb.Spatial2DView(
                origin=f"postgrasp/{t}/example",
                name=f"{t}: P(a_p|z) of {example}, x_palm →, y_palm ↑",
            ),
            *(
                rrb.Spatial2DView(
                    origin=f"postgrasp/{t}/phi/{pair}", name=f"{t}: φ(e), {a} error →, {b} error ↑"
                )
                for pair, (a, b) in _phi_entities()
            ),
            grid_columns=3,
            name=f"Post-grasp: {t}",
        )
        for t in res.tasks
    ]
    overview = rrb.Horizontal(
        rrb.Spatial2DView(origin="postgrasp/prior", name="Prior P(x), x_palm →, y_palm ↑"),
        rrb.Spatial2DView(origin="postgrasp/posterior", name=f"P(x|z) of {example}"),
        rrb.TextDocumentView(origin="postgrasp/table", name="Post-grasp results"),
        column_shares=[2, 2, 3],
        name="Post-grasp",
    )
    return [overview, *per_task]


def _time_panel(plan: ViewPlan, timeline: str) -> rrb.TimePanel:
    """The time panel on ``timeline``, with the first grasp selected (played in a loop)."""
    first = plan.files[0][0] if plan.files else 0
    if timeline == GRASP:
        span = AbsoluteTimeRange(min=first, max=first)
    else:
        start = 0.0 if timeline == GRASP_TIME else first * plan.slot
        span = AbsoluteTimeRange(
            min=int(round(1e9 * start)), max=int(round(1e9 * (start + plan.slot)))
        )
    return rrb.TimePanel(
        timeline=timeline, state="collapsed", time_selection=span, loop_mode="Selection"
    )


def build_blueprint(plan: ViewPlan, timeline: str | None = None) -> rrb.Blueprint:
    """The default layout: grasp plots and images on top, annotations and overview below.

    Panels appear only for what the session has: the p(t) plot with replay results, the
    vision steps when the pipeline is importable, the tau plot with the replay table, the
    post-grasp tab with ``derived/postgrasp/`` results.  The default timeline is
    ``grasp_time`` for one grasp, else ``grasp`` (step it to flip through grasps).
    """
    timeline = timeline or (GRASP_TIME if plan.single else GRASP)
    grasp_row = rrb.Horizontal(_grasp_plots(plan), _image_views(plan), column_shares=[1, 1])
    bottom = rrb.Horizontal(
        rrb.TextDocumentView(origin="grasps/annotations", name="Grasp"),
        _overview_tabs(plan),
        column_shares=[1, 2],
    )
    tabs: list[rrb.Container] = [rrb.Vertical(grasp_row, bottom, row_shares=[5, 2], name="Grasps")]
    if plan.tau_table is not None:
        tabs.append(_tau_tab(plan))
    if plan.postgrasp is not None:
        tabs += _postgrasp_tabs(plan.postgrasp)
    return rrb.Blueprint(
        rrb.Tabs(*tabs, active_tab=0) if len(tabs) > 1 else tabs[0],
        _time_panel(plan, timeline),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
    )


# --------------------------------------------------------------------------- logging


def _indexes(
    grasp_ids: np.ndarray, grasp_t: np.ndarray | None, session_t: np.ndarray
) -> list[rr.TimeColumn]:
    cols = [
        rr.TimeColumn(GRASP, sequence=np.asarray(grasp_ids, dtype=np.int64)),
        rr.TimeColumn(SESSION_TIME, duration=np.asarray(session_t, dtype=float)),
    ]
    if grasp_t is not None:
        cols.append(rr.TimeColumn(GRASP_TIME, duration=np.asarray(grasp_t, dtype=float)))
    return cols


def _at_event(view: GraspView, rec: rr.RecordingStream | None, single: bool = False) -> None:
    """Set the current time to the grasp's per-grasp event (for single ``rr.log`` rows).

    On ``session_time`` that is the start of the grasp's slot, so that the frame, the
    per-grasp plots and the annotations change together with the 3D hand at the slot
    boundary; on ``grasp_time`` (one grasp viewed) it is the moment the frame was taken.
    """
    rr.set_time(GRASP, sequence=view.grasp_id, recording=rec)
    rr.set_time(SESSION_TIME, duration=view.start, recording=rec)
    if single:
        rr.set_time(GRASP_TIME, duration=view.event_time, recording=rec)
    else:
        rr.disable_timeline(GRASP_TIME, recording=rec)


def _event_indexes(views: list[GraspView], single: bool) -> list[rr.TimeColumn]:
    """Indexes of per-grasp rows sent as columns, the same times as :func:`_at_event`."""
    return _indexes(
        np.array([v.grasp_id for v in views]),
        np.array([v.event_time for v in views]) if single else None,
        np.array([v.start for v in views]),
    )


def _series(
    entity: str,
    per_grasp: list[tuple[GraspView, np.ndarray, np.ndarray]],
    rec: rr.RecordingStream | None,
) -> None:
    """Send scalar series for many grasps: (grasp, times (N,), values (N,) or (N, C)).

    One NaN row after each grasp breaks the lines between grasps.  C values per row make
    C series of one entity: one row id and one set of timestamps for all of them.
    """
    gids, gts, sts, vals = [], [], [], []
    for view, t, v in per_grasp:
        if len(t) == 0:
            continue
        # break the line after the grasp, at the same time for every series of a grasp
        t_end = max(float(t[-1]), view.event_time) + min(0.05, SLOT_MARGIN / 2)
        t_all = np.append(t, t_end)
        v = np.asarray(v, dtype=float).reshape(len(t), -1)
        gids.append(np.full(len(t_all), view.grasp_id))
        gts.append(t_all)
        sts.append(view.start + t_all)
        vals.append(np.vstack([v, np.full((1, v.shape[1]), np.nan)]))
    if not vals:
        return
    values = np.concatenate(vals)
    columns = rr.Scalars.columns(scalars=values.ravel())
    if values.shape[1] > 1:
        columns = columns.partition(np.full(len(values), values.shape[1]))
    rr.send_columns(
        entity,
        indexes=_indexes(np.concatenate(gids), np.concatenate(gts), np.concatenate(sts)),
        columns=columns,
        recording=rec,
    )


def _log_series_styles(plan: ViewPlan, channels: list[str], rec) -> None:
    """Names, colours and line styles of every plotted series (static, once)."""
    rr.log(
        "grasps/signature",
        rr.SeriesLines(
            colors=[CHANNEL_COLOURS.get(c, (200, 200, 200)) for c in channels],
            names=[c.replace("_", " ") for c in channels],
            widths=[1.5] * len(channels),
        ),
        static=True,
        recording=rec,
    )
    if plan.has_probability:
        rr.log(
            "grasps/probability/p",
            rr.SeriesLines(colors=P_COLOUR, names="p(t) = P(success)", widths=2.0),
            rr.SeriesPoints(colors=P_COLOUR, names="p(t) = P(success)", marker_sizes=3.0),
            static=True,
            recording=rec,
        )
        rr.log(
            "grasps/probability/cutoff",
            rr.SeriesLines(
                colors=CUTOFF_COLOUR,
                names="π(t) cut-off",
                widths=2.0,
                interpolation_mode="StepBefore",
            ),
            static=True,
            recording=rec,
        )
        rr.log(
            "grasps/probability/abort",
            rr.SeriesPoints(
                colors=ABORT_COLOUR, names="abort (rule 1)", markers="Cross", marker_sizes=9.0
            ),
            static=True,
            recording=rec,
        )
    outcome_styles = {
        "held": rr.SeriesPoints(colors=TRUTH_COLOUR, names="markers held (truth)", marker_sizes=3),
        "vision_count": rr.SeriesPoints(
            colors=VISION_COLOUR, names="vision count", markers="Cross", marker_sizes=3
        ),
    }
    for name, style in outcome_styles.items():
        rr.log(f"session/outcomes/{name}", style, static=True, recording=rec)


def _log_signature(views: list[GraspView], rec) -> None:
    """Motor and finger encoders over the whole grasp, one series per channel (Fig. 3)."""
    _series(
        "grasps/signature",
        [(v, v.record.encoder_t, v.record.encoder_position) for v in views],
        rec,
    )


def _cutoff_steps(rows: pl.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """pi(t) as a step line: pi_i holds on (t_{i-1}, t_i], so it starts at t = 0 with pi_1."""
    t, cutoff = rows["t"].to_numpy(), rows["cutoff"].to_numpy()
    return np.append(0.0, t), np.append(cutoff[:1], cutoff)


def _live_rows(view: GraspView) -> pl.DataFrame:
    """The decisions a live attempt (``grasplog run``) recorded, as probability rows."""
    d = view.record.decisions
    return pl.DataFrame(
        {
            "t": [x[0] for x in d],
            "p": [x[3] for x in d],
            "cutoff": [x[4] for x in d],
            "aborted": [bool(x[5]) and view.record.aborted_at is not None for x in d],
        }
    )


def _log_probability(views: list[GraspView], plan: ViewPlan, rec) -> dict[int, pl.DataFrame]:
    """p(t) at the abort points, the cut-off pi(t), and the abort decision (Fig. 4).

    A live attempt shows the p_i it saw and where it was aborted (its own decisions);
    a recorded grasp shows replay's offline p_i.  Returns the rows per grasp id."""
    live = {v.grasp_id: _live_rows(v) for v in views if v.record.decisions}
    if plan.probabilities is None and not live:
        return {}
    by_id = {}
    if plan.probabilities is not None:
        ids = [v.grasp_id for v in views]
        rows = plan.probabilities.filter(pl.col("grasp_id").is_in(ids))
        parts = rows.partition_by("grasp_id", as_dict=True, maintain_order=True)
        by_id = {int(k[0]): df for k, df in parts.items()}
    by_id.update(live)
    have = [(v, by_id[v.grasp_id]) for v in views if v.grasp_id in by_id]
    _series(
        "grasps/probability/p", [(v, d["t"].to_numpy(), d["p"].to_numpy()) for v, d in have], rec
    )
    _series(
        "grasps/probability/cutoff",
        [(v, *_cutoff_steps(d)) for v, d in have],
        rec,
    )
    aborts = [(v, d.filter(pl.col("aborted")).head(1)) for v, d in have]
    aborts = [(v, a) for v, a in aborts if a.height]
    if aborts:
        t = np.array([a["t"][0] for _, a in aborts], dtype=float)
        rr.send_columns(
            "grasps/probability/abort",
            indexes=_indexes(
                np.array([v.grasp_id for v, _ in aborts]),
                t,
                np.array([v.start for v, _ in aborts]) + t,
            ),
            columns=rr.Scalars.columns(scalars=np.array([a["p"][0] for _, a in aborts])),
            recording=rec,
        )
    return by_id


def _log_frames(views: list[GraspView], rec, single: bool = False) -> None:
    """The palm-camera frames, as the JPEG bytes that were recorded (one chunk per batch)."""
    have = [v for v in views if v.record.image_jpeg]
    for v in views:
        if not v.record.image_jpeg:  # do not leave the previous grasp's frame on screen
            _at_event(v, rec, single)
            rr.log("grasps/camera/frame", rr.Clear(recursive=False), recording=rec)
    if not have:
        return
    rr.send_columns(
        "grasps/camera/frame",
        indexes=_event_indexes(have, single),
        columns=rr.EncodedImage.columns(
            blob=[v.record.image_jpeg for v in have], media_type=["image/jpeg"] * len(have)
        ),
        recording=rec,
    )


def _log_camera(first: GraspRecord, rec) -> None:
    """The palm camera (pose in world, intrinsics) and its calibration image, static."""
    if first.camera_pose is None or first.camera_k is None:
        return
    pose = first.camera_pose
    width = 2.0 * float(first.camera_k[0, 2])
    height = 2.0 * float(first.camera_k[1, 2])
    img = decode_rgb(first.image_jpeg) if first.image_jpeg else None
    if img is not None:
        height, width = img.shape[:2]
    rr.log(
        "grasps/camera",
        rr.Transform3D(translation=pose[:3], quaternion=xyzw(pose[3:])),
        rr.Pinhole(image_from_camera=first.camera_k, resolution=[width, height]),
        static=True,
        recording=rec,
    )
    # what the overlay colours mean, in the frame's top left corner
    rr.log(
        "grasps/camera/frame/legend",
        rr.Points2D(
            [[70, 14], [70, 32]],  # labels are centred on their points
            colors=[TRUTH_COLOUR, VISION_COLOUR],
            radii=5.0,
            labels=["truth (simulator)", "vision (Sec. VI-B)"],
            show_labels=True,
            draw_order=30.0,
        ),
        static=True,
        recording=rec,
    )
    if first.calibration_jpeg:
        rr.log(
            "grasps/camera/calibration",
            rr.EncodedImage(contents=first.calibration_jpeg, media_type="image/jpeg"),
            static=True,
            recording=rec,
        )


def _strips_2d(segments_px: list[np.ndarray]) -> list[np.ndarray]:
    return [np.asarray(s, dtype=np.float32).reshape(-1, 2) for s in segments_px]


def _log_overlays(view: GraspView, truth: list, vision: list | None, rec) -> None:
    """Marker overlays on the frame; an empty row clears the previous grasp's."""
    rr.log(
        "grasps/camera/frame/truth",
        rr.LineStrips2D(
            _strips_2d(truth),
            colors=TRUTH_COLOUR,
            radii=2.0,
            labels=[f"truth {i + 1}" for i in range(len(truth))],
            draw_order=20.0,
        ),
        recording=rec,
    )
    if vision is not None:
        rr.log(
            "grasps/camera/frame/vision",
            rr.LineStrips2D(
                _strips_2d(vision),
                colors=VISION_COLOUR,
                radii=1.0,
                labels=[f"vision {i + 1}" for i in range(len(vision))],
                draw_order=21.0,
            ),
            recording=rec,
        )


def _log_vision_steps(
    views: list[GraspView], runs: dict[int, VisionRun], rec, single: bool = False
) -> None:
    """The step images of a batch, one column chunk per step; failures are cleared."""
    for key in STEP_KEYS:
        have = [v for v in views if key in getattr(runs.get(v.grasp_id), "steps", {})]
        if have:
            rr.send_columns(
                f"grasps/camera/vision/{key}",
                indexes=_event_indexes(have, single),
                columns=rr.EncodedImage.columns(
                    blob=[runs[v.grasp_id].steps[key] for v in have],
                    media_type=["image/jpeg"] * len(have),
                ),
                recording=rec,
            )
        for v in views:
            if v not in have:
                _at_event(v, rec, single)
                rr.log(f"grasps/camera/vision/{key}", rr.Clear(recursive=False), recording=rec)


def _pose_row(label: str, x: float, y: float, angle: float) -> str:
    return f"| {label} | {1000 * x:+.1f} | {1000 * y:+.1f} | {math.degrees(angle):+.0f}° |"


def _outcome_word(n: int | None) -> str:
    if n is None:
        return "unknown"
    return "success (singulated)" if n == 1 else f"failure ({n} markers)"


def _vision_source(vision_row: dict | None, run: VisionRun | None):
    """(label, count, confidence, poses) from the vision results file, else the live run."""
    if vision_row is not None:
        poses = list(vision_poses(vision_row))
        return "vision", vision_row["count"], vision_row.get("confidence"), poses
    if run is not None:
        return "vision (live)", run.count, run.confidence, run.markers
    return None


def _abort_line(prob: pl.DataFrame | None, n: int | None) -> str:
    """The rule (1) decision of one grasp at the shown n (Fig. 4)."""
    if prob is None or not prob.height:
        return ""
    split = prob["split"][0] if "split" in prob.columns else "?"
    head = f"**Early abort** (n = {n}, {split} set): "
    ab = prob.filter(pl.col("aborted"))
    if ab.height:
        a = ab.row(0, named=True)
        return head + (
            f"aborted at abort point {a['abort_point']}, t = {a['t']:.2f} s: "
            f"p = {a['p']:.2f} < π = {a['cutoff']:.2f}"
        )
    return head + f"not aborted; final p = {prob['p'][-1]:.2f}"


def _task_line(task: dict | None) -> str:
    """The post-grasp decision of a live attempt with a task (``grasplog run --task``)."""
    if task is None:
        return ""
    x, y, axis = task["action"]
    head = f"**Task {task['task']}** (Eq. 3): "
    if not task["execute"]:
        return head + f"aborted, P = {task['probability']:.2f} < {task['threshold']:.2f}"
    result = "succeeded" if task["success"] else "failed"
    return head + (
        f"executed p = ({1000 * x:.1f} mm, {1000 * y:.1f} mm, {math.degrees(axis):.0f}°) "
        f"with P = {task['probability']:.2f}: {result}"
    )


def _annotation(
    view: GraspView,
    prob: pl.DataFrame | None,
    n: int | None,
    vision_row: dict | None,
    run: VisionRun | None,
) -> str:
    """Markdown for one grasp: outcome, counts and poses (truth, vision), abort decision."""
    r = view.record
    lines = [f"### Grasp {r.grasp_id}: {_outcome_word(r.n_markers)}", ""]
    abort = _abort_line(prob, n)
    lines += [abort, ""] if abort else []
    task = _task_line(r.task)
    lines += [task, ""] if task else []
    counts = [f"| ground truth | {r.n_markers} | |"]
    poses = [
        _pose_row(f"truth {i + 1}", *h.position[:2], h.axis_angle) for i, h in enumerate(r.held)
    ]
    source = _vision_source(vision_row, run)
    if source is not None:
        label, count, conf, found = source
        conf_s = "" if conf is None or math.isnan(conf) else f"{conf:.2f}"
        counts.append(f"| {label} | {count} | {conf_s} |")
        poses += [_pose_row(f"vision {i + 1}", *p) for i, p in enumerate(found)]
    lines += ["| | count | confidence |", "|---|---|---|", *counts, ""]
    if poses:
        lines += ["| marker (palm frame) | x mm | y mm | axis |", "|---|---|---|---|", *poses]
    return "\n".join(lines)


def _log_grasp_plots(
    view: GraspView,
    rows: pl.DataFrame | None,
    plan: ViewPlan,
    frames: tuple[gp.PlotFrame, gp.PlotFrame],
    colours: list,
    rec,
) -> None:
    """The grasp's signature and p(t) as per-grasp 2D plots (at the current time)."""
    r = view.record
    gp.log_signature(frames[0], r.encoder_t, r.encoder_position, colours, rec)
    if not plan.has_probability:
        return
    abort = None
    if rows is not None and rows.height:
        hit = rows.filter(pl.col("aborted")).head(1)
        if hit.height:
            abort = (float(hit["t"][0]), float(hit["p"][0]))
        t, p, cut = rows["t"].to_numpy(), rows["p"].to_numpy(), rows["cutoff"].to_numpy()
    else:
        t = p = cut = np.zeros(0)
    gp.log_probability(
        frames[1],
        t,
        p,
        cut,
        abort,
        {"p": P_COLOUR, "cutoff": CUTOFF_COLOUR, "abort": ABORT_COLOUR},
        rec,
    )


def _log_plot_axes(plan: ViewPlan, first: GraspRecord, rec) -> tuple[gp.PlotFrame, gp.PlotFrame]:
    """Static axes of the per-grasp plots; returns their frames (signature, p(t))."""
    T = float(first.grasp_duration)
    duration = max(T, _plot_seconds(plan))
    sig = gp.signature_frame(duration, first.encoder_position)
    legend = [
        (c.replace("_", " "), CHANNEL_COLOURS.get(c, (200, 200, 200))) for c in first.channels
    ]
    gp.log_axes(gp.SIGNATURE, sig, "encoder angle (rad)", None, rec, legend)
    prob = gp.PlotFrame(duration, 0.0, 1.0)
    if plan.has_probability:
        n = plan.abort_points or 1
        points = T * np.arange(1, n + 1) / n
        legend = [("p(t) = P(success)", P_COLOUR), ("π(t) cut-off", CUTOFF_COLOUR)]
        legend.append(("abort (rule 1)", ABORT_COLOUR))
        gp.log_axes(gp.PROBABILITY, prob, "P(success)", points, rec, legend)
    return sig, prob


def _log_annotations(view: GraspView, text: str, rec) -> None:
    rr.log("grasps/annotations", rr.TextDocument(text, media_type="text/markdown"), recording=rec)


def _log_world_static(rec) -> HandShape:
    """Bin, palm, wrist, finger and marker shapes: scene geometry, logged once."""
    h = BIN_HALF_INNER
    rr.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, recording=rec)
    rr.log(
        "world/bin",
        rr.Boxes3D(
            centers=[[0, 0, BIN_FLOOR_TOP / 2], [h, 0, BIN_WALL_TOP / 2], [-h, 0, BIN_WALL_TOP / 2]]
            + [[0, h, BIN_WALL_TOP / 2], [0, -h, BIN_WALL_TOP / 2]],
            half_sizes=[[h, h, BIN_FLOOR_TOP / 2]]
            + [[0.005, h, BIN_WALL_TOP / 2]] * 2
            + [[h, 0.005, BIN_WALL_TOP / 2]] * 2,
            colors=(64, 82, 115),
            radii=0.0015,
        ),
        static=True,
        recording=rec,
    )
    shape = hand_shape()
    (pr, ph, pz), (wr, wh, wz) = shape.palm, shape.wrist
    rr.log(
        "world/hand",
        rr.Cylinders3D(
            lengths=[2 * ph, 2 * wh],
            radii=[pr, wr],
            centers=[[0, 0, pz], [0, 0, wz]],
            colors=HAND_COLOUR,
        ),
        static=True,
        recording=rec,
    )
    rr.log(
        "world/hand/fingers",
        rr.Capsules3D(colors=[CHANNEL_COLOURS[f"finger_{i}"] for i in range(4)]),
        static=True,
        recording=rec,
    )
    rr.log(
        "world/markers",
        rr.Capsules3D(colors=MARKER_COLOUR),
        static=True,
        recording=rec,
    )
    return shape


def _log_world(views: list[GraspView], shape: HandShape, rec) -> None:
    """Wrist pose, finger angles and marker poses of a batch, columnar."""
    have = [v for v in views if v.world is not None]
    if not have:
        return
    t = np.concatenate([v.world.wrist_t for v in have])
    gid = np.concatenate([np.full(len(v.world.wrist_t), v.grasp_id) for v in have])
    st = np.concatenate([v.start + v.world.wrist_t for v in have])
    pose = np.concatenate([v.world.wrist_pose for v in have])
    idx = _indexes(gid, t, st)
    rr.send_columns(
        "world/hand",
        indexes=idx,
        columns=rr.Transform3D.columns(translation=pose[:, :3], quaternion=xyzw(pose[:, 3:])),
        recording=rec,
    )
    angles = np.concatenate([finger_angles(v) for v in have])  # (W, 4)
    tips, quats = finger_capsules(shape, angles)
    rows, k = len(angles), len(shape.finger_base)
    rr.send_columns(
        "world/hand/fingers",
        indexes=idx,
        columns=rr.Capsules3D.columns(
            lengths=np.full(rows * k, shape.finger_length),
            radii=np.full(rows * k, shape.finger_radius),
            translations=tips.reshape(-1, 3),
            quaternions=quats.reshape(-1, 4),
        ).partition(np.full(rows, k)),
        recording=rec,
    )
    _log_markers(have, rec)


def _log_markers(views: list[GraspView], rec) -> None:
    """Every marker's pose as a capsule (a capsule starts at one end cap, not its centre)."""
    shape = marker_shape()
    t = np.concatenate([v.world.marker_t for v in views])
    gid = np.concatenate([np.full(len(v.world.marker_t), v.grasp_id) for v in views])
    st = np.concatenate([v.start + v.world.marker_t for v in views])
    poses = np.concatenate([v.world.marker_pose.reshape(-1, 7) for v in views])
    counts = np.concatenate([[v.world.marker_pose.shape[1]] * len(v.world.marker_t) for v in views])
    axes = np.stack([quat_to_matrix(q)[:, 2] for q in poses[:, 3:]])
    k = len(poses)
    rr.send_columns(
        "world/markers",
        indexes=_indexes(gid, t, st),
        columns=rr.Capsules3D.columns(
            lengths=np.full(k, 2 * shape.half_length),
            radii=np.full(k, shape.radius),
            translations=poses[:, :3] - shape.half_length * axes,
            quaternions=xyzw(poses[:, 3:]),
        ).partition(counts),
        recording=rec,
    )


def _log_outcomes(views: list[GraspView], vision: dict[int, int], counts: list[int], rec) -> None:
    """Per-grasp outcome series: markers held (ground truth) and the vision count."""
    ids = np.array([v.grasp_id for v in views])
    st = np.array([v.start for v in views])
    held = np.array([v.record.n_markers for v in views], dtype=float)
    counts.extend(int(h) for h in held)
    rr.send_columns(
        "session/outcomes/held",
        indexes=_indexes(ids, None, st),
        columns=rr.Scalars.columns(scalars=held),
        recording=rec,
    )
    seen = [i for i, v in enumerate(views) if v.grasp_id in vision]
    if seen:
        rr.send_columns(
            "session/outcomes/vision_count",
            indexes=_indexes(ids[seen], None, st[seen]),
            columns=rr.Scalars.columns(scalars=[float(vision[views[i].grasp_id]) for i in seen]),
            recording=rec,
        )


def _log_histogram(counts: list[int], rec) -> None:
    """Grasps by number of markers held (0, 1, 2, ... 5+), static."""
    bins = np.bincount(np.minimum(np.asarray(counts, dtype=int), 5), minlength=6)
    rr.log(
        "session/outcome_histogram",
        # a bar starts at its abscissa: shift by half a bar to centre it on the count
        rr.BarChart(
            bins.astype(np.int64),
            abscissa=np.arange(6) - 0.4,
            widths=np.full(6, 0.8),
            color=TRUTH_COLOUR,
        ),
        static=True,
        recording=rec,
    )


def _value(row: dict, key: str) -> float:
    """A number of the replay table; missing or null is NaN (JSON may hold Infinity/NaN)."""
    v = row.get(key)
    return float("nan") if v is None else float(v)


def _log_tau(table: dict, rec) -> None:
    """tau vs n from replay (tuned and held-out thresholds) as grouped bars and a table.

    Bars stand at log2 n, so n = 1, 2, 4, 8, 16 are evenly spaced.  A tau that is infinite
    (with those cut-offs no grasp reaches success; ``null`` in ``table.json``) is a red bar
    to the top of the plot, named ``<set>_infinite``, and ∞ in the table.
    """
    rows = table["rows"]
    x = np.log2(np.array([r["n"] for r in rows], dtype=float))  # n = 1, 2, 4 .. evenly apart
    width = 0.35
    finite = [
        v for r in rows for k in ("tau_tuned", "tau_holdout") if np.isfinite(v := _value(r, k))
    ]
    top = 1.15 * max(finite, default=1.0)
    for name, key, shift, colour in (
        ("tuned", "tau_tuned", -width, P_COLOUR),  # a bar starts at its abscissa
        ("holdout", "tau_holdout", 0.0, CUTOFF_COLOUR),
    ):
        tau = np.array([_value(r, key) for r in rows])
        ok = np.isfinite(tau)
        rr.log(
            f"session/tau/{name}",
            rr.BarChart(
                tau[ok], abscissa=(x + shift)[ok], widths=np.full(ok.sum(), width), color=colour
            ),
            static=True,
            recording=rec,
        )
        # tau = inf (null in table.json: no grasp reaches success): a red bar to the top
        inf = np.array([math.isinf(_tau(r, key)) for r in rows])
        if inf.any():
            rr.log(
                f"session/tau/{name}_infinite",
                rr.BarChart(
                    np.full(inf.sum(), top),
                    abscissa=(x + shift)[inf],
                    widths=np.full(inf.sum(), width),
                    color=ABORT_COLOUR,
                ),
                static=True,
                recording=rec,
            )
    rr.log(
        "session/tau/table",
        rr.TextDocument(tau_markdown(table), media_type="text/markdown"),
        static=True,
        recording=rec,
    )


def _fmt(x: float, pattern: str = "{:.2f}") -> str:
    if math.isnan(x):
        return "–"
    return "∞" if math.isinf(x) else pattern.format(x)


def _tau(row: dict, key: str) -> float:
    """A tau of the replay table: ``null`` there is infinite (no grasp reaches success,
    see the file's ``null_values``); a key that is absent is NaN (not evaluated)."""
    if key not in row:
        return float("nan")
    return float("inf") if row[key] is None else float(row[key])


def tau_markdown(table: dict) -> str:
    """The tau-vs-n table (Table I style) as markdown; tau in units of T."""
    out = [
        "| n | τ tuned | τ held-out | held-out 95% CI | improvement tuned | held-out |",
        "|---|---|---|---|---|---|",
    ]
    for r in table["rows"]:
        ci = list(r.get("tau_holdout_ci") or [None, None])
        lo, hi = (float("nan") if c is None else float(c) for c in ci[:2])
        if math.isinf(_tau(r, "tau_holdout")):
            hi = float("inf")
        pct = "{:.1f}%"
        out.append(
            f"| {r['n']} | {_fmt(_tau(r, 'tau_tuned'))} | {_fmt(_tau(r, 'tau_holdout'))} | "
            f"{_fmt(lo)}–{_fmt(hi)} | {_fmt(100 * _value(r, 'improvement_tuned'), pct)} | "
            f"{_fmt(100 * _value(r, 'improvement_holdout'), pct)} |"
        )
    if "baseline_tau" in table:
        out += ["", f"No early abort (τ = T/f): {_fmt(_value(table, 'baseline_tau'))}"]
    if any(math.isinf(_tau(r, k)) for r in table["rows"] for k in ("tau_tuned", "tau_holdout")):
        out += [
            "",
            "∞ (red bar): with these cut-offs no grasp reaches success (all aborted or failed).",
        ]
    return "\n".join(out)


def _phi_entities() -> list[tuple[str, tuple[str, str]]]:
    """(entity name, its two error axes) of the phi slices: ``lateral_tilt``, ..."""
    return [(key.removeprefix("phi_"), axes) for key, axes in PHI_SLICES.items()]


def _log_grid_map(entity: str, values: np.ndarray, vmax: float | None, rec) -> None:
    """A map ``values[i_right, i_up]`` as a colour-mapped image (one pixel per cell)."""
    rr.log(
        entity,
        rr.Image(colormap(grid_image(values), vmax=vmax), magnification_filter="Nearest"),
        static=True,
        recording=rec,
    )


def _log_state_mark(entity: str, res: PostgraspResults, state, label: str, colour, rec) -> None:
    """A state on an (x_palm, y_palm) map of the grid, in its pixels."""
    g = res.grids
    uv = grid_pixel(state, g["grid_lower"][:2], g["grid_upper"][:2], g["grid_shape"][:2])
    rr.log(
        entity,
        rr.Points2D([uv], colors=colour, radii=0.3, labels=[label], draw_order=20.0),
        static=True,
        recording=rec,
    )


def _calibration_xy(predicted: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Calibration plot positions: percent, observed up (image y points down)."""
    return CALIBRATION_SCALE * np.column_stack([predicted, 1.0 - np.asarray(observed)])


def _log_calibration(task: str, info: dict, rec) -> None:
    """Observed vs predicted success per bin, both rules, with Wilson intervals (Fig. 4)."""
    base = f"postgrasp/{task}/calibration"
    s = CALIBRATION_SCALE
    rr.log(
        f"{base}/axes",
        rr.LineStrips2D(
            [[[0, 0], [s, 0], [s, s], [0, s], [0, 0]], [[0, s], [s, 0]]],
            colors=AXES_COLOUR,
            radii=0.3,
            labels=["", "perfect calibration"],
        ),
        rr.Points2D(
            [
                [0, 1.05 * s],
                [s, 1.05 * s],
                [-0.05 * s, 0],
                [0.5 * s, 1.05 * s],
                [-0.05 * s, 0.5 * s],
            ],
            radii=0.1,
            colors=AXES_COLOUR,
            labels=["0", "predicted 100%", "observed 100%", "50%", "50%"],
        ),
        static=True,
        recording=rec,
    )
    # one legend entry per rule (top left) instead of the rule's name at every bin
    rr.log(
        f"{base}/legend",
        rr.Points2D(
            [[0.05 * s, 0.1 * s * (k + 1)] for k in range(len(POSTGRASP_RULES))],
            colors=[RULE_COLOURS[r] for r in POSTGRASP_RULES],
            radii=1.2,
            labels=[RULE_NAMES[r] for r in POSTGRASP_RULES],
        ),
        static=True,
        recording=rec,
    )
    for rule in POSTGRASP_RULES:
        c = calibration_points(info[rule])
        colour = RULE_COLOURS[rule]
        xy = _calibration_xy(c["predicted"], c["observed"])
        rr.log(
            f"{base}/{rule}",
            rr.Points2D(
                xy,
                colors=colour,
                radii=1.2,
                labels=[f"n={n}" for n in c["count"]],
            ),
            static=True,
            recording=rec,
        )
        known = np.isfinite(c["ci_low"]) & np.isfinite(c["ci_high"])
        low = _calibration_xy(c["predicted"][known], c["ci_low"][known])
        high = _calibration_xy(c["predicted"][known], c["ci_high"][known])
        rr.log(
            f"{base}/{rule}/ci",
            rr.LineStrips2D(
                [xy] + [np.stack(pair) for pair in zip(low, high, strict=True)],
                colors=colour,
                radii=0.3,
            ),
            static=True,
            recording=rec,
        )


def _log_postgrasp(res: PostgraspResults, rec) -> None:
    """Post-grasp results, static: prior, example posterior, per task phi, P(a_p|z), calibration."""
    g = res.grids
    _log_grid_map("postgrasp/prior", g["prior"].sum(axis=2), None, rec)
    _log_grid_map("postgrasp/posterior", g["example_posterior"].sum(axis=2), None, rec)
    _log_state_mark(
        "postgrasp/posterior/truth", res, g["example_truth"], "true state", TRUTH_COLOUR, rec
    )
    for t in res.tasks:
        for pair, _ in _phi_entities():
            phi = res.phi_measured(t, f"phi_{pair}")  # NaN (grey): outside the trials
            _log_grid_map(f"postgrasp/{t}/phi/{pair}", phi, 1.0, rec)
        probs = res.task(t, "example_probabilities")
        _log_grid_map(f"postgrasp/{t}/example", np.nanmax(probs, axis=2), 1.0, rec)
        best = res.task(t, "example_best")
        _log_state_mark(f"postgrasp/{t}/example/best", res, best, "chosen p", ABORT_COLOUR, rec)
        _log_calibration(t, res.summary["tasks"][t], rec)
    rr.log(
        "postgrasp/table",
        rr.TextDocument(postgrasp_markdown(res), media_type="text/markdown"),
        static=True,
        recording=rec,
    )


def postgrasp_markdown(res: PostgraspResults) -> str:
    """Per task and decision rule: ECE and success rate at each rejected fraction."""
    fractions = sorted(
        {
            float(f)
            for t in res.tasks
            for rule in POSTGRASP_RULES
            for f in rejection_points(res.summary["tasks"][t][rule])["fraction"]
        }
    )
    threshold = _value(res.summary.get("config", {}), "threshold")
    out = [
        "### Post-grasp decisions (Eq. 3 belief vs most-likely pose)",
        "",
        f"Example: {res.example_name}. Success rate of the validation grasps when the "
        "lowest-predicted fraction is rejected (n accepted).",
        "",
        "| task | rule | ECE | "
        + " | ".join(f"rejecting {100 * f:.0f}%" for f in fractions)
        + f" | not aborted at {_fmt(threshold)} |",
        "|---|---|---|" + "---|" * (len(fractions) + 1),
    ]
    for t in res.tasks:
        for rule in POSTGRASP_RULES:
            r = res.summary["tasks"][t][rule]
            curve = rejection_points(r)
            at = {f: i for i, f in enumerate(curve["fraction"])}
            cells = [
                f"{_fmt(curve['success_rate'][at[f]])} (n={curve['n_accepted'][at[f]]})"
                if f in at
                else "–"
                for f in fractions
            ]
            out.append(
                f"| {t} | {RULE_NAMES[rule]} | {_fmt(_value(r, 'ece'), '{:.3f}')} | "
                + " | ".join(cells)
                + f" | {_fmt(_value(r, 'accepted_success_rate'))} |"
            )
    out += [
        "",
        "Images: viridis, one pixel per grid cell; prior and posterior scaled to their "
        "maximum, φ and P(a_p|z) on 0–1; grey φ cells lie outside the trials' errors "
        "(no data: φ is taken as 0 there). Maps: x_palm →, y_palm ↑; φ slices: first "
        "error →, second ↑. " + _extent_line(res),
    ]
    return "\n".join(out)


def _extent_line(res: PostgraspResults) -> str:
    """The extents of the post-grasp images, in mm and degrees."""
    g, e = res.grids, res.error_axes()
    lo, hi = g["grid_lower"], g["grid_upper"]

    def span(values, scale, unit) -> str:
        return f"{scale * np.min(values):+.0f}..{scale * np.max(values):+.0f} {unit}"

    return (
        f"Grid: x_palm {span([lo[0], hi[0]], 1e3, 'mm')}, y_palm {span([lo[1], hi[1]], 1e3, 'mm')}; "
        f"errors: axial {span(e['axial'], 1e3, 'mm')}, lateral {span(e['lateral'], 1e3, 'mm')}, "
        f"tilt {span(e['tilt'], 180 / math.pi, '°')}."
    )


def _log_summary(plan: ViewPlan, summary: ViewSummary, counts: list[int], rec) -> None:
    s = plan.session
    k = len(counts)
    f = sum(c == 1 for c in counts) / k if k else float("nan")
    lines = [
        f"### Session {s.get('session_id', '?')} (seed {s.get('seed', '?')})",
        "",
        f"{plan.session_dir}",
        "",
        f"- grasps shown: {k} of {len(grasp_files(plan.session_dir))}; success rate f = {f:.2f}",
        f"- session_time: one grasp every {plan.slot:g} s (grasp g starts at g × {plan.slot:g} s)",
    ]
    if plan.has_probability:
        lines.append(f"- replay: p(t) at n = {plan.abort_points} abort points")
    if plan.postgrasp is not None:
        lines.append(f"- post-grasp: {', '.join(plan.postgrasp.tasks)} (tab 'Post-grasp')")
    if summary.skipped:
        lines.append(f"- {len(summary.skipped)} grasp file(s) skipped (damaged or incomplete)")
    if summary.notes:
        lines += ["", "**Notes**", ""] + [f"- {n}" for n in summary.notes]
    rr.log(
        "session/summary",
        rr.TextDocument("\n".join(lines), media_type="text/markdown"),
        static=True,
        recording=rec,
    )


def _log_batch(
    views: list[GraspView],
    plan: ViewPlan,
    vision: VisionRunner,
    vision_rows: dict[int, dict],
    counts: list[int],
    shape: HandShape | None,
    rec,
    frames: tuple[gp.PlotFrame, gp.PlotFrame],
) -> None:
    """Everything per grasp for one batch of grasps."""
    single = plan.single
    _log_signature(views, rec)
    prob_rows = _log_probability(views, plan, rec)
    _log_frames(views, rec, single)
    runs = vision.run(views)
    if vision.pipeline is not None:
        _log_vision_steps(views, runs, rec, single)
    marker = marker_shape()
    colours = [CHANNEL_COLOURS.get(c, (200, 200, 200)) for c in views[0].record.channels]
    for v in views:
        _at_event(v, rec, single)
        _log_grasp_plots(v, prob_rows.get(v.grasp_id), plan, frames, colours, rec)
        run = runs.get(v.grasp_id)
        if run is not None:
            drawn = run.lines_px
        elif plan.vision_table is not None:
            drawn = vision_segments(v, vision_rows.get(v.grasp_id), marker)
        else:
            drawn = [] if plan.pipeline is not None else None
        _log_overlays(v, truth_segments(v, marker), drawn, rec)
        prob = None
        if plan.probabilities is not None:
            prob = plan.probabilities.filter(pl.col("grasp_id") == v.grasp_id)
        text = _annotation(v, prob, plan.abort_points, vision_rows.get(v.grasp_id), run)
        _log_annotations(v, text, rec)
    vision_counts = {g: int(r["count"]) for g, r in vision_rows.items()}
    vision_counts.update({g: r.count for g, r in runs.items() if g not in vision_counts})
    _log_outcomes(views, vision_counts, counts, rec)
    if shape is not None:
        _log_world(views, shape, rec)


def log_session(
    session_dir: Path,
    grasps: Iterable[int] | None = None,
    abort_points: int | None = None,
    *,
    recording: rr.RecordingStream | None = None,
    vision_steps: bool = True,
    world: bool = True,
    send_blueprint: bool = True,
    progress: Callable[[int, int], None] | None = None,
    plan: ViewPlan | None = None,
) -> ViewSummary:
    """Log a session (all grasps, or ``grasps``) and its derived results to Rerun.

    Parameters
    ----------
    session_dir : a recorded session directory.
    grasps : grasp ids to show; None shows every grasp file.
    abort_points : n of the replay models whose p(t) is shown; None takes the largest.
    recording : the stream to log to; None uses the current recording.
    vision_steps : run the vision pipeline on the frames to show its step images.
    world : log the hand and markers in 3D.
    send_blueprint : send :func:`build_blueprint` as the default layout.
    progress : called with (grasps done, grasps to do).
    plan : an already made :func:`~analytics.view.sources.plan_view` of the same
        arguments (callers that check the session before opening a viewer).

    Raises
    ------
    SessionError
        Not a session, no grasps, or a requested grasp is not recorded.
    DataError
        ``abort_points`` is not among the replay results.
    """
    plan = plan or plan_view(session_dir, grasps, abort_points, vision_steps, world)
    rec = recording
    if send_blueprint:
        rr.send_blueprint(build_blueprint(plan), recording=rec)
    rr.send_recording_name(
        f"{plan.session_dir.name} ({plan.session.get('session_id', '')})", recording=rec
    )
    summary = ViewSummary([], [], list(plan.notes), plan.slot)
    vision = VisionRunner(plan.pipeline)
    vision_rows = {}
    if plan.vision_table is not None:
        vision_rows = {int(r["grasp_id"]): r for r in plan.vision_table.iter_rows(named=True)}
    counts: list[int] = []
    shape = _log_world_static(rec) if plan.world else None
    frames = None
    for views in read_views(plan, summary.skipped):
        if frames is None:
            _log_series_styles(plan, views[0].record.channels, rec)
            _log_camera(views[0].record, rec)
            frames = _log_plot_axes(plan, views[0].record, rec)
        _log_batch(views, plan, vision, vision_rows, counts, shape, rec, frames)
        summary.grasps += [v.grasp_id for v in views]
        if progress:
            progress(len(summary.grasps) + len(summary.skipped), len(plan.files))
    rr.reset_time(recording=rec)
    if not summary.grasps:
        raise SessionError(f"{plan.session_dir}: none of the selected grasp files is readable")
    if vision.failures:
        g, why = vision.failures[0]
        summary.notes.append(
            f"vision pipeline failed on {len(vision.failures)} grasp(s), e.g. grasp {g}: {why}"
        )
    _log_histogram(counts, rec)
    if plan.tau_table is not None:
        _log_tau(plan.tau_table, rec)
    if plan.postgrasp is not None:
        _log_postgrasp(plan.postgrasp, rec)
    _log_summary(plan, summary, counts, rec)
    return summary


def part_name(first: int, last: int) -> str:
    """File name of a ``--parts`` recording: ``grasp_000005.rrd`` or ``grasps_000000-000049.rrd``."""
    return f"grasp_{first:06d}.rrd" if first == last else f"grasps_{first:06d}-{last:06d}.rrd"


def log_parts(
    session_dir: Path,
    out_dir: Path,
    grasps: Iterable[int] | None = None,
    abort_points: int | None = None,
    *,
    part_size: int = 50,
    vision_steps: bool = True,
    world: bool = True,
    progress: Callable[[int, int], None] | None = None,
    plan: ViewPlan | None = None,
) -> tuple[ViewSummary, list[Path]]:
    """The session as several Rerun recordings of ``part_size`` grasps each, in ``out_dir``.

    A large session is never one long wait, and any part (or, with ``part_size`` 1, any
    grasp on its own clock ``grasp_time``, 0..T) opens alone.  The session's derived
    results are read once; each file is written under a temporary name and moved into
    place when complete.  Returns what was logged and the files written.
    """
    import dataclasses
    import os

    if part_size < 1:
        raise SessionError(f"--part-size must be at least 1 (got {part_size})")
    plan = plan or plan_view(session_dir, grasps, abort_points, vision_steps, world)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    total = ViewSummary([], [], list(plan.notes), plan.slot)
    sid = plan.session.get("session_id", "")
    written = []
    for k in range(0, len(plan.files), part_size):
        files = plan.files[k : k + part_size]
        ids = [g for g, _ in files]
        probs = plan.probabilities
        if probs is not None:
            probs = probs.filter(pl.col("grasp_id").is_in(ids))
            probs = probs if probs.height else None
        sub = dataclasses.replace(plan, files=files, probabilities=probs, notes=[])
        final = out_dir / part_name(ids[0], ids[-1])
        tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
        rec = rr.RecordingStream(APP_ID, recording_id=f"{sid}-{ids[0]}-{ids[-1]}")
        rec.save(str(tmp))
        try:
            done = log_session(plan.session_dir, recording=rec, plan=sub)
        except SessionError as e:  # no file of this part is readable: note it, go on
            rec.disconnect()
            tmp.unlink(missing_ok=True)
            total.skipped += [(g, str(e)) for g in ids]
        else:
            rec.flush()
            rec.disconnect()
            os.replace(tmp, final)
            written.append(final)
            total.grasps += done.grasps
            total.skipped += done.skipped
            total.notes += [n for n in done.notes if n not in total.notes]
        if progress:
            progress(len(total.grasps) + len(total.skipped), len(plan.files))
    return total, written
