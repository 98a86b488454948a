"""What ``grasplog info`` needs of a grasp file, read through the file's MCAP summary.

An MCAP file ends with a summary section (MCAP specification, "Summary Section"): its
channels, message counts (``Statistics``), where each chunk lies and, per chunk and
channel, the log time and offset of every message (``ChunkIndex`` -> ``MessageIndex``),
and where the metadata records lie (``MetadataIndex``).  With it, the counts, the
outcome and the last encoder time of a grasp are found without walking its ~700
messages: only the chunks holding the outcome (and any abort decision) are decompressed.

Nothing is skipped unchecked: the data section's CRC (``DataEnd``) is computed over every
byte before it and the summary's own CRC (``Footer``) over the summary, so a changed byte
anywhere is still found.  Only a file that is provably intact *and* usable is answered
here; for anything else -- a missing or damaged summary, no CRCs, damage, another
session's file, an unfinished grasp -- :func:`glance` returns None and the caller reads
the file whole (:func:`grasplog.schemas.recording.reader.read_usable`), which says what is wrong
in the same words as everywhere else.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

from grasplog.schemas import check_schema_version, topics
from grasplog.schemas.ground.errors import RecordingError, SchemaVersionError
from grasplog.schemas.recording.damage import READ_ERRORS, RECOVERED_NAME
from grasplog.schemas.recording.reader import check_metadata, signature_grid
from grasplog.schemas.recording.records import HEAD, MAGIC, chunk_bytes, parse_chunk, parse_message
from grasplog.schemas.timebase import origin_of
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, CRC
_DATA_END = struct.Struct("<BQI")  # opcode, length, data section CRC
_INDEX_HEAD = struct.Struct("<HI")  # message index: channel id, byte length of the entries
_ENTRY = struct.Struct("<QQ")  # message index entry: log time, offset in the chunk's records
_SUMMARY_KINDS = {
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.CHUNK_INDEX: ChunkIndex,
    Opcode.METADATA_INDEX: MetadataIndex,
    Opcode.STATISTICS: Statistics,
}


@dataclass(frozen=True)
class Glance:
    """One intact, usable grasp file as ``grasplog info`` counts it."""

    metadata: dict
    n_markers: int  # markers held after the lift
    aborted: bool  # a live attempt aborted before T
    duration: float  # seconds, the last encoder sample after the recorded start
    topic_counts: list[tuple[str, str, int]]  # topic, schema name, messages

    @classmethod
    def of_record(cls, record) -> Glance:
        """The same of a file read whole (a :class:`~grasplog.schemas.recording.reader.GraspRecord`)."""
        return cls(
            metadata=record.metadata,
            n_markers=record.n_markers,
            aborted=record.aborted_at is not None,
            duration=float(record.encoder_t[-1]) if len(record.encoder_t) else 0.0,
            topic_counts=record.topic_counts,
        )


def glance(path: Path, session_id: str | None = None) -> Glance | None:
    """The :class:`Glance` of a grasp file, or None where it must be read whole.

    Agrees with :func:`grasplog.schemas.recording.reader.read_usable` on every file it answers
    for (tests/schemas/test_summary.py).  An unknown schema version raises
    :class:`~grasplog.schemas.ground.errors.SchemaVersionError`, as there.
    """
    try:
        data = Path(path).read_bytes()
        return _glance(path, data, session_id)
    except SchemaVersionError:
        raise
    except (RecordingError, *READ_ERRORS):  # damaged: the whole read says how
        return None


def summary_intact(path: Path) -> bool:
    """Whether a grasp file ends with an intact MCAP summary and footer.

    A file cut inside its summary can still be read whole by grasplog (the data section is
    intact), but other MCAP tools refuse it or cannot open it indexed."""
    try:
        return _summary(Path(path).read_bytes()) is not None
    except (OSError, *READ_ERRORS):
        return False


def _record(data: bytes, at: int, kind: int):
    opcode, length = HEAD.unpack_from(data, at)
    end = at + HEAD.size + length
    if opcode != kind or end > len(data):
        raise ValueError(f"no {Opcode(kind).name} record at byte {at}")
    return at + HEAD.size, end


def _summary(data: bytes) -> list | None:
    """The summary records, or None: no summary, no summary CRC, or a CRC that does not
    match (the data section's too, where the writer computed one)."""
    size = len(data)
    if size < 2 * len(MAGIC) + _FOOTER.size or data[: len(MAGIC)] != MAGIC:
        return None
    if data[-len(MAGIC) :] != MAGIC:
        return None
    footer = size - len(MAGIC) - _FOOTER.size
    opcode, length, start, _, summary_crc = _FOOTER.unpack_from(data, footer)
    if opcode != Opcode.FOOTER or length != _FOOTER.size - HEAD.size or not start:
        return None
    if not summary_crc or zlib.crc32(data[start : footer + _FOOTER.size - 4]) != summary_crc:
        return None
    data_end = start - _DATA_END.size
    opcode, length, data_crc = _DATA_END.unpack_from(data, data_end)
    if opcode != Opcode.DATA_END or length != 4:
        return None
    if data_crc and zlib.crc32(memoryview(data)[:data_end]) != data_crc:
        return None  # damage somewhere in the data: the whole read says where
    found, at = [], start
    while at < footer:
        opcode, length = HEAD.unpack_from(data, at)
        body, at = at + HEAD.size, at + HEAD.size + length
        kind = _SUMMARY_KINDS.get(opcode)
        if kind is not None:
            found.append(kind.read(ReadDataStream(BytesIO(data[body:at]))))
    return found if at == footer else None


def _index(data: bytes, chunk: ChunkIndex, channel_id: int | None) -> tuple[int, int]:
    """Where the entries of one channel's message index for one chunk lie (MCAP
    ``MessageIndex``: channel id, then ``(log time, offset)`` pairs): ``(start, count)``."""
    at = chunk.message_index_offsets.get(channel_id)
    if at is None:
        return 0, 0
    body, end = _record(data, at, Opcode.MESSAGE_INDEX)
    index_channel, length = _INDEX_HEAD.unpack_from(data, body)
    start = body + _INDEX_HEAD.size
    if index_channel != channel_id or start + length != end or length % _ENTRY.size:
        raise ValueError("damaged message index")
    return start, length // _ENTRY.size


def _entries(data: bytes, where: tuple[int, int]) -> list[tuple[int, int]]:
    start, n = where
    return list(_ENTRY.iter_unpack(data[start : start + n * _ENTRY.size]))


def _message_at(records: bytes, entry: tuple[int, int], channel_id: int) -> bytes:
    """The message an index entry points at, checked against the (CRC-checked) chunk:
    a message record of that channel and log time must lie there."""
    log_time, offset = entry
    body, end = _record(records, offset, Opcode.MESSAGE)
    message = parse_message(records, body, end)
    if message.channel_id != channel_id or message.log_time != log_time:
        raise ValueError("message index does not match the chunk")
    return message.data


def _glance(path: Path, data: bytes, session_id: str | None) -> Glance | None:
    summary = _summary(data)
    if summary is None:
        return None
    schemas = {r.id: r.name for r in summary if isinstance(r, Schema)}
    channels = [r for r in summary if isinstance(r, Channel)]
    statistics = next((r for r in summary if isinstance(r, Statistics)), None)
    chunks = sorted(
        (r for r in summary if isinstance(r, ChunkIndex)), key=lambda c: c.chunk_start_offset
    )
    if statistics is None or not chunks:
        return None
    meta = None
    for index in (r for r in summary if isinstance(r, MetadataIndex)):
        body, end = _record(data, index.offset, Opcode.METADATA)
        record = Metadata.read(ReadDataStream(BytesIO(data[body:end])))
        if record.name == RECOVERED_NAME and record.metadata.get("unverified"):
            return None  # salvaged bytes no checksum confirms: the whole read says so
        if record.name == topics.METADATA_NAME:
            meta = dict(record.metadata)
    if meta is None:
        return None
    check_schema_version(path, meta)
    _, duration, rate = check_metadata(path, meta)
    if session_id is not None and meta.get("session_id") != session_id:
        return None
    origin = origin_of(meta)
    ids = {c.topic: c.id for c in channels}
    encoders, outcome_id, abort_id = (
        ids.get(t.name) for t in (topics.ENCODERS, topics.OUTCOME, topics.ABORT)
    )
    indexed: dict[int, int] = {}
    outcome, aborts, last_encoder, n_encoder = None, [], None, 0
    for chunk in chunks:
        body, end = _record(data, chunk.chunk_start_offset, Opcode.CHUNK)
        parsed = parse_chunk(data[body:end])
        if not parsed.uncompressed_crc:
            return None  # nothing confirms the chunk's bytes: the whole read walks them
        records = chunk_bytes(parsed)  # decompressed and CRC-checked
        if records is None:
            return None  # a compression read by mcap's own code: the whole read does it
        where = {c: _index(data, chunk, c) for c in chunk.message_index_offsets}
        for channel_id, (_, n) in where.items():
            indexed[channel_id] = indexed.get(channel_id, 0) + n
        for entry in _entries(data, where.get(outcome_id, (0, 0))):
            outcome = topics.OUTCOME.message_type.FromString(
                _message_at(records, entry, outcome_id)
            )
        for entry in _entries(data, where.get(abort_id, (0, 0))):
            decision = topics.ABORT.message_type.FromString(_message_at(records, entry, abort_id))
            aborts.append(((entry[0] - origin) * 1e-9, decision))
        start, n = where.get(encoders, (0, 0))
        if n:
            last = _ENTRY.unpack_from(data, start + (n - 1) * _ENTRY.size)
            _message_at(records, last, encoders)
            last_encoder, n_encoder = last[0], n_encoder + n
    counts = statistics.channel_message_counts
    if indexed != {c: n for c, n in counts.items() if n} or sum(counts.values()) != (
        statistics.message_count
    ):
        return None  # the index does not account for every message: the whole read counts
    if outcome is None or n_encoder < 2:
        return None
    grid_end = signature_grid(duration, rate)[-1]
    aborted = any(msg.abort and t < grid_end - 1e-9 for t, msg in aborts)
    last = (last_encoder - origin) * 1e-9
    if not aborted and last < grid_end - 1e-9:
        return None  # the encoder stream ends before the end of the grasp
    return Glance(
        metadata=meta,
        n_markers=int(outcome.n_markers),
        aborted=aborted,
        duration=float(last),
        topic_counts=[
            (c.topic, schemas.get(c.schema_id, ""), counts.get(c.id, 0)) for c in channels
        ],
    )
