"""Per-grasp logging: the signature and p(t) series, frames, overlays, vision steps, plots.

The signature is Fig. 3 and p(t) with the cut-offs and rule (1) Fig. 4 of the abort
paper; the vision steps its Fig. 8.  Rows and timelines: docs/view.md.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import rerun as rr
from grasplog.analytics.view import grasp_plots as gp
from grasplog.analytics.view import paths
from grasplog.analytics.view.images import decode_rgb
from grasplog.analytics.view.shapes import xyzw
from grasplog.analytics.view.sources import SLOT_MARGIN, GraspView, ViewPlan
from grasplog.analytics.view.style import (
    ABORT_COLOUR,
    CUTOFF_COLOUR,
    P_COLOUR,
    TRUTH_COLOUR,
    VISION_COLOUR,
    channel_colours,
    channel_name,
)
from grasplog.analytics.view.timelines import at_event, event_indexes, indexes, trace_indexes
from grasplog.analytics.view.vision_steps import STEP_KEYS, VisionRun
from grasplog.schemas.recording.reader import GraspRecord


def _series(
    entity: str,
    per_grasp: list[tuple[GraspView, np.ndarray, np.ndarray]],
    rec: rr.RecordingStream | None,
) -> None:
    """Send scalar series for many grasps: (grasp, times (N,), values (N,) or (N, C)).

    One NaN row after each grasp breaks the lines between grasps.  C values per row make
    C series of one entity: one row id and one set of timestamps for all of them.
    """
    views, times, vals = [], [], []
    for view, t, v in per_grasp:
        if len(t) == 0:
            continue
        # break the line after the grasp, at the same time for every series of a grasp
        t_end = max(float(t[-1]), view.event_time) + min(0.05, SLOT_MARGIN / 2)
        v = np.asarray(v, dtype=float).reshape(len(t), -1)
        views.append(view)
        times.append(np.append(t, t_end))
        vals.append(np.vstack([v, np.full((1, v.shape[1]), np.nan)]))
    if not vals:
        return
    values = np.concatenate(vals)
    columns = rr.Scalars.columns(scalars=values.ravel())
    if values.shape[1] > 1:
        columns = columns.partition(np.full(len(values), values.shape[1]))
    rr.send_columns(entity, indexes=trace_indexes(views, times), columns=columns, recording=rec)


def log_series_styles(plan: ViewPlan, channels: list[str], rec) -> None:
    """Names, colours and line styles of every plotted series (static, once)."""
    rr.log(
        paths.SIGNATURE_SERIES,
        rr.SeriesLines(
            colors=channel_colours(channels),
            names=[channel_name(c) for c in channels],
            widths=[1.5] * len(channels),
        ),
        static=True,
        recording=rec,
    )
    if plan.has_probability:
        rr.log(
            paths.P_SERIES,
            rr.SeriesLines(colors=P_COLOUR, names="p(t) = P(success)", widths=2.0),
            rr.SeriesPoints(colors=P_COLOUR, names="p(t) = P(success)", marker_sizes=3.0),
            static=True,
            recording=rec,
        )
        rr.log(
            paths.CUTOFF_SERIES,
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
            paths.ABORT_SERIES,
            rr.SeriesPoints(
                colors=ABORT_COLOUR, names="abort (rule 1)", markers="Cross", marker_sizes=9.0
            ),
            static=True,
            recording=rec,
        )


def log_signature(views: list[GraspView], rec) -> None:
    """Motor and finger encoders over the whole grasp, one series per channel (abort paper, Fig. 3)."""
    _series(
        paths.SIGNATURE_SERIES,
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
            "t": [x.t for x in d],
            "p": [x.probability for x in d],
            "cutoff": [x.cutoff for x in d],
            "aborted": [bool(x.abort) and view.record.aborted_at is not None for x in d],
        }
    )


def replay_rows(views: list[GraspView], plan: ViewPlan) -> dict[int, pl.DataFrame]:
    """replay's offline p(t) rows of these grasps (``probabilities.parquet``), per grasp id."""
    if plan.probabilities is None:
        return {}
    ids = [v.grasp_id for v in views]
    rows = plan.probabilities.filter(pl.col("grasp_id").is_in(ids))
    parts = rows.partition_by("grasp_id", as_dict=True, maintain_order=True)
    return {int(k[0]): df for k, df in parts.items()}


def log_probability(
    views: list[GraspView], replay: dict[int, pl.DataFrame], rec
) -> dict[int, pl.DataFrame]:
    """p(t) at the abort points, the cut-off pi(t), and the abort decision (abort paper, Fig. 4).

    A live attempt shows the p_i it saw and where it was aborted (its own decisions);
    a recorded grasp shows replay's offline p_i (``replay``, from :func:`replay_rows`).
    Returns the rows per grasp id."""
    live = {v.grasp_id: _live_rows(v) for v in views if v.record.decisions}
    if not replay and not live:
        return {}
    by_id = {**replay, **live}
    have = [(v, by_id[v.grasp_id]) for v in views if v.grasp_id in by_id]
    _series(paths.P_SERIES, [(v, d["t"].to_numpy(), d["p"].to_numpy()) for v, d in have], rec)
    _series(
        paths.CUTOFF_SERIES,
        [(v, *_cutoff_steps(d)) for v, d in have],
        rec,
    )
    aborts = [(v, d.filter(pl.col("aborted")).head(1)) for v, d in have]
    aborts = [(v, a) for v, a in aborts if a.height]
    if aborts:
        t = np.array([a["t"][0] for _, a in aborts], dtype=float)
        rr.send_columns(
            paths.ABORT_SERIES,
            indexes=indexes(
                np.array([v.grasp_id for v, _ in aborts]),
                t,
                np.array([v.start for v, _ in aborts]) + t,
            ),
            columns=rr.Scalars.columns(scalars=np.array([a["p"][0] for _, a in aborts])),
            recording=rec,
        )
    return by_id


