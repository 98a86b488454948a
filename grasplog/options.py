"""What several commands share: their click options (one definition each), the parsing
of list-valued options, the progress bar, and the defaults read from config dataclasses.

Importing this module imports click and the light config modules only (no numpy):
``grasplog --help`` stays light.
"""

from __future__ import annotations

import dataclasses
from contextlib import contextmanager
from pathlib import Path

import click

from grasplog.analytics.postgrasp.config import LABELS, EvalConfig
from grasplog.replay.config import ReplayConfig
from grasplog.schemas.ground.errors import GrasplogError
from grasplog.schemas.ground.pool import BACKENDS

#: more grasp ids than any session holds (a guard against typos such as 0-10000000000)
MAX_GRASP_IDS = 10_000_000


# -- defaults of the config dataclasses ---------------------------------------------------


def default_of(config: type, name: str):
    """The default of field ``name`` of the dataclass ``config`` (the one home of a default).

    Use it only with dataclasses in light modules: a ``--help`` must not import the
    simulator or the learning libraries to show a default.
    """
    for f in dataclasses.fields(config):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            raise TypeError(f"{config.__name__}.{name} has no default")
    raise TypeError(f"{config.__name__} has no field {name!r}")


def config_option(flag: str, config: type, name: str, help: str, *, dest: str = "", **kw):
    """A click option whose default is field ``name`` of the dataclass ``config``, shown in
    ``--help`` (``dest``: the parameter's name when not the flag's; ``kw``: click's, such
    as ``type``)."""
    names = (flag, dest) if dest else (flag,)
    return click.option(
        *names, default=default_of(config, name), show_default=True, help=help, **kw
    )


# -- parsing ------------------------------------------------------------------------------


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


def parse_numbers(text: str, flag: str, kind: type = float, example: str = "0.5,0.25,0.25"):
    """``"1,2,4"`` -> ``(1, 2, 4)``; a one-line error naming ``flag`` otherwise."""
    try:
        return tuple(kind(v) for v in text.split(",") if v.strip())
    except ValueError as e:
        what = "integers" if kind is int else "numbers"
        raise GrasplogError(f"{flag}: expected {what} like {example} (got {text!r})") from e


# -- options ------------------------------------------------------------------------------


def workers_option(f=None, *, default=0, help="Worker processes; 0 = one per core."):
    """``--workers/-j``: worker processes, 0 = one per core."""

    def decorate(f):
        return click.option(
            "--workers",
            "-j",
            type=click.IntRange(0, 1024),
            default=default,
            show_default=default is not None,
            help=help,
        )(f)

    return decorate(f) if f is not None else decorate


def backend_options(f):
    """``--backend local|ray`` and ``--address``: where the worker tasks run."""
    f = click.option(
        "--address",
        default=None,
        metavar="ADDR",
        help="--backend ray: the Ray cluster to join (host:port or 'auto') "
        "[default: a Ray instance on this machine].",
    )(f)
    where = (
        "Where worker tasks run: a local process pool, or a Ray cluster "
        "(pip install 'grasplog[ray]')."
    )
    backend = config_option(
        "--backend", ReplayConfig, "backend", where, type=click.Choice(BACKENDS)
    )
    return backend(f)


def ray_pool(backend: str, workers: int, address: str | None):
    """The pool of ``--backend ray`` (or a checked ``--address``); None: the library's own."""
    if backend == "ray" or address:
        from grasplog.schemas.ground.pool import make_backend

        return make_backend(backend, workers, address)
    return None


def quiet_option(f):
    """``--quiet/-q``: no progress bar."""
    return click.option("--quiet", "-q", is_flag=True, help="No progress bar.")(f)


def seed_option(help: str | None = None, default: int | None = 0):
    """``--seed``: the seed of what the command draws (``help`` says what that is)."""
    return click.option(
        "--seed", type=int, default=default, show_default=default is not None, help=help
    )


def out_option(help: str, *, short: bool = True, required: bool = False, **path):
    """``--out/-o``: where the command writes (``path``: click.Path's file_okay/dir_okay)."""
    names = ("--out", "-o") if short else ("--out",)
    return click.option(
        *names, type=click.Path(path_type=Path, **path), required=required, help=help
    )


