"""grasplog's exceptions: one base class, specific subclasses, messages that say what to do.

The CLI prints any :class:`GrasplogError` as a single line and exits non-zero; anything
else is a bug and keeps its traceback.
"""

from __future__ import annotations


class GrasplogError(Exception):
    """Base class of errors caused by user input or data (not by bugs)."""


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
    the error with the flag of that setting (``--grasps must be at least 1``).
    """

    def __init__(self, option: str, problem: str) -> None:
        self.option = option
        self.problem = problem
        super().__init__(f"{option} {problem}")
