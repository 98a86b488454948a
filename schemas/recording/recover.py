"""Salvage a damaged MCAP file: every record that can still be read, into a valid file.

Like ``mcap recover``: the file is walked record by record (opcode, length, body); a
chunk is decompressed incrementally, so a truncated or corrupt chunk still gives the
records that precede the damage; each salvaged record must parse completely and each
message must decode as its channel's grasplog/Foxglove type.  Reading stops at the end
of the data section (the summary only repeats it) or where the record framing itself
is lost.  What could not be kept is listed in :attr:`Salvage.dropped`.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import zstandard
from grasplog.schemas import topics
from grasplog.schemas.ground.errors import ConfigError, RecordingError, SessionError
from grasplog.schemas.ground.files import atomic_write
from grasplog.schemas.recording.damage import READ_ERRORS, RECOVERED_NAME
from grasplog.schemas.recording.records import MAGIC
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

_PIECE = 4096  # compressed bytes fed to the decompressor at a time
_TYPES = {t.name: t.message_type for t in (*topics.GRASP_TOPICS, *topics.TRIAL_TOPICS)}


@dataclass
class Salvage:
    """The records read from a damaged file, in file order."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    messages: list[Message] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)  # one line per loss
    intact: bool = False  # the data section ended and no record was lost
    #: why some kept bytes are not confirmed by any checksum (a corrupt chunk decodes
    #: without error to wrong bytes as easily as it fails): the reader leaves such a file
    #: out, but other tools can still show it
    unverified: list[str] = field(default_factory=list)
    last: dict[int, Message] = field(default_factory=dict)  # per channel, for _plausible


def _decompress_prefix(compression: str, data: bytes) -> tuple[bytes, str]:
    """As much of a chunk's records as decompresses, and what went wrong (or "")."""
    if compression == "":
        return data, ""
    if compression == "lz4":
        import lz4.frame

        try:
            return lz4.frame.decompress(data), ""
        except RuntimeError as e:
            return b"", f"lz4 chunk does not decompress ({e})"
    if compression != "zstd":
        return b"", f"unknown chunk compression {compression!r}"
    out = io.BytesIO()
    obj = zstandard.ZstdDecompressor().decompressobj()
    try:
        for i in range(0, len(data), _PIECE):
            out.write(obj.decompress(data[i : i + _PIECE]))
    except zstandard.ZstdError as e:
        return out.getvalue(), f"chunk does not decompress past {out.tell()} bytes ({e})"
    return out.getvalue(), ""


def _plausible(m: Message, salvage: Salvage) -> bool:
    """Does ``m`` continue its channel: the next sequence number, not earlier in time?

    grasplog writes messages in time order with per-channel sequence numbers 0, 1, 2...,
    so bytes a corrupt chunk decompressed into (no codec error, checksum mismatch) are
    caught here even where they still parse and decode."""
    last = salvage.last.get(m.channel_id)
    if last is None:
        ok = m.sequence == 0
    else:
        ok = m.sequence == last.sequence + 1 and m.log_time >= last.log_time
    if salvage.messages and m.log_time < salvage.messages[-1].log_time:
        ok = False
    return ok


def _parse_chunk_records(buf: bytes, salvage: Salvage, verified: bool = True) -> str:
    """Append the complete, decodable records of decompressed chunk bytes; "" if all were."""
    stream = ReadDataStream(io.BytesIO(buf))
    end = len(buf)
    while stream.count < end:
        at = stream.count
        try:
            opcode, length = stream.read1(), stream.read8()
            if length > end - stream.count:
                return f"record at chunk byte {at} is cut off"
            body = ReadDataStream(io.BytesIO(stream.read(length)))
            if opcode == Opcode.SCHEMA:
                s = Schema.read(body)
                salvage.schemas[s.id] = s
            elif opcode == Opcode.CHANNEL:
                c = Channel.read(body)
                salvage.channels[c.id] = c
            elif opcode == Opcode.MESSAGE:
                m = Message.read(body, length)
                channel = salvage.channels.get(m.channel_id)
                if channel is None:
                    return f"message at chunk byte {at} on an unknown channel {m.channel_id}"
                msg_type = _TYPES.get(channel.topic)
                if msg_type is not None:
                    msg_type.FromString(m.data)
                if not verified and not _plausible(m, salvage):
                    return f"message at chunk byte {at} is out of time or sequence order"
                salvage.last[m.channel_id] = m
                salvage.messages.append(m)
        except READ_ERRORS as e:
            return f"record at chunk byte {at} does not parse ({type(e).__name__})"
    return ""


