"""The one progress callback of grasplog's long-running library functions.

A function that takes ``progress`` calls it as ``progress(done, total, stage)``:
``done`` of ``total`` items of its current ``stage`` (a short name such as
``"read grasps"``; ``""`` when there is one stage).  The CLI renders it as a progress
bar (:func:`grasplog.options.progress_bar`); library code never draws anything.
"""

from __future__ import annotations

from typing import Protocol


class Progress(Protocol):
    def __call__(self, done: int, total: int, stage: str = "") -> None: ...


def report(progress: Progress | None, done: int, total: int, stage: str = "") -> None:
    """Call ``progress`` if there is one."""
    if progress is not None:
        progress(done, total, stage)


def in_stage(progress: Progress | None, stage: str) -> Progress | None:
    """``progress`` as the callback of a call whose whole work is ``stage`` of the caller's:
    whatever stage the callee names, it is reported as ``stage``."""
    if progress is None:
        return None
    return lambda done, total, _stage="": progress(done, total, stage)
