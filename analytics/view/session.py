"""Log a recorded session, and what was derived from it, to Rerun (``grasplog view``).

:func:`log_session` logs one recording, :func:`log_parts` several files of a few grasps
each.  Timelines, entity paths and sizes: docs/view.md.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import polars as pl
import rerun as rr
from grasplog.analytics.view import grasp
from grasplog.analytics.view import grasp_plots as gp
from grasplog.analytics.view.annotations import annotation
from grasplog.analytics.view.blueprint import build_blueprint
from grasplog.analytics.view.overview import (
    log_histogram,
    log_outcome_styles,
    log_outcomes,
    log_summary,
    log_tau,
)
from grasplog.analytics.view.postgrasp import log_postgrasp
from grasplog.analytics.view.shapes import HandShape, truth_segments, vision_segments
from grasplog.analytics.view.sources import GraspView, ViewPlan, plan_view, read_views
from grasplog.analytics.view.style import channel_colours
from grasplog.analytics.view.timelines import at_event
from grasplog.analytics.view.vision_steps import VisionRunner
from grasplog.analytics.view.world import log_world, log_world_static
from grasplog.schemas.ground.errors import ConfigError, SessionError
from grasplog.schemas.ground.files import atomic_write
from grasplog.schemas.ground.geometry import marker_geometry
from grasplog.schemas.ground.progress import Progress, report

APP_ID = "grasplog"


@dataclass
class ViewSummary:
    """What :func:`log_session` logged."""

    grasps: list[int]  # grasp ids logged
    skipped: list[tuple[int, str]]  # grasp ids left out, with the reason
    notes: list[str]  # derived results or panels missing, and why
    slot: float  # seconds per grasp on session_time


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
    grasp.log_signature(views, rec)
    replay = grasp.replay_rows(views, plan)
    prob_rows = grasp.log_probability(views, replay, rec)
    grasp.log_frames(views, rec, single)
    runs = vision.run([v.record for v in views])
    if vision.pipeline is not None:
        grasp.log_vision_steps(views, runs, rec, single)
    marker = marker_geometry()
    colours = channel_colours(views[0].record.channels)
    for v in views:
        at_event(v, rec, single)
        grasp.log_grasp_plots(v, prob_rows.get(v.grasp_id), plan, frames, colours, rec)
        run = runs.get(v.grasp_id)
        if run is not None:
            drawn = run.lines_px
        elif plan.vision_table is not None:
            drawn = vision_segments(v.record, vision_rows.get(v.grasp_id), marker)
        else:
            drawn = [] if plan.pipeline is not None else None
        grasp.log_overlays(truth_segments(v.record, marker), drawn, rec)
        prob = replay.get(v.grasp_id)
        text = annotation(v, prob, plan.abort_points, vision_rows.get(v.grasp_id), run)
        grasp.log_annotation(text, rec)
    vision_counts = {g: int(r["count"]) for g, r in vision_rows.items()}
    vision_counts.update({g: r.count for g, r in runs.items() if g not in vision_counts})
    log_outcomes(views, vision_counts, counts, rec)
    if shape is not None:
        log_world(views, shape, rec)


def log_session(
    session_dir: Path,
    grasps: Iterable[int] | None = None,
    abort_points: int | None = None,
    *,
    recording: rr.RecordingStream | None = None,
    vision_steps: bool = True,
    world: bool = True,
    send_blueprint: bool = True,
    progress: Progress | None = None,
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
    send_blueprint : send :func:`~grasplog.analytics.view.blueprint.build_blueprint` as the layout.
    progress : called as ``progress(grasps done, grasps to do)``.
    plan : an already made :func:`~grasplog.analytics.view.sources.plan_view` of the same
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
    shape = log_world_static(rec) if plan.world else None
    frames = None
    for views in read_views(plan, summary.skipped):
        if frames is None:
            grasp.log_series_styles(plan, views[0].record.channels, rec)
            log_outcome_styles(rec)
            grasp.log_camera(views[0].record, rec)
            frames = grasp.log_plot_axes(plan, views[0].record, rec)
        _log_batch(views, plan, vision, vision_rows, counts, shape, rec, frames)
        summary.grasps += [v.grasp_id for v in views]
        report(progress, len(summary.grasps) + len(summary.skipped), len(plan.files))
    rr.reset_time(recording=rec)
    if not summary.grasps:
        raise SessionError(f"{plan.session_dir}: none of the selected grasp files is readable")
    if vision.failures:
        g, why = vision.failures[0]
        summary.notes.append(
            f"vision pipeline failed on {len(vision.failures)} grasp(s), e.g. grasp {g}: {why}"
        )
    log_histogram(counts, rec)
    if plan.tau_table is not None:
        log_tau(plan.tau_table, rec)
    if plan.postgrasp is not None:
        log_postgrasp(plan.postgrasp, rec)
    log_summary(plan, len(summary.skipped), summary.notes, counts, rec)
    return summary


def part_name(first: int, last: int) -> str:
    """File name of a ``--parts`` recording: ``grasp_000005.rrd`` or ``grasps_000000-000049.rrd``."""
    return f"grasp_{first:06d}.rrd" if first == last else f"grasps_{first:06d}-{last:06d}.rrd"


def _part_plan(plan: ViewPlan, files: list[tuple[int, Path]]) -> ViewPlan:
    """The plan of one part: its grasp files and their p(t) rows."""
    ids = [g for g, _ in files]
    probs = plan.probabilities
    if probs is not None:
        probs = probs.filter(pl.col("grasp_id").is_in(ids))
        probs = probs if probs.height else None
    return dataclasses.replace(plan, files=files, probabilities=probs, notes=[])


def log_parts(
    session_dir: Path,
    out_dir: Path,
    grasps: Iterable[int] | None = None,
    abort_points: int | None = None,
    *,
    part_size: int = 50,
    vision_steps: bool = True,
    world: bool = True,
    progress: Progress | None = None,
    plan: ViewPlan | None = None,
) -> tuple[ViewSummary, list[Path]]:
    """The session as several Rerun recordings of ``part_size`` grasps each, in ``out_dir``.

    A large session is never one long wait, and any part (or, with ``part_size`` 1, any
    grasp on its own clock ``grasp_time``, 0..T) opens alone.  The session's derived
    results are read once; each file is written atomically
    (:func:`grasplog.schemas.ground.files.atomic_write`).  Returns what was logged and the files
    written.

    Raises
    ------
    ConfigError
        ``part_size`` is below 1.
    """
    if part_size < 1:
        raise ConfigError("part_size", f"must be at least 1 (got {part_size})")
    plan = plan or plan_view(session_dir, grasps, abort_points, vision_steps, world)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    total = ViewSummary([], [], list(plan.notes), plan.slot)
    sid = plan.session.get("session_id", "")
    written = []
    for k in range(0, len(plan.files), part_size):
        sub = _part_plan(plan, plan.files[k : k + part_size])
        ids = [g for g, _ in sub.files]
        logged: list[ViewSummary] = []

        def write(tmp: Path, sub=sub, ids=ids, logged=logged) -> None:
            rec = rr.RecordingStream(APP_ID, recording_id=f"{sid}-{ids[0]}-{ids[-1]}")
            rec.save(str(tmp))
            try:
                logged.append(log_session(plan.session_dir, recording=rec, plan=sub))
                rec.flush()
            finally:
                rec.disconnect()

        try:
            final = atomic_write(out_dir / part_name(ids[0], ids[-1]), write)
        except SessionError as e:  # no file of this part is readable: note it, go on
            total.skipped += [(g, str(e)) for g in ids]
        else:
            (done,) = logged
            written.append(final)
            total.grasps += done.grasps
            total.skipped += done.skipped
            total.notes += [n for n in done.notes if n not in total.notes]
        report(progress, len(total.grasps) + len(total.skipped), len(plan.files))
    return total, written
