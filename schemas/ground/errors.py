"""grasplog's exceptions: one base class, specific subclasses, messages that say what to do.

The CLI prints any :class:`GrasplogError` as a single line and exits non-zero; anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping


class GrasplogError(Exception):
    """Base class of errors caused by user input or data (not by bugs).

    The message says what is wrong and what to do; it never names a command-line flag. What
    fixes it may be given as settings, which :meth:`remedy` spells as settings here and the
    CLI as flags: ``add`` (setting -> value, all of them), ``use`` (setting -> value, one of
    them) and ``leave_out`` (settings to leave unset). A value ``True`` is a setting
    without a value (``resume=True``, the flag ``--resume``).
    """

    def __init__(
        self,
        message: str = "",
        *,
        add: Mapping[str, object] | None = None,
        use: Mapping[str, object] | None = None,
        leave_out: tuple[str, ...] = (),
    ) -> None:
        self.message = message
        self.add = dict(add or {})
        self.use = dict(use or {})
        self.leave_out = tuple(leave_out)
        super().__init__(message + self.remedy())

    def __reduce__(self):  # pickled across worker processes: keep the settings
        return _rebuild, (type(self), self.args, self.__dict__)

    def remedy(self, flag: Callable[[str], str] | None = None) -> str:
        """The fix as ``"; add ..."`` clauses (``""`` when none was given): with ``flag``
        (setting -> its flag) as flags, else as settings."""

        def spell(k: str, v: object) -> str:
            if flag is None:
                return f"{k}={v!r}"
            return flag(k) if v is True else f"{flag(k)} {v}"

        parts = []
        if self.add:
            given = [spell(k, v) for k, v in self.add.items()]
            parts.append(("set " + ", ".join(given)) if flag is None else "add " + " ".join(given))
        if self.use:
            parts.append(("set " if flag is None else "use ")
                         + " or ".join(spell(k, v) for k, v in self.use.items()))  # fmt: skip
        if self.leave_out and flag is None:
            parts.append(f"leave {' and '.join(self.leave_out)} unset")
        elif self.leave_out:
            parts.append(f"leave out {' and '.join(flag(k) for k in self.leave_out)}")
        return "".join(f"; {p}" for p in parts)


def _rebuild(cls, args, state):
    e = Exception.__new__(cls)
    e.args = args
    e.__dict__.update(state)
    return e


class SessionError(GrasplogError):
    """A session directory is missing, inconsistent, or cannot be written."""


class RecordingError(GrasplogError):
    """A grasp file is unreadable, truncated or not a grasplog recording."""


class SchemaVersionError(RecordingError):
    """A file was written with a schema version this grasplog does not read."""


class DataError(GrasplogError):
    """The data cannot support the computation (one class only, too few grasps...)."""


class ConfigError(GrasplogError):
    """A configuration value is out of range or inconsistent.

    ``option`` names the setting as the config dataclass spells it (``"grasps"``,
    ``"abort_cost"``); the message never mentions a command-line flag.  The CLI shows
    the error with the flag of that setting (``--grasps must be at least 1``), and the
    remedy (``add``, ``use``, ``leave_out``: :class:`GrasplogError`) in flags.
    """

    def __init__(
        self,
        option: str,
        problem: str,
        *,
        add: Mapping[str, object] | None = None,
        use: Mapping[str, object] | None = None,
        leave_out: tuple[str, ...] = (),
    ) -> None:
        self.option = option
        self.problem = problem
        super().__init__(f"{option} {problem}", add=add, use=use, leave_out=leave_out)


class ResumeError(ConfigError, SessionError):
    """Resuming a session or run with a setting other than the one it was made with."""
