"""The ``grasplog`` command: record, inspect and replay simulated grasps.

Thin entry points: each subcommand parses its options, builds a config and calls the
package that does the work.  Any :class:`~schemas.ground.errors.GrasplogError` and any usage
error is printed as one line on stderr with a non-zero exit.
"""

from __future__ import annotations

import errno
import os
import sys
import warnings
from pathlib import Path

import click

from grasplog.options import backend_options, workers_option
from schemas.ground.errors import GrasplogError

EXIT_USAGE = 2
EXIT_ERROR = 1
MAX_GRASPS = 1_000_000  # per session
MAX_MARKERS = 60  # 100 no longer settle in the 20 cm bin


def _fail(message: str, code: int = EXIT_ERROR) -> None:
    click.echo(f"grasplog: error: {message}", err=True)
    sys.exit(code)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="grasplog")
def cli() -> None:
    """Record simulated bin-picking grasps as MCAP, replay them offline, inspect them."""


def _took_over(stale: dict) -> None:
    click.echo(
        f"note: took over the writer lock of pid {stale.get('pid')} on {stale.get('host')} "
        "(that process is gone)",
        err=True,
    )


@cli.command()
@click.option(
    "--grasps", "-n", type=int, default=None, help="Grasps in the session [default: 200]."
)
@click.option("--seed", type=int, default=None, help="Session seed [default: 0].")
@click.option(
    "--out", "-o", type=click.Path(path_type=Path), required=True, help="Session directory."
)
@workers_option
@backend_options
@click.option("--resume", is_flag=True, help="Continue an interrupted session in --out.")
@click.option("--markers", type=int, default=None, help="Markers in the bin [default: 30].")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def record(grasps, seed, out, workers, backend, address, resume, markers, quiet) -> None:
    """Record a session of simulated grasps, one MCAP file per grasp."""
    from recorder.pool import make_backend
    from recorder.scene import SceneParams
    from recorder.session import RecordConfig, prepare_session, record_session
    from schemas.recording.layout import load_session
    from schemas.recording.lock import writer_lock

    if resume and (out / "session.json").exists():
        session = load_session(out)
        scene = SceneParams.from_dict(session["scene"])
        if markers is not None and markers != scene.n_markers:
            _fail("--resume continues a session as it was recorded; leave out --markers")
        seed = session["seed"] if seed is None else seed
        grasps = session["grasps"] if grasps is None else grasps
    else:
        if markers is not None and markers > MAX_MARKERS:
            _fail(f"--markers: the bin holds at most {MAX_MARKERS} markers (got {markers})")
        try:
            scene = SceneParams() if markers is None else SceneParams(n_markers=markers)
        except ValueError as e:
            _fail(f"--markers: {e}")
    if grasps is not None and grasps > MAX_GRASPS:
        _fail(f"--grasps: at most {MAX_GRASPS} per session (got {grasps}); record several")
    cfg = RecordConfig(
        out=out,
        grasps=200 if grasps is None else grasps,
        seed=0 if seed is None else seed,
        workers=workers,
        scene=scene,
    )
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("[bold]recording[/]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TimeRemainingColumn(),
    )
    pool = make_backend(backend, cfg.n_workers if backend == "local" else workers, address)
    with writer_lock(out, "record") as stale:
        if stale:
            _took_over(stale)
        session = prepare_session(cfg, resume)  # errors before the progress bar appears
        hist = [0, 0, 0]
        with Progress(*columns, disable=quiet, transient=False) as bar:
            task = bar.add_task("record", total=cfg.grasps, rate="")

            def progress(done: int, total: int, n_held: int) -> None:
                hist[min(n_held, 2)] += 1
                n = sum(hist)
                bar.update(
                    task,
                    completed=done,
                    total=total,
                    rate=f"success {hist[1] / n:.2f} (0: {hist[0]}, 1: {hist[1]}, 2+: {hist[2]})",
                )

            bar.update(task, completed=0)
            summary = record_session(
                cfg, resume=resume, progress=progress, session=session, backend=pool
            )
    s = summary["session"]
    msg = f"{out}: {summary['recorded']} grasps recorded"
    if summary["skipped"]:
        msg += f", {summary['skipped']} already there"
    if summary["partials"]:
        msg += f", {summary['partials']} interrupted writes discarded"
    if summary.get("seconds"):
        msg += f" in {summary['seconds']:.1f} s ({summary['recorded'] / summary['seconds']:.2f} grasps/s)"
    click.echo(msg + f" [session {s['session_id']}, seed {s['seed']}]")


