"""The ``grasplog`` command: record, inspect and replay simulated grasps.

Each subcommand lives in its own module under :mod:`grasplog.commands` (registered here
automatically) and imports the library it wires only when it runs, so ``--help`` stays
light.  Any :class:`~grasplog.schemas.ground.errors.GrasplogError` and any usage error is printed
as one line on stderr with a non-zero exit; a
:class:`~grasplog.schemas.ground.errors.ConfigError` is shown with the flag of its setting.
"""

from __future__ import annotations

import errno
import os
import sys
import warnings

import click

from grasplog.exits import EXIT_ERROR, EXIT_INTERRUPTED, EXIT_USAGE
from grasplog.schemas.ground.errors import ConfigError, GrasplogError

#: settings of the config dataclasses whose flag is not ``--`` + the name with dashes
FLAG_OF = {
    "n_markers": "markers",
    "n_sensing": "sensing",
    "n_trials": "trials",
    "n_validation": "validation",
    "max_gp_samples": "gp-samples",
    "eps_half_width": "eps",
    "grid_shape": "grid",
}


def _fail(message: str, code: int = EXIT_ERROR) -> None:
    click.echo(f"grasplog: error: {message}", err=True)
    sys.exit(code)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="grasplog")
def cli() -> None:
    """Record simulated bin-picking grasps as MCAP, replay them offline, inspect them."""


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


def resume_hint(argv: list[str]) -> str:
    """What continues the interrupted command, if anything does."""
    command = next((a for a in argv if not a.startswith("-")), "")
    return {
        "record": "; 'grasplog record --out DIR --resume' continues the recording",
        "run": "; 'grasplog run ... --resume' continues the run",
        "postgrasp": "; the same command again re-uses every trial already recorded",
        "study": "; the same command again continues the study (finished trials are kept)",
    }.get(command, "")


def config_message(e: ConfigError) -> str:
    """A setting out of range, named by its flag: ``--grasps must be at least 1 (got 0)``."""
    return f"{flag_of(e.option)} {e.problem}{e.remedy(flag_of)}"


def flag_of(setting: str) -> str:
    """The command-line flag of a config setting: ``n_markers`` is ``--markers``."""
    return "--" + FLAG_OF.get(setting, setting.replace("_", "-"))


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
        hint = resume_hint(sys.argv[1:] if argv is None else argv)
        _fail("interrupted" + hint, EXIT_INTERRUPTED)
    except ConfigError as e:
        _fail(config_message(e))
    except GrasplogError as e:
        _fail(e.message + e.remedy(flag_of))  # the remedy spelt as flags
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
