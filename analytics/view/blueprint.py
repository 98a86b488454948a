"""The default layout of ``grasplog view``: which panels show what, on which timeline.

Panels appear only for what the session has (see docs/view.md, "Layout").
"""

from __future__ import annotations

import rerun.blueprint as rrb
from grasplog.analytics.postgrasp.files import PostgraspResults
from grasplog.analytics.view import grasp_plots as gp
from grasplog.analytics.view import paths
from grasplog.analytics.view.sources import ViewPlan
from grasplog.analytics.view.style import CALIBRATION_SCALE
from grasplog.analytics.view.timelines import GRASP, GRASP_TIME
from grasplog.analytics.view.vision_steps import STEP_KEYS
from rerun.blueprint.components import AbsoluteTimeRange

WORLD_EYE = (0.19, -0.7, 0.6)  # metres: 3D eye in front of the bin and the camera
WORLD_TARGET = (0.19, 0.0, 0.15)  # metres: between the bin and the presenting pose


def _whole_timeline() -> rrb.TimeRange:
    """The whole timeline: both ends unbounded."""
    return rrb.TimeRange(
        start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    )


def _whole_session() -> rrb.TimeAxis:
    """A time axis showing the whole timeline, whatever the cursor does."""
    return rrb.TimeAxis(link="Independent", view_range=_whole_timeline())


def _grasp_plots(plan: ViewPlan) -> rrb.Container:
    """Signature and p(t) of the grasp on screen.

    Several grasps: the per-grasp 2D plots of :mod:`grasplog.analytics.view.grasp_plots`, one row
    per grasp like the frame, so every panel shows the same grasp at any time.  One grasp:
    time-series plots on its own clock ``grasp_time`` (hover, zoom), the whole grasp shown.
    """
    n = plan.abort_points
    if plan.single:
        everything = rrb.TimeAxis(view_range=_whole_timeline())
        views = [
            rrb.TimeSeriesView(
                origin=paths.SIGNATURE_SERIES,
                name="Grasp signature: encoder angle (rad) vs t within the grasp (s)",
                plot_legend=rrb.PlotLegend(corner="LeftTop"),
                axis_x=everything,
            )
        ]
        if plan.has_probability:
            views.append(
                rrb.TimeSeriesView(
                    origin=paths.PROBABILITY_SERIES,
                    name=f"p(t) = P(success) at the n = {n} abort points, cut-off π(t), abort",
                    axis_y=rrb.ScalarAxis(range=(0.0, 1.0)),
                    plot_legend=rrb.PlotLegend(corner="LeftTop"),
                    axis_x=everything,
                )
            )
        return rrb.Vertical(*views, name="Grasp plots")

    def bounds(with_legend: bool) -> rrb.VisualBounds2D:
        right = gp.PX_PER_S * plan.plot_seconds + (150 if with_legend else 20)
        return rrb.VisualBounds2D(x_range=(-45.0, right), y_range=(-30.0, gp.HEIGHT + 40.0))

    views = [
        rrb.Spatial2DView(
            origin=paths.SIGNATURE_PLOT,
            name="Grasp signature: encoder angle (rad) vs t within the grasp (s)",
            visual_bounds=bounds(True),
        )
    ]
    if plan.has_probability:
        views.append(
            rrb.Spatial2DView(
                origin=paths.PROBABILITY_PLOT,
                name=f"p(t) = P(success) at the n = {n} abort points t_i, cut-off π(t), abort",
                visual_bounds=bounds(True),
            )
        )
    return rrb.Vertical(*views, name="Grasp plots")


def _world_view() -> rrb.View:
    return rrb.Spatial3DView(
        origin="/",
        contents=[f"+ {paths.WORLD}/**", f"+ {paths.CAMERA}", f"+ {paths.FRAME}"],
        name="World: hand, markers, palm camera",
        eye_controls=rrb.EyeControls3D(
            position=WORLD_EYE, look_target=WORLD_TARGET, eye_up=(0, 0, 1)
        ),
    )


