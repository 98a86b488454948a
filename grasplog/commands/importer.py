"""``grasplog import``: a real robot's recordings as grasplog sessions (``import ros2``).

A thin entry point over :func:`grasplog.analytics.interop.ros2_import.import_ros2`; the
module is ``importer`` because ``import`` is a Python keyword.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from grasplog.exits import EXIT_LEFT_OUT
from grasplog.options import out_option, progress_bar, quiet_option


@click.group("import")
def command() -> None:
    """Import a real robot's recordings as a grasplog session (no scene, no simulator)."""


@command.command("ros2")
@click.argument("bag", type=click.Path(path_type=Path))
@click.option(
    "--map",
    "map_path",
    required=True,
    type=click.Path(path_type=Path),
    help="TOML map: joint-state topic and joint names, grasp windows, outcomes, camera "
    "(see docs/interop.md).",
)
@out_option("Directory of the new session.", required=True, file_okay=False)
@quiet_option
def ros2(bag: Path, map_path: Path, out: Path, quiet: bool) -> None:
    """Import a ROS 2 bag (MCAP or sqlite3 storage) as the session --out.

    The joint stream is cut into grasps by the map's windows and labelled by its
    outcomes; grasps that cannot be imported (a gap, no label, a window the stream does
    not cover) are named one line each and the rest is imported.

    Exit status 3: done, but grasps were left out.
    """
    from grasplog.analytics.interop.bagmap import load_map
    from grasplog.analytics.interop.ros2_import import import_ros2

    bag_map = load_map(map_path)
    with progress_bar("importing", quiet=quiet) as bars:
        summary = import_ros2(bag, bag_map, out, progress=bars)
    for line in summary.problems:
        click.echo(f"note: {line}", err=True)
    left = summary.windows - summary.imported
    click.echo(
        f"{out}: {summary.imported} of {summary.windows} grasps imported from {bag} in "
        f"{summary.seconds:.1f} s (joints at {summary.source_rate:.1f} Hz, signature "
        f"grid {summary.rate:g} Hz)"
        + (f"; {left} left out, {len(summary.problems)} problem(s) above" if left else "")
        + (f"; {len(summary.problems)} note(s) above" if summary.problems and not left else "")
    )
    if left:
        sys.exit(EXIT_LEFT_OUT)
