"""What counts as damage in a recording, and the one streaming pass every reader makes.

Every grasplog file is read through :func:`stream_records`; any exception the MCAP
library or the codecs under it (zstandard, lz4, protobuf, struct, numpy) raise on
damaged bytes is one of :data:`READ_ERRORS`, and :func:`describe` turns it into the
one-line reason shown to the user.  The data section ends with a CRC over everything
before it (MCAP ``DataEnd``), so a flipped bit anywhere in the data is detected even
where no chunk CRC covers it; the summary section after it repeats what the data
holds and is not read.
"""

from __future__ import annotations

import struct
from collections.abc import Collection
from pathlib import Path

from google.protobuf.message import DecodeError
from grasplog.schemas import check_schema_version, topics
from grasplog.schemas.recording import records as mcap_records
from mcap.exceptions import McapError
from mcap.records import Channel, DataEnd, Message, Metadata, Schema
from zstandard import ZstdError

#: Exceptions that mean "the bytes are damaged", never "grasplog has a bug".  lz4 raises
#: a bare RuntimeError on a corrupt frame; numpy raises ValueError on a bad reshape.
READ_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    ZstdError,
    DecodeError,
    struct.error,
    RuntimeError,
    ValueError,  # also CRC mismatches, unknown opcodes, bad UTF-8, bad JSON, bad numbers
    EOFError,
    OSError,
    KeyError,
    IndexError,
    OverflowError,
    MemoryError,
)

#: metadata record ``grasplog recover`` adds: source, dropped, unverified (lines)
RECOVERED_NAME = "grasplog.recovered"


class UnverifiedRecovery(ValueError):
    """A recovered file holds bytes of a corrupt chunk that no checksum confirms."""


_ERROR_NAMES = {
    "UnverifiedRecovery": "recovered from a corrupt chunk; no checksum confirms its bytes",
    "EndOfFile": "ends in the middle of a record (truncated)",
    "InvalidMagic": "not an MCAP file (wrong magic bytes)",
    "CRCValidationError": "checksum mismatch (bytes changed after writing)",
    "ZstdError": "compressed chunk does not decompress",
    "RecordLengthLimitExceeded": "a record runs past the end of the file (truncated?)",
    "DecodeError": "message does not decode",
    "error": "record shorter than its fields (truncated or corrupt)",
    "JSONDecodeError": "metadata is not valid JSON",
    "UnicodeDecodeError": "text field is not UTF-8",
}


def describe(error: BaseException, offset: int | None = None) -> str:
    """One line saying what is wrong with a file, from the exception its read raised."""
    name = type(error).__name__
    what = _ERROR_NAMES.get(name, name)
    detail = str(error).strip().splitlines()[0] if str(error).strip() else ""
    where = f" after {offset} bytes" if offset is not None else ""
    return f"damaged{where}: {what}" + (f" ({detail[:120]})" if detail else "")


def file_size(f) -> int:
    """Size of an open binary file, leaving its position where it was."""
    here = f.tell()
    f.seek(0, 2)
    size = f.tell()
    f.seek(here)
    return size


def stream_records(
    f,
    path: Path,
    wanted: Collection[str] | None = None,
    skipped: mcap_records.Skipped | None = None,
):
    """One streaming pass over an MCAP file, CRCs checked.

    With ``wanted`` topics, only their messages are yielded and the rest are counted in
    ``skipped`` (:func:`grasplog.schemas.recording.records.records`); the counts yielded at the
    end cover both.

    Yields ``(metadata, None, None)`` for the grasplog metadata record,
    ``(None, topic, message)`` for each message and ``(None, None, schema_counts)`` once,
    when the data section ended intact (CRC checked), with ``{topic: (schema name,
    message count)}``; just before that, the schema version is checked
    (:func:`grasplog.schemas.check_schema_version`, which raises ``SchemaVersionError``), so that a
    damaged version field reads as damage, not as an unknown version.  Damage raises one
    of :data:`READ_ERRORS` at the point where it is met; everything yielded before it is
    intact.
    """
    schemas: dict[int, str] = {}
    counts: dict[str, list] = {}
    unverified = ""
    meta = None
    skipped = skipped if skipped is not None else mcap_records.Skipped()
    channels = skipped.channels  # id -> topic of every channel met, filled by the walk
    walk = mcap_records.records(f, record_size_limit=file_size(f), topics=wanted, skipped=skipped)
    for record in walk:
        if isinstance(record, Message):
            topic = channels.get(record.channel_id)
            if topic in counts:
                counts[topic][1] += 1
            yield None, topic, record
        elif isinstance(record, Metadata) and record.name == topics.METADATA_NAME:
            meta = dict(record.metadata)
            yield meta, None, None
        elif isinstance(record, Metadata) and record.name == RECOVERED_NAME:
            unverified = record.metadata.get("unverified", "")
        elif isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            counts.setdefault(record.topic, [schemas.get(record.schema_id, ""), 0])
        elif isinstance(record, DataEnd):
            if unverified:
                raise UnverifiedRecovery(unverified.splitlines()[0])
            if meta is not None:
                check_schema_version(path, meta)  # only once the bytes are known intact
            for channel_id, n in skipped.counts.items():
                topic = channels.get(channel_id)
                if topic in counts:
                    counts[topic][1] += n
            yield None, None, {t: (s, n) for t, (s, n) in counts.items()}
            return