@cli.command()
@click.argument("session", type=click.Path(path_type=Path))
@click.option(
    "--auc", is_flag=True, help="Also: held-out AUC of logistic regression on signature prefixes."
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def info(session, auc, as_json) -> None:
    """Summarise a recorded session: outcomes, success rate, topics, sizes, damaged files.

    Damaged files are listed with what is wrong; the exit status stays 0.
    """
    from analytics.info import info_json, render_info, session_info_with_progress

    summary = session_info_with_progress(session)
    if as_json:
        click.echo(info_json(summary))
        return
    click.echo(render_info(summary))
    if auc:
        from analytics.realism import auc_over_time
        from schemas.recording.reader import read_session

        data = read_session(session)
        for quadratic in (False, True):
            scores = auc_over_time(data.signature, data.success, quadratic=quadratic)
            kind = "angles and squared angles" if quadratic else "encoder angles"
            click.echo(
                f"signature AUC, logistic regression on {kind} (5-fold held-out), first "
                + ", ".join(f"{int(100 * f)}%: {a:.3f}" for f, a in scores.items())
            )


def _register_commands() -> None:
    import importlib
    import pkgutil

    from grasplog import commands

    for mod in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"grasplog.commands.{mod.name}")
        cli.add_command(module.command)


_register_commands()


#: errors of the disk or the file system the user chose, not of grasplog
_FULL = "free some space (nothing incomplete was kept)"
_DENIED = "give an --out you can write to"
_IN_THE_WAY = "a file is in the way: give another --out"
_WRITE_ERRNOS = {
    errno.ENOSPC: _FULL,
    errno.EDQUOT: _FULL,
    errno.EFBIG: "the file-size limit was hit (ulimit -f); nothing incomplete was kept",
    errno.EROFS: _DENIED,
    errno.EACCES: _DENIED,
    errno.EPERM: _DENIED,
    errno.ENOTDIR: _IN_THE_WAY,
    errno.EEXIST: _IN_THE_WAY,
    errno.EISDIR: _IN_THE_WAY,
}


def _resume_hint(argv: list[str]) -> str:
    """What continues the interrupted command, if anything does."""
    command = next((a for a in argv if not a.startswith("-")), "")
    return {
        "record": "; 'grasplog record --out DIR --resume' continues the recording",
        "run": "; 'grasplog run ... --resume' continues the run",
        "postgrasp": "; the same command again re-uses every trial already recorded",
    }.get(command, "")


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    click.echo(f"grasplog: warning: {message}", err=True)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: one-line errors, no tracebacks for user mistakes."""
    warnings.showwarning = _show_warning
    try:
        cli.main(args=argv, prog_name="grasplog", standalone_mode=False)
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)
    except click.UsageError as e:
        hint = (
            f" (see 'grasplog {e.ctx.command_path.split(' ', 1)[1]} --help')"
            if (e.ctx and " " in e.ctx.command_path)
            else " (see 'grasplog --help')"
        )
        _fail(e.format_message() + hint, EXIT_USAGE)
    except (click.Abort, KeyboardInterrupt):
        _fail("interrupted" + _resume_hint(sys.argv[1:] if argv is None else argv), 130)
    except GrasplogError as e:
        _fail(str(e))
    except OSError as e:
        if e.errno not in _WRITE_ERRNOS:
            raise  # not the user's disk or permissions: a bug, keep the traceback
        where = f"{e.filename}: " if e.filename else ""
        _fail(f"cannot write {where}{e.strerror or os.strerror(e.errno)}; {_WRITE_ERRNOS[e.errno]}")
    except click.ClickException as e:
        _fail(e.format_message())
    except BrokenPipeError:
        sys.exit(EXIT_ERROR)


if __name__ == "__main__":
    main()
