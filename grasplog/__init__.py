"""grasplog: simulated bin-picking grasps recorded as MCAP, replayed offline for early
abort and retry (Rodriguez et al., *Abort and Retry in Grasping*), and the post-grasp
decision framework (Paolini et al.) on the same recordings.

The public API (`grasplog.api`, re-exported here)::

    import grasplog

    result = grasplog.record(grasplog.RecordConfig(out="sessions/s7", grasps=200, seed=7))
    session = grasplog.open_session("sessions/s7")
    session.outcomes()          # a polars frame, one row per grasp
    run = grasplog.replay_sessions(session, grasplog.ReplayConfig(abort_points=(1, 4, 16)))

The names in ``__all__`` are the public API; every other module is internal. Importing
``grasplog`` imports nothing heavy: each name is loaded when first used.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: public name -> the module that defines it
_EXPORTS = {
    "open_session": "grasplog.api",
    "Session": "grasplog.api",
    "record": "grasplog.api",
    "RecordResult": "grasplog.api",
    "replay_sessions": "grasplog.api",
    "ReplayRun": "grasplog.api",
    "apply_policy": "grasplog.api",
    "PolicyRun": "grasplog.api",
    "run": "grasplog.api",
    "LiveRun": "grasplog.api",
    "report": "grasplog.api",
    "ReportResult": "grasplog.api",
    "study": "grasplog.api",
    "StudyConfig": "grasplog.analytics.study.config",
    "RecordConfig": "grasplog.recorder.config",
    "SceneParams": "grasplog.recorder.config",
    "ReplayConfig": "grasplog.replay.config",
    "RunConfig": "grasplog.replay.config",
    "EvalConfig": "grasplog.analytics.postgrasp.config",
    "make_backend": "grasplog.schemas.ground.pool",
    "GrasplogError": "grasplog.schemas.ground.errors",
    "SessionError": "grasplog.schemas.ground.errors",
    "RecordingError": "grasplog.schemas.ground.errors",
    "SchemaVersionError": "grasplog.schemas.ground.errors",
    "DataError": "grasplog.schemas.ground.errors",
    "ConfigError": "grasplog.schemas.ground.errors",
}

__all__ = [
    "open_session",
    "Session",
    "record",
    "RecordResult",
    "replay_sessions",
    "ReplayRun",
    "apply_policy",
    "PolicyRun",
    "run",
    "LiveRun",
    "report",
    "ReportResult",
    "study",
    "StudyConfig",
    "RecordConfig",
    "SceneParams",
    "ReplayConfig",
    "RunConfig",
    "EvalConfig",
    "make_backend",
    "GrasplogError",
    "SessionError",
    "RecordingError",
    "SchemaVersionError",
    "DataError",
    "ConfigError",
    "__version__",
]


def __getattr__(name: str):
    if name == "__version__":
        from importlib.metadata import version

        return version("grasplog")
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'grasplog' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once loaded, a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # what type checkers and IDEs see (never imported at run time)
    from grasplog.analytics.postgrasp.config import EvalConfig
    from grasplog.analytics.study.config import StudyConfig
    from grasplog.api import (
        LiveRun,
        PolicyRun,
        RecordResult,
        ReplayRun,
        ReportResult,
        Session,
        apply_policy,
        open_session,
        record,
        replay_sessions,
        report,
        run,
        study,
    )
    from grasplog.recorder.config import RecordConfig, SceneParams
    from grasplog.replay.config import ReplayConfig, RunConfig
    from grasplog.schemas.ground.errors import (
        ConfigError,
        DataError,
        GrasplogError,
        RecordingError,
        SchemaVersionError,
        SessionError,
    )
    from grasplog.schemas.ground.pool import make_backend

    __version__: str