def grasp_ids_option(dest: str, help: str, *, short: bool = False, required: bool = False):
    """``--grasp`` (repeatable): grasp ids or ranges, parsed by :func:`parse_grasp_ids`."""
    names = ("--grasp", "-g") if short else ("--grasp",)
    return click.option(*names, dest, multiple=True, required=required, metavar="ID", help=help)


def abort_points_option(help: str, *, many: bool = False):
    """``--abort-points``: the n of the abort models -- one n, or (``many``) a list of n."""
    if many:
        default = ",".join(map(str, default_of(ReplayConfig, "abort_points")))
        return click.option("--abort-points", default=default, show_default=True, help=help)
    return click.option("--abort-points", type=int, default=None, metavar="N", help=help)


def bootstrap_option(help: str):
    """``--bootstrap``: resamples of the bootstrap confidence intervals."""
    return config_option("--bootstrap", ReplayConfig, "bootstrap", help, type=int)


def threshold_option(help: str = "Abort below.", flag: str = "--threshold"):
    """``--threshold``: abort the task below this Eq. 3 success probability (post-grasp
    paper); ``flag``: another name for it."""
    return config_option(flag, EvalConfig, "threshold", help, type=float)


class _LabelChoice(click.Choice):
    """:data:`LABELS`, plus old spellings accepted without being listed."""

    def __init__(self, aliases: dict[str, str]):
        super().__init__(list(LABELS))
        self.aliases = aliases

    def convert(self, value, param, ctx):
        return super().convert(self.aliases.get(value, value), param, ctx)


def labels_option(help: str, aliases: dict[str, str] | None = None):
    """``--labels truth|vision``: where a grasp's label comes from (``aliases``: old words)."""
    return config_option("--labels", EvalConfig, "labels", help, type=_LabelChoice(aliases or {}))


# -- the progress bar ---------------------------------------------------------------------


class Bars:
    """The progress callback of :mod:`grasplog.schemas.ground.progress`, drawn as one row per stage.

    ``bars(done, total, stage="")`` moves the row of ``stage`` (created on first use,
    labelled by ``stage``, or by the command's label for ``""``); :meth:`note` sets the
    text shown after the count of the command's row (stage ``""``).
    """

    def __init__(self, progress, label: str, stages: dict[str, str] | None = None) -> None:
        self._progress = progress
        self._labels = {"": label, **(stages or {})}
        self._rows: dict[str, int] = {}
        self.started = False

    def _row(self, stage: str, total) -> int:
        if not self.started:  # drawn from the first report on: an error before shows none
            self._progress.start()
            self.started = True
        if stage not in self._rows:
            label = self._labels.get(stage, stage)
            self._rows[stage] = self._progress.add_task(label, total=total, note="")
        return self._rows[stage]

    def __call__(self, done, total=None, stage: str = "") -> None:
        self._progress.update(self._row(stage, total), completed=done, total=total)

    def note(self, text: str) -> None:
        self._progress.update(self._row("", None), note=text)

    def stop(self) -> None:
        """Take the bar off the terminal before printing results under it."""
        self._progress.stop()


@contextmanager
def progress_bar(
    label: str,
    *,
    quiet: bool = False,
    keep: bool = False,
    width: int = 0,
    stages: dict[str, str] | None = None,
):
    """The progress bar of every long-running command, on stderr; yields :class:`Bars`.

    ``label`` names the row of stage ``""``; ``stages`` the rows of named stages (a stage
    not in it is shown by its name).  ``quiet``: draw nothing; ``keep``: leave the last
    state on screen, also when stderr is not a terminal (else the bar is removed when
    done, and not drawn off a terminal); ``width``: pad the labels to this. Nothing is
    drawn until the first report, so an error raised before it is the only output.
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (
        TextColumn(f"[bold]{{task.description:<{width}}}[/]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[note]}"),
        TimeElapsedColumn(),
    )
    console = Console(stderr=True)
    # off a terminal a bar that is removed when done would leave only a blank line
    off = quiet or (not keep and not console.is_terminal)
    bars = Bars(Progress(*columns, console=console, disable=off, transient=not keep), label, stages)
    try:
        yield bars
    finally:
        if bars.started:
            bars.stop()