def _read_chunk(body: bytes, salvage: Salvage, at: int, complete: bool) -> None:
    s = ReadDataStream(io.BytesIO(body))
    try:
        s.read8(), s.read8()  # message start and end time
        size, crc = s.read8(), s.read4()
        compression = str(s.read(s.read4()), "utf-8")
        n = s.read8()
        data = body[s.count : s.count + n]
    except READ_ERRORS:
        salvage.dropped.append(f"chunk at byte {at}: header cut off or corrupt")
        return
    buf, problem = _decompress_prefix(compression, data)
    cut = len(data) < n  # the file ends inside the chunk: what is there is unchanged
    if not problem and cut:
        problem = f"chunk cut off after {len(data)} of {n} compressed bytes"
    if not problem and (len(buf) != size or (crc and zlib.crc32(buf) != crc)):
        problem = "chunk checksum mismatch"
    if problem and not cut:
        salvage.unverified.append(f"chunk at byte {at}: {problem}")
    before = len(salvage.messages)
    lost = _parse_chunk_records(buf, salvage, verified=not problem or cut)
    if problem or lost or not complete:
        kept = len(salvage.messages) - before
        what = (
            f"kept {kept} messages that decode, unverified (no checksum confirms them)"
            if problem and not cut
            else f"kept the {kept} complete messages before the damage"
        )
        salvage.dropped.append(
            f"chunk at byte {at}: {problem or lost or 'cut off'}; {what}, dropped the rest"
        )


def salvage_bytes(data: bytes) -> Salvage:
    """Every readable record of an MCAP file's bytes (see the module notes)."""
    salvage = Salvage()
    if not data.startswith(MAGIC):
        raise RecordingError("not an MCAP file (wrong magic bytes): nothing to recover")
    pos = len(MAGIC)
    while True:
        if pos + 9 > len(data):
            salvage.dropped.append(f"file ends at byte {len(data)} before the end of its data")
            return salvage
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = data[pos + 9 : pos + 9 + length]
        complete = len(body) == length
        if opcode == Opcode.CHUNK:
            _read_chunk(body, salvage, pos, complete)
        elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
            if opcode == Opcode.DATA_END and complete and length >= 4:
                (expected,) = struct.unpack_from("<I", body)
                if expected and zlib.crc32(data[:pos]) != expected and not salvage.unverified:
                    salvage.unverified.append(
                        "data section checksum mismatch outside the chunks (metadata?)"
                    )
            salvage.intact = not salvage.dropped and not salvage.unverified
            return salvage
        elif opcode == Opcode.METADATA and complete:
            try:
                salvage.metadata.append(Metadata.read(ReadDataStream(io.BytesIO(body))))
            except READ_ERRORS:
                salvage.dropped.append(f"metadata record at byte {pos} does not parse")
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE) and complete:
            problem = _parse_chunk_records(data[pos : pos + 9 + length], salvage)
            if problem:
                salvage.dropped.append(f"record at byte {pos}: {problem}")
        elif opcode not in set(Opcode) or not complete:
            what = "cut off" if not complete else f"unknown opcode {opcode:#x}"
            salvage.dropped.append(f"record at byte {pos} {what}: the rest of the file is lost")
            return salvage
        pos += 9 + length


def write_salvage(salvage: Salvage, path: Path, library: str, source: str) -> None:
    """Write the salvaged records as a complete MCAP file (zstd chunks), atomically."""
    atomic_write(Path(path), lambda tmp: _write_mcap(salvage, tmp, library, source))


