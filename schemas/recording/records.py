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
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from io import BytesIO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, InvalidMagic, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, breakup_chunk

MAGIC = b"\x89MCAP0\r\n"
RECORD_SIZE_LIMIT = 4 * 2**30  # bytes, as mcap's StreamReader
_HEAD = struct.Struct("<BQ")  # opcode, record length
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK = struct.Struct("<QQQII")  # start, end, uncompressed size and CRC, compression length
_PARSED = {Opcode.CHANNEL: Channel, Opcode.SCHEMA: Schema, Opcode.METADATA: Metadata}


def _read(f, n: int) -> bytes:
    data = f.read(n)
    if len(data) < n:
        raise EndOfFile(f"the file ends {n - len(data)} bytes into a {n}-byte read")
    return data


def _message(data: bytes, body: int, end: int) -> Message:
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


def _chunk(body: bytes) -> Chunk:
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


def chunk_records(chunk: Chunk) -> Iterator[McapRecord]:
    """The Schema, Channel and Message records of ``chunk``, CRC checked."""
    if chunk.compression == "zstd":
        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "":
        data = bytes(chunk.data)
    else:  # lz4 and anything else: mcap's own way
        yield from breakup_chunk(chunk, validate_crc=True)
        return
    if chunk.uncompressed_crc != 0:
        crc = zlib.crc32(data)
        if crc != chunk.uncompressed_crc:
            raise CRCValidationError(expected=chunk.uncompressed_crc, actual=crc, record=chunk)
    pos, end = 0, len(data)
    while pos < end:
        if pos + _HEAD.size > end:
            raise ValueError(f"chunk record header cut off at byte {pos} of {end}")
        opcode, length = _HEAD.unpack_from(data, pos)
        body = pos + _HEAD.size
        pos = body + length
        if pos > end:
            raise ValueError(f"chunk record of {length} bytes runs past the chunk's end")
        if opcode == Opcode.MESSAGE:
            yield _message(data, body, pos)
        elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
            yield _PARSED[opcode].read(ReadDataStream(BytesIO(data[body:pos])))
        # other record types inside a chunk are skipped, as mcap does


def records(f, record_size_limit: int = RECORD_SIZE_LIMIT) -> Iterator[McapRecord]:
    """The Schema, Channel, Metadata and Message records of the MCAP stream ``f``, in
    order, chunks broken up, and the ``DataEnd`` record once the data section's CRC has
    been checked; every CRC and the closing magic are checked. A record longer than
    ``record_size_limit`` bytes is damage (pass the file's size)."""
    magic = f.read(len(MAGIC))
    if magic != MAGIC:
        raise InvalidMagic(tuple(magic))
    crc = zlib.crc32(magic)  # of the data section: everything before the DataEnd record
    in_data = True
    while True:
        head = _read(f, _HEAD.size)
        opcode, length = _HEAD.unpack(head)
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
            yield from chunk_records(_chunk(body))
        elif opcode == Opcode.MESSAGE:
            yield _message(body, 0, len(body))
        elif opcode in _PARSED:
            yield _PARSED[opcode].read(ReadDataStream(BytesIO(body)))
        elif opcode == Opcode.FOOTER:
            if f.read(len(MAGIC)) != MAGIC:
                raise InvalidMagic("no closing magic after the footer")
            return
