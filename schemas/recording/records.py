"""The data records of an MCAP file in order, read quickly and CRC-checked.

mcap's :class:`~mcap.stream_reader.StreamReader` parses every record field by field
through a Python stream object, index and summary records included; for a grasp file
(about 700 messages, a message index per channel and chunk) that is most of reading it.
Here each top-level record is read whole, a chunk is decompressed and checked as mcap
does it, and its records are cut out of the decompressed bytes with one ``struct`` call
per message.  The same checks as ``StreamReader(f, validate_crcs=True)``: the magic at
both ends, record lengths, every chunk's CRC and the data section's CRC.

Only the records a reader of messages needs are yielded -- mcap's own ``Schema``,
``Channel``, ``Metadata``, ``Message`` and ``DataEnd`` objects, in file order; index, statistics and
summary records are skipped (their lengths still checked).  Damage raises mcap's
errors (:class:`~mcap.exceptions.McapError`; a CRC mismatch is a ``ValueError``).

A reader that needs a few topics names them (``topics``): messages of the other channels
are then only counted, and the last of each kept as bytes (:class:`Skipped`), without a
``Message`` object each.  Every byte is still read and checked.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from io import BytesIO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, InvalidMagic, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, breakup_chunk

MAGIC = b"\x89MCAP0\r\n"
RECORD_SIZE_LIMIT = 4 * 2**30  # bytes, as mcap's StreamReader
HEAD = struct.Struct("<BQ")  # opcode, record length
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK = struct.Struct("<QQQII")  # start, end, uncompressed size and CRC, compression length
_PARSED = {Opcode.CHANNEL: Channel, Opcode.SCHEMA: Schema, Opcode.METADATA: Metadata}
_CHANNEL_ID = struct.Struct("<H")
_LOG_TIME = struct.Struct("<6xQ")  # of a message record's body


@dataclass
class Skipped:
    """The messages a walk with ``topics`` did not yield, per channel id: how many, the
    last one (kept as the bytes it lies in, cut out only when asked for), and, for the
    topics it was asked to ``gather``, all of them as ``(log time ns, bytes)``."""

    gather: frozenset[str] = frozenset()
    counts: dict[int, int] = field(default_factory=dict)
    channels: dict[int, str] = field(default_factory=dict)  # id -> topic, every channel met
    gathered: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)
    _last: dict[int, tuple[bytes, int, int]] = field(default_factory=dict)

    def note(self, channel_id: int, data: bytes, body: int, end: int) -> None:
        self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
        into = self.gathered.get(channel_id)
        if into is None:
            self._last[channel_id] = (data, body, end)
        else:
            into.append((_LOG_TIME.unpack_from(data, body)[0], data[body + _MESSAGE.size : end]))

    def note_message(self, record: Message) -> None:
        head = _MESSAGE.pack(
            record.channel_id, record.sequence, record.log_time, record.publish_time
        )
        data = head + record.data
        self.note(record.channel_id, data, 0, len(data))

    def channel(self, record: Channel) -> None:
        self.channels[record.id] = record.topic
        if record.topic in self.gather:
            self.gathered.setdefault(record.id, [])

    def last(self, topic: str) -> Message | None:
        """The last skipped message of ``topic`` (None: it had none, or it was gathered)."""
        held = next(
            (self._last[i] for i, t in self.channels.items() if t == topic and i in self._last),
            None,
        )
        return None if held is None else parse_message(*held)

    def all(self, topic: str) -> list[tuple[int, bytes]]:
        """The gathered messages of ``topic``, ``(log time ns, bytes)`` in file order."""
        return [m for i, t in self.channels.items() if t == topic for m in self.gathered.get(i, [])]


class _Selection:
    """Which channel ids a walk yields messages of: those whose topic is in ``topics``."""

    def __init__(self, topics: Collection[str] | None, skipped: Skipped | None):
        self.topics = None if topics is None else frozenset(topics)
        self.ids: set[int] = set()
        self.skipped = skipped if skipped is not None else Skipped()

    def channel(self, record: Channel) -> None:
        self.skipped.channel(record)
        if self.topics is not None and record.topic in self.topics:
            self.ids.add(record.id)


def _read(f, n: int) -> bytes:
    data = f.read(n)
    if len(data) < n:
        raise EndOfFile(f"the file ends {n - len(data)} bytes into a {n}-byte read")
    return data


def parse_message(data: bytes, body: int, end: int) -> Message:
    """The message record whose body is ``data[body:end]``."""
    if end - body < _MESSAGE.size:
        raise ValueError(f"message record of {end - body} bytes is too short")
    channel_id, sequence, log_time, publish_time = _MESSAGE.unpack_from(data, body)
    return Message(
        channel_id=channel_id,
        log_time=log_time,
        data=data[body + _MESSAGE.size : end],
        publish_time=publish_time,
        sequence=sequence,
    )


def parse_chunk(body: bytes) -> Chunk:
    if len(body) < _CHUNK.size:
        raise ValueError("chunk record too short")
    start, end, size, crc, n = _CHUNK.unpack_from(body)
    at = _CHUNK.size + n
    compression = body[_CHUNK.size : at].decode()
    (length,) = struct.unpack_from("<Q", body, at)
    data = body[at + 8 : at + 8 + length]
    if len(data) != length:
        raise ValueError("chunk records run past the chunk record")
    return Chunk(
        compression=compression,
        data=data,
        message_end_time=end,
        message_start_time=start,
        uncompressed_crc=crc,
        uncompressed_size=size,
    )


def chunk_bytes(chunk: Chunk) -> bytes | None:
    """The records of ``chunk`` decompressed and CRC-checked (zstd or uncompressed);
    None for another compression (lz4: left to mcap's own code)."""
    if chunk.compression == "zstd":
        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "":
        data = bytes(chunk.data)
    else:
        return None
    if chunk.uncompressed_crc != 0:
        crc = zlib.crc32(data)
        if crc != chunk.uncompressed_crc:
            raise CRCValidationError(expected=chunk.uncompressed_crc, actual=crc, record=chunk)
    return data


def chunk_records(chunk: Chunk, selection: _Selection) -> Iterator[McapRecord]:
    """The Schema, Channel and Message records of ``chunk``, CRC checked: only the
    messages of the ``selection``'s channels; the others are noted as skipped."""
    data = chunk_bytes(chunk)
    if data is None:  # lz4 and anything else: mcap's own way
        for record in breakup_chunk(chunk, validate_crc=True):
            if isinstance(record, Channel):
                selection.channel(record)
            elif (
                selection.topics is not None
                and isinstance(record, Message)
                and record.channel_id not in selection.ids
            ):
                selection.skipped.note_message(record)
                continue
            yield record
        return
    every = selection.topics is None
    ids, note = selection.ids, selection.skipped.note
    pos, end = 0, len(data)
    while pos < end:
        if pos + HEAD.size > end:
            raise ValueError(f"chunk record header cut off at byte {pos} of {end}")
        opcode, length = HEAD.unpack_from(data, pos)
        body = pos + HEAD.size
        pos = body + length
        if pos > end:
            raise ValueError(f"chunk record of {length} bytes runs past the chunk's end")
        if opcode == Opcode.MESSAGE:
            if every:
                yield parse_message(data, body, pos)
            elif pos - body < _MESSAGE.size:
                raise ValueError(f"message record of {pos - body} bytes is too short")
            else:
                (channel_id,) = _CHANNEL_ID.unpack_from(data, body)
                if channel_id in ids:
                    yield parse_message(data, body, pos)
                else:
                    note(channel_id, data, body, pos)
        elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
            record = _PARSED[opcode].read(ReadDataStream(BytesIO(data[body:pos])))
            if opcode == Opcode.CHANNEL:
                selection.channel(record)
            yield record
        # other record types inside a chunk are skipped, as mcap does


def records(
    f,
    record_size_limit: int = RECORD_SIZE_LIMIT,
    topics: Collection[str] | None = None,
    skipped: Skipped | None = None,
) -> Iterator[McapRecord]:
    """The Schema, Channel, Metadata and Message records of the MCAP stream ``f``, in
    order, chunks broken up, and the ``DataEnd`` record once the data section's CRC has
    been checked; every CRC and the closing magic are checked. A record longer than
    ``record_size_limit`` bytes is damage (pass the file's size).

    With ``topics``, only the messages of those topics are yielded; the others are
    counted in ``skipped``, which keeps the last of each channel, or all of them for the
    topics it gathers."""
    selection = _Selection(topics, skipped)
    magic = f.read(len(MAGIC))
    if magic != MAGIC:
        raise InvalidMagic(tuple(magic))
    crc = zlib.crc32(magic)  # of the data section: everything before the DataEnd record
    in_data = True
    while True:
        head = _read(f, HEAD.size)
        opcode, length = HEAD.unpack(head)
        if length > record_size_limit:
            raise RecordLengthLimitExceeded(opcode, length, record_size_limit)
        body = _read(f, length)
        if opcode == Opcode.DATA_END:
            (expected,) = struct.unpack_from("<I", body)
            if in_data and expected != 0 and expected != crc:
                raise CRCValidationError(expected=expected, actual=crc, record=DataEnd(expected))
            in_data = False
            yield DataEnd(expected)
        elif in_data:
            crc = zlib.crc32(body, zlib.crc32(head, crc))
        if opcode == Opcode.CHUNK:
            yield from chunk_records(parse_chunk(body), selection)
        elif opcode == Opcode.MESSAGE:
            message = parse_message(body, 0, len(body))
            if selection.topics is None or message.channel_id in selection.ids:
                yield message
            else:
                selection.skipped.note(message.channel_id, body, 0, len(body))
        elif opcode in _PARSED:
            record = _PARSED[opcode].read(ReadDataStream(BytesIO(body)))
            if opcode == Opcode.CHANNEL:
                selection.channel(record)
            yield record
        elif opcode == Opcode.FOOTER:
            if f.read(len(MAGIC)) != MAGIC:
                raise InvalidMagic("no closing magic after the footer")
            return
