"""Message definitions and the topic registry of grasplog's MCAP files.

``SCHEMA_VERSION`` ("major.minor") is written into every file and ``session.json``.
A minor bump only adds (a field, a topic, a metadata key) that older readers may
ignore; a major bump changes the layout or the meaning of something.  Readers refuse
a major version they do not know and read a newer minor one with a warning.

- 1 (written as "1"): the first layout.
- 2.0: the version is written as "major.minor"; otherwise as 1, which 2.x reads.
- 2.1: adds ``/task/decision`` (``grasplog.TaskDecision``) to live runs with a task.
"""

SCHEMA_VERSION = "2.1"
#: major versions this grasplog reads
READ_MAJORS = frozenset({1, 2})


def parse_schema_version(text) -> tuple[int, int]:
    """``(major, minor)`` of a schema version ("1", "2.0", 2); ValueError if malformed."""
    parts = str(text).strip().split(".")
    if len(parts) > 2 or not all(p.isdigit() for p in parts):
        raise ValueError(f"not a schema version: {text!r}")
    return int(parts[0]), int(parts[1]) if len(parts) == 2 else 0
