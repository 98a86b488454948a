"""``grasplog export``: grasp signatures and outcomes of sessions as parquet or CSV tables.

A thin entry point: it parses the options and calls :func:`analytics.export.export_sessions`.
"""

from __future__ import annotations

import time
from pathlib import Path

import click


@click.command(name="export")
@click.argument("sessions", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["parquet", "csv"]),
    default="parquet",
    show_default=True,
    help="Table format.",
)
@click.option(
    "--out",
    "-o",
    type=click.Path(path_type=Path, file_okay=False),
    required=True,
    help="Directory for signatures.<format> and outcomes.<format>.",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(sessions: tuple[Path, ...], fmt: str, out: Path, quiet: bool) -> None:
    """Export the signature table (one row per grasp and sample) and the outcome table."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from analytics.export import export_sessions

    started = time.perf_counter()
    columns = (TextColumn("[bold]exporting[/]"), BarColumn(), MofNCompleteColumn())
    with Progress(*columns, console=Console(stderr=True), disable=quiet, transient=True) as bar:
        task = bar.add_task("export", total=None)
        summary = export_sessions(
            sessions,
            out,
            fmt,
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )
    msg = (
        f"{out}: {summary.grasps} grasps ({summary.rows} signature rows) in "
        f"{time.perf_counter() - started:.1f} s: {summary.signatures.name}, {summary.outcomes.name}"
    )
    if summary.skipped:
        msg += f"; {len(summary.skipped)} file(s) left out (unreadable or aborted)"
    click.echo(msg)