def _write_mcap(salvage: Salvage, tmp: Path, library: str, source: str) -> None:
    with open(tmp, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, enable_data_crcs=True)
        w.start(profile="", library=library)
        schema_ids = {
            sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in salvage.schemas.items()
        }
        channel_ids = {
            cid: w.register_channel(
                c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), c.metadata
            )
            for cid, c in salvage.channels.items()
        }
        for m in salvage.metadata:
            w.add_metadata(m.name, m.metadata)
        w.add_metadata(
            RECOVERED_NAME,
            {
                "source": source,
                "dropped": "\n".join(salvage.dropped),
                "unverified": "\n".join(salvage.unverified),
            },
        )
        for m in salvage.messages:
            w.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
        f.flush()
        os.fsync(f.fileno())


BACKUP_DIR = ".damaged"  # beside the file: a recovery in place keeps the original here


def recover_file(src: Path, dst: Path | None, in_place: bool = False) -> Salvage:
    """Salvage ``src`` into ``dst`` (never overwritten), or in place keeping a backup.

    Raises
    ------
    RecordingError
        ``src`` is missing or not MCAP, ``dst`` exists, or the backup exists already.
    ConfigError
        Neither ``dst`` nor ``in_place``.
    """
    from importlib.metadata import version

    src = Path(src)
    if not src.is_file():
        raise RecordingError(f"{src}: no such file")
    if in_place:
        backup = src.parent / BACKUP_DIR / src.name
        if backup.exists():
            raise RecordingError(
                f"{backup} exists: a backup of an earlier recovery in place; move it"
            )
        dst = src
    elif dst is None:
        raise ConfigError(
            "out", f"is missing: name the recovered copy of {src}, or recover it in place"
        )
    elif Path(dst).exists():
        raise RecordingError(f"{dst} exists; recover never overwrites: name a new file")
    try:
        salvage = salvage_bytes(src.read_bytes())
    except RecordingError as e:
        raise RecordingError(f"{src}: {e}") from e
    if in_place:
        backup.parent.mkdir(exist_ok=True)
        os.link(src, backup)
    write_salvage(salvage, Path(dst), f"grasplog {version('grasplog')} recover", src.name)
    return salvage


def recover_session(
    session_dir: Path, out: Path | None, in_place: bool = False
) -> Iterator[tuple[Path, Salvage]]:
    """Recover every damaged grasp file of a session: into a copy at ``out`` (the session
    without its damaged files, then each salvaged into it), or in place keeping backups.
    A file whose data is intact but whose MCAP summary is gone counts as damaged here: it is
    rewritten whole, with its summary, so that other MCAP tools open it.

    Everything is checked (and the copy made) before the first file is recovered; the
    damaged files are then recovered one by one as the returned iterator is walked, each
    given with what was salvaged of it, in grasp order.

    Raises
    ------
    SessionError
        ``session_dir`` is not a session, or ``out`` exists.
    ConfigError
        ``out`` lies inside the session, or neither ``out`` nor ``in_place``.
    """
    import shutil

    from grasplog.schemas.recording.layout import GRASP_DIR, grasp_files, load_session
    from grasplog.schemas.recording.reader import read_usable
    from grasplog.schemas.recording.summary import glance, summary_intact

    session_dir = Path(session_dir)
    session_id = load_session(session_dir).get("session_id")
    damaged = [  # an intact file answers through its summary; the rest are read whole
        p
        for p in grasp_files(session_dir)
        if glance(p, session_id) is None
        and (
            read_usable(p, images=False, session_id=session_id)[0] is None
            or not summary_intact(p)  # readable here, but not by other MCAP tools
        )
    ]
    if out is not None:
        out = Path(out)
        if out.exists():
            raise SessionError(f"{out} exists; recover never overwrites: name a new directory")
        if not in_place and out.resolve().is_relative_to(session_dir.resolve()):
            raise ConfigError("out", f"{out} is inside {session_dir}; name a directory outside it")
        skip = {p.name for p in damaged}
        shutil.copytree(session_dir, out, ignore=lambda d, names: [n for n in names if n in skip])
    elif not in_place:
        raise ConfigError(
            "out",
            f"is missing: name a new session directory for the recovered copy of "
            f"{session_dir}, or recover it in place",
        )
    return (
        (p, recover_file(p, None if in_place else out / GRASP_DIR / p.name, in_place))
        for p in damaged
    )
