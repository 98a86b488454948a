"""The time base of grasp files: a recorded session start plus simulation time.

A grasp's messages are stamped (MCAP ``log_time`` / ``publish_time`` and every
``google.protobuf.Timestamp`` field) with ``origin + t``, where ``t`` is simulation time
from the start of the grasp and ``origin`` is the session's recorded start (``created``
in ``session.json``) plus ``GRASP_SPACING_S`` seconds per grasp id.  Viewers such as
Foxglove and Rerun then show the session's real date, grasps of a session follow one
another, and the content of a grasp given its seed is the same bit for bit but for that
origin.  The origin is in the file's metadata (``time_origin_ns``); readers subtract it.
A file without the key (written before this time base) has origin 0: its times are
simulation time already.
"""

from __future__ import annotations

from datetime import datetime

from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp

TIME_ORIGIN_KEY = "time_origin_ns"
GRASP_SPACING_S = 10  # seconds between the origins of consecutive grasp ids
_NS = 1_000_000_000


def session_origin_ns(session: dict) -> int:
    """The session's recorded start (``created``) in ns since the Unix epoch, or 0."""
    created = session.get("created")
    if not isinstance(created, str):
        return 0
    try:
        return int(datetime.strptime(created, "%Y-%m-%dT%H:%M:%S%z").timestamp()) * _NS
    except ValueError:
        return 0


def grasp_origin_ns(session: dict, grasp_id: int) -> int:
    """The time origin of grasp ``grasp_id``: session start + id x spacing (0 if unknown)."""
    base = session_origin_ns(session)
    return base + int(grasp_id) * GRASP_SPACING_S * _NS if base else 0


def origin_of(meta: dict | None) -> int:
    """The origin recorded in a file's metadata (0 for files without one)."""
    try:
        return int((meta or {}).get(TIME_ORIGIN_KEY, 0))
    except (TypeError, ValueError):
        return 0


def shift_timestamps(msg: Message, ns: int) -> None:
    """Add ``ns`` nanoseconds to every ``Timestamp`` field of ``msg``, nested ones too."""
    for field, value in msg.ListFields():
        if field.message_type is None:
            continue
        items = value if field.is_repeated else [value]
        for item in items:
            if isinstance(item, Timestamp):
                total = item.seconds * _NS + item.nanos + ns
                item.seconds, item.nanos = divmod(total, _NS)
            else:
                shift_timestamps(item, ns)
