"""Message definitions and the topic registry of grasplog's MCAP files.

``SCHEMA_VERSION`` ("major.minor") is written into every file and ``session.json``.
A minor bump only adds (a field, a topic, a metadata key) that older readers may
ignore; a major bump changes the layout or the meaning of something.  Readers refuse
a major version they do not know and read a newer minor one with a warning.

- 1 (written as "1"): the first layout.
- 2.0: the version is written as "major.minor"; otherwise as 1, which 2.x reads.
- 2.1: adds ``/task/decision`` (``grasplog.TaskDecision``) to live runs with a task.
- 2.2: adds the metadata key ``machine`` (the CPU that simulated the file, see
  :mod:`grasplog.schemas.provenance`) to grasp and trial files, and ``machine`` to ``session.json``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from grasplog.schemas.ground.errors import RecordingError, SchemaVersionError

SCHEMA_VERSION = "2.2"
#: major versions this grasplog reads
READ_MAJORS = frozenset({1, 2})


def parse_schema_version(text) -> tuple[int, int]:
    """``(major, minor)`` of a schema version ("1", "2.0", 2); ValueError if malformed."""
    parts = str(text).strip().split(".")
    if len(parts) > 2 or not all(p.isdigit() for p in parts):
        raise ValueError(f"not a schema version: {text!r}")
    return int(parts[0]), int(parts[1]) if len(parts) == 2 else 0


def check_schema_version(path: Path, meta: dict) -> None:
    """Refuse a file without grasplog metadata or of a major schema version we do not read;
    a newer minor version is read, with a warning (its additions are ignored)."""
    version = meta.get("schema_version")
    if version is None:
        raise RecordingError(f"{path}: not a grasplog recording (no grasplog metadata)")
    check_version(path, version)


def check_version(where, version) -> tuple[int, int]:
    """``(major, minor)`` of a file's or session's schema version, checked (see above)."""
    try:
        major, minor = parse_schema_version(version)
    except ValueError as e:
        raise SchemaVersionError(f"{where}: unreadable schema version {version!r}") from e
    current = parse_schema_version(SCHEMA_VERSION)
    if major not in READ_MAJORS:
        raise SchemaVersionError(
            f"{where}: written with schema version {version}, but this grasplog reads "
            f"major version(s) {sorted(READ_MAJORS)}; "
            + (
                "upgrade grasplog to read it"
                if major > current[0]
                else "re-record it, or use the grasplog release that wrote it"
            )
        )
    if (major, minor) > current:
        warnings.warn(
            f"recordings of schema version {major}.{minor} are newer than this grasplog "
            f"({SCHEMA_VERSION}): read, but what version {major}.{minor} added is ignored",
            SchemaMinorWarning,
            stacklevel=2,
        )
    return major, minor


class SchemaMinorWarning(UserWarning):
    """A file of a newer minor schema version than this grasplog's was read."""
