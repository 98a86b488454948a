"""``grasplog recover``: salvage what damaged recordings still hold into valid MCAP files."""

from __future__ import annotations

from pathlib import Path

import click

from grasplog.options import out_option
from grasplog.schemas.ground.errors import GrasplogError


def _line(src: Path, salvage) -> str:
    kept = f"{len(salvage.messages)} messages kept"
    if not salvage.dropped:
        return f"{src.name}: {kept}, nothing dropped"
    line = f"{src.name}: {kept}; dropped: " + "; ".join(salvage.dropped)
    if salvage.unverified:
        line += " (left out by grasplog's reader; other MCAP tools can show it)"
    return line


@click.command("recover")
@click.argument("target", type=click.Path(path_type=Path))
@out_option("New file (or session directory).")
@click.option(
    "--in-place", is_flag=True, help="Replace the damaged files, keeping each in .damaged/."
)
def command(target, out, in_place) -> None:
    """Write a valid MCAP file holding every record of TARGET that can still be read.

    TARGET is a grasp or trial file, or a session: then every damaged grasp file is
    recovered (into a copy of the session at --out, or in place).  The original is never
    overwritten unless --in-place, which keeps it under .damaged/ beside it.  A grasp
    whose outcome was lost stays listed as damaged by 'grasplog info'.
    """
    from grasplog.schemas.recording.recover import recover_file, recover_session

    if out is not None and in_place:
        raise GrasplogError("give --out or --in-place, not both")
    if not target.is_dir():
        salvage = recover_file(target, out, in_place)
        click.echo(_line(target, salvage) + f" -> {target if in_place else out}")
        return
    n = 0
    for path, salvage in recover_session(target, out, in_place):
        click.echo(_line(path, salvage))
        n += 1
    where = target if in_place else out
    click.echo(f"{where}: {n} damaged grasp file(s) recovered")
