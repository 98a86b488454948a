"""Exit codes of the ``grasplog`` command, and the note for files left out.

- 0: done; 1: error (one line on stderr); 2: usage error; 130: interrupted.
- 3 (:data:`EXIT_LEFT_OUT`): done, with every usable grasp, but damaged files were left
  out (named by ``grasplog info``; ``grasplog recover`` salvages what they still hold).
  ``info`` itself lists damaged files and exits 0.
"""

from __future__ import annotations

import sys

import click

EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_LEFT_OUT = 3
EXIT_INTERRUPTED = 130

#: the epilog of every command that reads recordings
LEFT_OUT_HELP = (
    "Exit status 3: done, but damaged files were left out (see 'grasplog info'; "
    "'grasplog recover' salvages them)."
)


def left_out(damaged: list, where: str) -> None:
    """Print one note naming the damaged files left out, and exit with 3 if any."""
    if not damaged:
        return
    names = ", ".join(str(getattr(p, "name", p)) for p, _ in damaged[:3])
    more = f" and {len(damaged) - 3} more" if len(damaged) > 3 else ""
    first = damaged[0][1]
    click.echo(
        f"note: {len(damaged)} damaged file(s) left out of {where}: {names}{more} "
        f"({first}); see 'grasplog info', 'grasplog recover' salvages them",
        err=True,
    )
    sys.exit(EXIT_LEFT_OUT)


def took_over(stale: dict) -> None:
    """The note of a writer lock taken over from a process that is gone."""
    click.echo(
        f"note: took over the writer lock of pid {stale.get('pid')} on {stale.get('host')} "
        "(that process is gone)",
        err=True,
    )


def notes(lines: list[str]) -> None:
    """Print each of the library's one-line notes on stderr."""
    for line in lines:
        click.echo(f"note: {line}", err=True)
