"""``grasplog report``: a session and its derived results as one self-contained HTML page.

A thin entry point: it parses the options and calls :func:`grasplog.api.report`.
"""

from __future__ import annotations

import time
import webbrowser
from pathlib import Path

import click

from grasplog.options import out_option, progress_bar, quiet_option


@click.command(name="report")
@click.argument("session", type=click.Path(path_type=Path))
@out_option("HTML file to write [default: SESSION/derived/report.html].", dir_okay=False)
@click.option("--open", "open_browser", is_flag=True, help="Open the report in a web browser.")
@click.option(
    "--figures",
    type=click.Path(path_type=Path),
    default=None,
    help="Also write each figure as a PNG into this directory (fans.png, table1.png, ...).",
)
@quiet_option
def command(
    session: Path, out: Path | None, open_browser: bool, figures: Path | None, quiet: bool
) -> None:
    """Write an HTML report of SESSION: outcomes, Table I, p(t), vision, post-grasp."""
    from grasplog.api import report

    started = time.perf_counter()
    with progress_bar("reading grasps", quiet=quiet) as bars:
        done = report(session, out, progress=bars, figures=figures)
    seconds = time.perf_counter() - started
    path = done.path
    click.echo(
        f"{path}: report of {done.grasps} grasps in {seconds:.1f} s "
        f"({path.stat().st_size / 1e6:.1f} MB)"
    )
    for m in done.missing:
        click.echo(f"  not shown: {m.section} ({m.why}); run '{m.command}'")
    if open_browser and not webbrowser.open(path.resolve().as_uri()):
        click.echo("  no web browser found here; open the file by hand", err=True)
