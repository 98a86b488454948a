"""Option parsing shared by several subcommands."""

from __future__ import annotations

from schemas.ground.errors import GrasplogError

#: more grasp ids than any session holds (a guard against typos such as 0-10000000000)
MAX_GRASP_IDS = 10_000_000


def parse_grasp_ids(values: tuple[str, ...]) -> tuple[int, ...] | None:
    """Grasp ids from ``--grasp`` values: ``12``, ``12,40``, ``10-20`` (inclusive)."""
    if not values:
        return None
    ids: set[int] = set()
    for value in values:
        for part in str(value).replace(",", " ").split():
            lo, sep, hi = part.partition("-")
            try:
                a, b = int(lo), int(hi) if sep else int(lo)
            except ValueError:
                raise GrasplogError(
                    f"--grasp takes grasp ids or ranges such as 12, 12,40 or 10-20 (got {part!r})"
                ) from None
            if a < 0 or b < a or b - a >= MAX_GRASP_IDS:
                raise GrasplogError(f"--grasp: {part!r} is not a valid grasp id or range")
            ids.update(range(a, b + 1))
    return tuple(sorted(ids))


def progress_bar(label_width: int = 12):
    """The progress bar every long-running command shows (rich, removed when done)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn(f"[bold]{{task.description:<{label_width}}}[/]"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        transient=True,
    )


def workers_option(f):
    """``--workers/-j``: worker processes, 0 = one per core."""
    import click

    return click.option(
        "--workers",
        "-j",
        type=click.IntRange(0, 1024),
        default=0,
        show_default=True,
        help="Worker processes; 0 = one per core.",
    )(f)


def backend_options(f):
    """``--backend local|ray`` and ``--address``: where the worker tasks run."""
    import click

    f = click.option(
        "--address",
        default=None,
        metavar="ADDR",
        help="--backend ray: the Ray cluster to join (host:port or 'auto') "
        "[default: a Ray instance on this machine].",
    )(f)
    return click.option(
        "--backend",
        type=click.Choice(["local", "ray"]),
        default="local",
        show_default=True,
        help="Where worker tasks run: a local process pool, or a Ray cluster "
        "(pip install 'grasplog[ray]').",
    )(f)