def log_frames(views: list[GraspView], rec, single: bool = False) -> None:
    """The palm-camera frames, as the JPEG bytes that were recorded (one chunk per batch)."""
    have = [v for v in views if v.record.image_jpeg]
    for v in views:
        if not v.record.image_jpeg:  # do not leave the previous grasp's frame on screen
            at_event(v, rec, single)
            rr.log(paths.FRAME, rr.Clear(recursive=False), recording=rec)
    if not have:
        return
    rr.send_columns(
        paths.FRAME,
        indexes=event_indexes(have, single),
        columns=rr.EncodedImage.columns(
            blob=[v.record.image_jpeg for v in have], media_type=["image/jpeg"] * len(have)
        ),
        recording=rec,
    )


def log_camera(first: GraspRecord, rec) -> None:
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
        paths.CAMERA,
        rr.Transform3D(translation=pose[:3], quaternion=xyzw(pose[3:])),
        rr.Pinhole(image_from_camera=first.camera_k, resolution=[width, height]),
        static=True,
        recording=rec,
    )
    # what the overlay colours mean, in the frame's top left corner
    rr.log(
        paths.FRAME_LEGEND,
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
            paths.CALIBRATION,
            rr.EncodedImage(contents=first.calibration_jpeg, media_type="image/jpeg"),
            static=True,
            recording=rec,
        )


def _log_strips(
    entity: str, segments_px: list, colour, radius: float, name: str, order: float, rec
):
    """Marker segments (pixels) as labelled strips; an empty row clears the previous grasp's."""
    rr.log(
        entity,
        rr.LineStrips2D(
            [np.asarray(seg, dtype=np.float32).reshape(-1, 2) for seg in segments_px],
            colors=colour,
            radii=radius,
            labels=[f"{name} {i + 1}" for i in range(len(segments_px))],
            draw_order=order,
        ),
        recording=rec,
    )


def log_overlays(truth: list, vision: list | None, rec) -> None:
    """Marker overlays on the frame (truth; vision, when it ran or has results)."""
    _log_strips(paths.FRAME_TRUTH, truth, TRUTH_COLOUR, 2.0, "truth", 20.0, rec)
    if vision is not None:
        _log_strips(paths.FRAME_VISION, vision, VISION_COLOUR, 1.0, "vision", 21.0, rec)


def log_vision_steps(
    views: list[GraspView], runs: dict[int, VisionRun], rec, single: bool = False
) -> None:
    """The step images of a batch, one column chunk per step; failures are cleared."""
    for key in STEP_KEYS:
        have = [v for v in views if key in getattr(runs.get(v.grasp_id), "steps", {})]
        if have:
            rr.send_columns(
                paths.vision_step(key),
                indexes=event_indexes(have, single),
                columns=rr.EncodedImage.columns(
                    blob=[runs[v.grasp_id].steps[key] for v in have],
                    media_type=["image/jpeg"] * len(have),
                ),
                recording=rec,
            )
        for v in views:
            if v not in have:
                at_event(v, rec, single)
                rr.log(paths.vision_step(key), rr.Clear(recursive=False), recording=rec)


def log_grasp_plots(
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


def log_plot_axes(plan: ViewPlan, first: GraspRecord, rec) -> tuple[gp.PlotFrame, gp.PlotFrame]:
    """Static axes of the per-grasp plots; returns their frames (signature, p(t))."""
    T = float(first.grasp_duration)
    duration = max(T, plan.plot_seconds)
    sig = gp.signature_frame(duration, first.encoder_position)
    legend = list(
        zip(map(channel_name, first.channels), channel_colours(first.channels), strict=True)
    )
    gp.log_axes(paths.SIGNATURE_PLOT, sig, "encoder angle (rad)", None, rec, legend)
    prob = gp.PlotFrame(duration, 0.0, 1.0)
    if plan.has_probability:
        n = plan.abort_points or 1
        points = T * np.arange(1, n + 1) / n
        legend = [("p(t) = P(success)", P_COLOUR), ("π(t) cut-off", CUTOFF_COLOUR)]
        legend.append(("abort (rule 1)", ABORT_COLOUR))
        gp.log_axes(paths.PROBABILITY_PLOT, prob, "P(success)", points, rec, legend)
    return sig, prob


def log_annotation(text: str, rec) -> None:
    """The grasp's markdown (:func:`grasplog.analytics.view.annotations.annotation`)."""
    rr.log(paths.ANNOTATIONS, rr.TextDocument(text, media_type="text/markdown"), recording=rec)