def _image_views(plan: ViewPlan) -> rrb.Container:
    """The palm-camera frame, the vision steps (abort paper, Fig. 8) and the 3D world, in a grid."""
    views: list[rrb.View] = [
        rrb.Spatial2DView(
            origin=paths.CAMERA,
            contents=[f"+ {paths.FRAME}/**"],
            name="Palm camera (truth green, vision magenta)",
        )
    ]
    if plan.pipeline is not None:
        views += [
            rrb.Spatial2DView(origin=paths.vision_step(key), name=f"Vision: {key}")
            for key in STEP_KEYS
        ]
    if plan.world:
        views.append(_world_view())
    return rrb.Grid(*views, grid_columns=3 if len(views) > 4 else 2, name="Camera")


def _overview_tabs() -> rrb.Container:
    session = rrb.Horizontal(
        rrb.TimeSeriesView(
            origin=paths.OUTCOMES,
            name="Outcome per grasp",
            plot_legend=rrb.PlotLegend(corner="LeftTop"),
            axis_x=_whole_session(),
        ),
        rrb.BarChartView(
            origin=paths.OUTCOME_HISTOGRAM,
            name="Grasps by markers held",
            plot_legend=rrb.PlotLegend(visible=False),
        ),
        rrb.TextDocumentView(origin=paths.SUMMARY, name="Session"),
        column_shares=[3, 2, 3],
        name="Session overview",
    )
    tabs: list[rrb.Container | rrb.View] = [session]
    tabs.append(rrb.Spatial2DView(origin=paths.CALIBRATION, name="Calibration image"))
    return rrb.Tabs(*tabs, active_tab=0)


def _tau_tab(plan: ViewPlan) -> rrb.Container:
    """Table I: tau vs n as bars at log2 n, with the table (and what ∞ means) beside it."""
    ns = ", ".join(str(r["n"]) for r in plan.tau_table["rows"])
    return rrb.Horizontal(
        rrb.BarChartView(
            origin=paths.TAU,
            name=f"τ/T (y) vs n (x at log2 n: n = {ns}); blue tuned, orange held-out, red τ = ∞",
            plot_legend=rrb.PlotLegend(corner="RightTop", visible=True),
        ),
        rrb.TextDocumentView(origin=paths.TAU_TABLE, name="Table I: τ/T per n"),
        column_shares=[3, 2],
        name="Table I: τ vs n",
    )


def _postgrasp_tabs(res: PostgraspResults) -> list[rrb.Container]:
    """Top-level tabs: prior and example posterior (post-grasp paper, Fig. 2) with the results table, then
    one per task: calibration, the example's P(a_p|z) and the phi slices (Figs. 3-4)."""
    margin = 0.08 * CALIBRATION_SCALE
    bounds = (-margin, CALIBRATION_SCALE + margin)
    example = res.example_name
    per_task = [
        rrb.Grid(
            rrb.Spatial2DView(
                origin=paths.calibration_plot(t),
                name=f"{t}: observed vs predicted success % (belief blue, most-likely orange)",
                visual_bounds=rrb.VisualBounds2D(x_range=bounds, y_range=bounds),
            ),
            rrb.Spatial2DView(
                origin=paths.example(t),
                name=f"{t}: P(a_p|z) of {example}, x_palm →, y_palm ↑",
            ),
            *(
                rrb.Spatial2DView(
                    origin=paths.phi(t, pair), name=f"{t}: φ(e), {a} error →, {b} error ↑"
                )
                for pair, (a, b) in paths.phi_slices()
            ),
            grid_columns=3,
            name=f"Post-grasp: {t}",
        )
        for t in res.tasks
    ]
    overview = rrb.Horizontal(
        rrb.Spatial2DView(origin=paths.PRIOR, name="Prior P(x), x_palm →, y_palm ↑"),
        rrb.Spatial2DView(origin=paths.POSTERIOR, name=f"P(x|z) of {example}"),
        rrb.TextDocumentView(origin=paths.POSTGRASP_TABLE, name="Post-grasp results"),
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
        rrb.TextDocumentView(origin=paths.ANNOTATIONS, name="Grasp"),
        _overview_tabs(),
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
