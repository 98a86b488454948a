"""``grasplog report``: a session and its derived results as one self-contained HTML page.

A thin entry point: it parses the options and calls :func:`analytics.report.page.write_report`.
"""

from __future__ import annotations

import time
import webbrowser
from pathlib import Path

import click

from schemas.ground.errors import GrasplogError


@click.command(name="report")
@click.argument("session", type=click.Path(path_type=Path))
@click.option(
    "--out",
    "-o",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="HTML file to write [default: SESSION/derived/report.html].",
)
@click.option("--open", "open_browser", is_flag=True, help="Open the report in a web browser.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(session: Path, out: Path | None, open_browser: bool, quiet: bool) -> None:
    """Write an HTML report of SESSION: outcomes, Table I, p(t), vision, post-grasp."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from analytics.report.page import write_report

    if out is not None and out.suffix.lower() not in (".html", ".htm"):
        raise GrasplogError(f"--out writes an HTML page: name it *.html (got {out})")
    started = time.perf_counter()
    console = Console(stderr=True)
    columns = (TextColumn("[bold]reading grasps[/]"), BarColumn(), MofNCompleteColumn())
    with Progress(*columns, console=console, disable=quiet, transient=True) as bar:
        task = bar.add_task("report", total=None)
        path, data = write_report(
            session, out, progress=lambda done, total: bar.update(task, completed=done, total=total)
        )
    seconds = time.perf_counter() - started
    click.echo(
        f"{path}: report of {len(data.outcomes)} grasps in {seconds:.1f} s "
        f"({path.stat().st_size / 1e6:.1f} MB)"
    )
    for m in data.missing:
        click.echo(f"  not shown: {m.section} ({m.why}); run '{m.command}'")
    if open_browser and not webbrowser.open(path.resolve().as_uri()):
        click.echo("  no web browser found here; open the file by hand", err=True)
