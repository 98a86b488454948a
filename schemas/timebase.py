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

import functools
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
    """Add ``ns`` nanoseconds to every ``Timestamp`` field of ``msg``, nested ones too.

    Only the fields whose type can hold a ``Timestamp`` are visited (a pose's vectors,
    a joint's readings are not), so shifting a message costs little beside writing it."""
    for field in _stamped_fields(msg.DESCRIPTOR):
        if field.is_repeated:
            items = getattr(msg, field.name)
        elif msg.HasField(field.name):
            items = (getattr(msg, field.name),)
        else:
            continue
        for item in items:
            if isinstance(item, Timestamp):
                total = item.seconds * _NS + item.nanos + ns
                item.seconds, item.nanos = divmod(total, _NS)
            else:
                shift_timestamps(item, ns)


@functools.cache
def _stamped_fields(descriptor) -> tuple:
    """The message fields of ``descriptor`` that are, or can contain, a ``Timestamp``."""
    return tuple(
        f
        for f in descriptor.fields
        if f.message_type is not None and _can_hold_timestamp(f.message_type, frozenset())
    )


def _can_hold_timestamp(descriptor, seen: frozenset) -> bool:
    if descriptor.full_name == Timestamp.DESCRIPTOR.full_name:
        return True
    if descriptor.full_name in seen:  # a recursive message type
        return False
    seen = seen | {descriptor.full_name}
    return any(
        f.message_type is not None and _can_hold_timestamp(f.message_type, seen)
        for f in descriptor.fields
    )
