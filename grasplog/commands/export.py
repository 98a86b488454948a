"""``grasplog export``: grasp signatures and outcomes of sessions as parquet or CSV tables.

A thin entry point: it parses the options and calls :func:`grasplog.analytics.export.export_sessions`.
"""

from __future__ import annotations

import time
from pathlib import Path

import click

from grasplog.options import out_option, progress_bar, quiet_option


@click.command(name="export")
@click.argument("sessions", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["parquet", "csv", "ros2", "lerobot"]),
    default="parquet",
    show_default=True,
    help="Table format; or ros2 (a ROS 2 bag, MCAP storage) or lerobot (a LeRobot dataset, "
    "one episode per grasp).",
)
@out_option(
    "Directory for signatures.<format> and outcomes.<format>; with ros2 or lerobot, the new "
    "bag or dataset directory.",
    required=True,
    file_okay=False,
)
@quiet_option
def command(sessions: tuple[Path, ...], fmt: str, out: Path, quiet: bool) -> None:
    """Export the signature table (one row per grasp and sample) and the outcome table,
    or the sessions as a ROS 2 bag or a LeRobot dataset."""
    from grasplog.analytics.export import INTEROP_FORMATS, export_interop, export_sessions

    started = time.perf_counter()
    if fmt in INTEROP_FORMATS:
        with progress_bar("exporting", quiet=quiet) as bars:
            done = export_interop(sessions, out, fmt, progress=bars)
        click.echo(
            f"{out}: {done.grasps} grasps as {done.what} in {time.perf_counter() - started:.1f} s"
            + (
                f"; {len(done.skipped)} file(s) left out (unreadable or aborted)"
                if done.skipped
                else ""
            )
        )
        return
    with progress_bar("exporting", quiet=quiet) as bars:
        summary = export_sessions(sessions, out, fmt, progress=bars)
    msg = (
        f"{out}: {summary.grasps} grasps ({summary.rows} signature rows) in "
        f"{time.perf_counter() - started:.1f} s: {summary.signatures.name}, {summary.outcomes.name}"
    )
    if summary.skipped:
        msg += f"; {len(summary.skipped)} file(s) left out (unreadable or aborted)"
    click.echo(msg)
