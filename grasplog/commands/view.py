"""``grasplog view``: open a session in the Rerun viewer, save it as .rrd, or serve it on the web.

A thin entry point: it parses the options, calls :func:`grasplog.analytics.view.run.run_view`
(which opens the sinks and logs the session) and prints what was shown.
"""

from __future__ import annotations

import time
from pathlib import Path

import click

from grasplog.analytics.view.run import ViewConfig
from grasplog.exits import LEFT_OUT_HELP, left_out
from grasplog.options import (
    abort_points_option,
    config_option,
    grasp_ids_option,
    parse_grasp_ids,
    progress_bar,
)

PORT = click.IntRange(1, 65535)


def _summary_line(cfg: ViewConfig, run) -> str:
    """``SESSION: N grasps logged in S s`` and what was written or skipped."""
    msg = f"{cfg.session}: {len(run.summary.grasps)} grasps logged in {run.seconds:.1f} s"
    if cfg.parts is not None:
        size = sum(f.stat().st_size for f in run.files) / 1e6
        msg += f"; wrote {len(run.files)} recording(s) to {cfg.parts} ({size:.1f} MB)"
    if run.summary.skipped:
        msg += f", {len(run.summary.skipped)} unreadable skipped"
    if cfg.save is not None:
        msg += f"; wrote {cfg.save} ({cfg.save.stat().st_size / 1e6:.1f} MB)"
    return msg


def _serve_forever() -> None:
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass


@click.command("view", epilog=LEFT_OUT_HELP)
@click.argument("session", type=click.Path(path_type=Path))
@click.argument("more_grasps", nargs=-1, metavar="")
@click.option(
    "--save",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Write the recording to FILE.rrd (open it later with 'rerun FILE.rrd').",
)
@grasp_ids_option(
    "grasp_specs", "Only these grasps: --grasp 12 40, --grasp 12,40 or --grasp 0-199."
)
@click.option(
    "--web",
    is_flag=True,
    help="Serve the web viewer instead, bound to 127.0.0.1 only (reach it from another "
    "machine through an SSH tunnel).",
)
@click.option(
    "--parts",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    metavar="DIR",
    help="Write the session as several recordings into DIR (grasps_000000-000049.rrd ...).",
)
@config_option(
    "--part-size",
    ViewConfig,
    "part_size",
    "Grasps per recording with --parts (1: one per grasp, on its own grasp_time).",
    type=int,
)
@abort_points_option("Show p(t) of the replay models with N abort points [default: the largest N].")
@config_option(
    "--vision-steps/--no-vision-steps",
    ViewConfig,
    "vision_steps",
    "Run the vision pipeline on the frames to show its step images.",
)
@click.option("--no-3d", "no_world", is_flag=True, help="Leave out the 3D hand and markers.")
@config_option("--web-port", ViewConfig, "web_port", "Web viewer port.", type=PORT)
@config_option("--grpc-port", ViewConfig, "grpc_port", "gRPC port.", type=PORT)
def command(
    session,
    more_grasps,
    save,
    grasp_specs,
    web,
    parts,
    part_size,
    abort_points,
    vision_steps,
    no_world,
    web_port,
    grpc_port,
) -> None:
    """Open SESSION in the Rerun viewer: signature, frames, vision steps, p(t), overview."""
    from grasplog.analytics.view.run import run_view

    if more_grasps and not grasp_specs:
        raise click.UsageError(f"unexpected argument(s) {' '.join(more_grasps)}")
    cfg = ViewConfig(
        session=session,
        save=save,
        web=web,
        grasps=parse_grasp_ids(tuple(grasp_specs) + tuple(more_grasps)),
        abort_points=abort_points,
        vision_steps=vision_steps,
        world=not no_world,
        web_port=web_port,
        grpc_port=grpc_port,
        parts=parts,
        part_size=part_size,
    )
    with progress_bar("logging") as progress:
        run = run_view(cfg, progress)
    click.echo(_summary_line(cfg, run))
    for note in run.summary.notes:
        click.echo(f"  note: {note}")
    if run.url:
        click.echo(f"web viewer: {run.url}  (Ctrl-C to stop)")
        _serve_forever()
    if cfg.parts is None:
        left_out(run.left_out(cfg.session), "the recording")
