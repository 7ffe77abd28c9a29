"""Any MCAP file, read record by record without trusting it: what ``mcap info`` reports and
the structural checks of ``mcap doctor``.

:func:`scan` walks a file once, under the same limits as the trace reader (no record over
the size limit, chunks inflated to their declared size only, CRCs checked), and collects
the header, schemas, channels, per-channel message counts and log-time range, chunk
compression figures, the Statistics record and the counts of metadata and attachments. It
keeps reading past what it can judge: a problem becomes an :class:`Issue` (an error or a
warning) rather than an exception, except a break in the record stream itself, after
which nothing more can be read (:attr:`Scan.stopped`). ``on_message`` lets a caller look at
each message as it passes (the replaykit doctor does).

:func:`read_profile` reads only the header's profile, for deciding cheaply whether a file
is a replaykit trace at all.
"""

from __future__ import annotations

import io
import os
import stat
import struct
import zlib
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import IO, Any, Literal, cast

from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import CRCValidationError, StreamReader

from .reader import MAGIC, MAX_CHUNK_BYTES, _Broken, _check_file, _Fields

# Reading any MCAP file (compressed chunks included) under the trace reader's limits: the
# replaykit reader itself never inflates a chunk, since its format has none compressed.


class _ImpossibleLength(ValueError):
    """A length field claims more bytes than any record of a trace can have."""


class _Unsupported(ValueError):
    """A chunk compression replaykit cannot (or will not) read."""


class _BoundedFile:
    """A trace file whose reads never ask for more than a record can hold or the file has.

    The mcap reader trusts the length fields inside records and hands them to ``read``; a
    corrupt one claiming gigabytes would make the buffered reader allocate that much before
    finding out the file is short. Here a claim no record can hold (over the record size
    limit, or negative: a record shorter than its own header) is corrupt data and one past
    the end of the file a cut-short file, each raised before anything is allocated.
    """

    def __init__(self, f: IO[bytes], size: int) -> None:
        self._f = f
        self._size = size
        self._pos = f.tell()

    def read(self, n: int = -1) -> bytes:
        if n < 0 or n > MAX_CHUNK_BYTES:
            raise _ImpossibleLength(f"a length field claims {n} bytes")
        if n > self._size - self._pos:
            raise EOFError("record runs past the end of the file")
        data = self._f.read(n)
        self._pos += len(data)
        return data


def _records(reader: StreamReader) -> Iterator[McapRecord]:
    """The reader's records with every chunk opened here, under replaykit's limits."""
    for record in reader.records:
        if isinstance(record, Chunk):
            yield from _chunk_records(record)
        else:
            yield record


def _chunk_records(chunk: Chunk) -> list[McapRecord]:
    """The records of a chunk: bounded decompression, CRC check, then the framing.

    Replaces mcap's ``breakup_chunk``, which inflates a compressed chunk to whatever size
    it expands to (a few kilobytes of zstd can claim gigabytes) and reads a message whose
    length is shorter than its header as the whole rest of the chunk. Each record's fields
    are read inside its own length (bytes past them are skipped, as MCAP lets records grow).
    """
    data = _inflate(chunk)
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise CRCValidationError(chunk.uncompressed_crc, zlib.crc32(data), chunk)
    out: list[McapRecord] = []
    pos, n = 0, len(data)
    while pos < n:
        if n - pos < 9:
            raise _ImpossibleLength("a record in a chunk is cut short")
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body, end = pos + 9, pos + 9 + length
        if end > n:
            raise _ImpossibleLength(f"a record in a chunk claims {length} bytes")
        if opcode == Opcode.CHANNEL:
            f = _Fields("a channel", data, body, end)
            cid, sid = f.u16(), f.u16()
            topic, encoding = f.string(), f.string()
            out.append(
                Channel(
                    id=cid,
                    topic=topic,
                    message_encoding=encoding,
                    metadata=f.strings(),
                    schema_id=sid,
                )
            )
        elif opcode == Opcode.SCHEMA:
            f = _Fields("a schema", data, body, end)
            sid = f.u16()
            name, encoding = f.string(), f.string()
            out.append(Schema(id=sid, name=name, encoding=encoding, data=f.raw(f.u32())))
        elif opcode == Opcode.MESSAGE:
            if length < _MESSAGE_HEADER:
                raise _ImpossibleLength(f"a message record of {length} bytes")
            cid, sequence, log_time, publish_time = struct.unpack_from("<HIQQ", data, body)
            payload = data[body + _MESSAGE_HEADER : end]
            out.append(
                Message(
                    channel_id=cid,
                    log_time=log_time,
                    data=payload,
                    publish_time=publish_time,
                    sequence=sequence,
                )
            )
        pos = end
    return out


#: channel id (2), sequence (4), log time (8), publish time (8).
_MESSAGE_HEADER = 22


def _inflate(chunk: Chunk) -> bytes:
    """A chunk's records, decompressed to at most :data:`MAX_CHUNK_BYTES`."""
    if chunk.compression == "":
        return chunk.data
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise _ImpossibleLength(f"a chunk claims {chunk.uncompressed_size} uncompressed bytes")
    limit = chunk.uncompressed_size
    if chunk.compression == "zstd":
        try:
            import zstandard
        except ImportError:
            raise _Unsupported("zstd-compressed chunks need the zstandard package") from None
        try:
            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as r:
                data = r.read(limit + 1)
        except zstandard.ZstdError as e:
            raise _Unsupported(f"zstd chunk does not decompress: {e}") from None
    elif chunk.compression == "lz4":
        try:
            import lz4.frame  # type: ignore[import-untyped]
        except ImportError:
            raise _Unsupported("lz4-compressed chunks need the lz4 package") from None
        try:
            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=limit + 1)
        except RuntimeError as e:
            raise _Unsupported(f"lz4 chunk does not decompress: {e}") from None
    else:
        raise _Unsupported(f"unknown chunk compression {chunk.compression[:40]!r}")
    if len(data) != limit:
        raise _ImpossibleLength(f"a chunk inflates to other than its {limit} bytes")
    return bytes(data)


def _describe_break(e: BaseException) -> str:
    name = type(e).__name__
    text = str(e).splitlines()[0] if str(e) else ""
    if isinstance(e, EOFError) or "EndOfFile" in name:
        return "trace is cut short (truncated record)"
    if isinstance(e, struct.error):  # a record inside a chunk ends before its fields do
        return "a record is shorter than its fields (corrupt data)"
    if isinstance(e, _ImpossibleLength):
        return "a record claims an impossible length (corrupt data)"
    if isinstance(e, _Unsupported):
        return str(e)
    if isinstance(e, _Broken):  # a record's own fields (see the trace reader)
        return str(e)
    if "CRC" in name:
        return "a chunk fails its CRC check (corrupt data)"
    if "RecordLength" in name:
        return "a record claims an impossible length (corrupt data)"
    return f"corrupt record ({name}{': ' + text[:80] if text else ''})"


#: Longest profile string :func:`read_profile` accepts (a header is a few dozen bytes).
_MAX_PROFILE = 4096


@dataclass(frozen=True)
class Issue:
    """One finding: ``error`` (the file is wrong) or ``warning`` (legal, but suspect)."""

    severity: Literal["error", "warning"]
    message: str

    def to_json(self) -> dict[str, str]:
        """Plain data."""
        return {"severity": self.severity, "message": self.message}


@dataclass
class ChannelInfo:
    """A channel and what the scan saw on it."""

    id: int
    topic: str
    message_encoding: str
    schema_id: int
    metadata: dict[str, str]
    messages: int = 0


@dataclass
class Scan:
    """Everything one pass over an MCAP file found."""

    path: str
    size: int
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    messages: int = 0
    start_time: int | None = None
    end_time: int | None = None
    #: compression ("" for none) -> [chunks, compressed bytes, uncompressed bytes]
    chunks: dict[str, list[int]] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: int = 0
    statistics: Statistics | None = None
    data_end: bool = False
    footer: bool = False
    #: why the record stream could not be read to its end, or None
    stopped: str | None = None
    issues: list[Issue] = field(default_factory=list)

    @property
    def profile(self) -> str | None:
        """The header's profile (None without a readable header)."""
        return None if self.header is None else self.header.profile

    def error(self, message: str) -> None:
        """Record an error."""
        self.issues.append(Issue("error", message))

    def warn(self, message: str) -> None:
        """Record a warning."""
        self.issues.append(Issue("warning", message))

    @property
    def errors(self) -> list[Issue]:
        """The errors found."""
        return [i for i in self.issues if i.severity == "error"]

    def info(self) -> dict[str, Any]:
        """What ``mcap info`` reports, as plain data (counts are the scan's own)."""
        duration = (
            None
            if self.start_time is None or self.end_time is None
            else self.end_time - self.start_time
        )
        total_chunks = sum(c[0] for c in self.chunks.values())
        channels = []
        for cid in sorted(self.channels):
            ch = self.channels[cid]
            schema = self.schemas.get(ch.schema_id)
            channels.append(
                {
                    "id": cid,
                    "topic": ch.topic,
                    "messages": ch.messages,
                    "hz": (1e9 * ch.messages / duration) if duration else None,
                    "message_encoding": ch.message_encoding,
                    "metadata": dict(ch.metadata),
                    "schema": None if schema is None else schema.name,
                    "schema_encoding": None if schema is None else schema.encoding,
                    "schema_id": ch.schema_id,
                }
            )
        return {
            "path": self.path,
            "library": None if self.header is None else self.header.library,
            "profile": self.profile,
            "messages": self.messages,
            "start_time_ns": self.start_time,
            "end_time_ns": self.end_time,
            "duration_ns": duration,
            "compression": {
                (name or "none"): {
                    "chunks": n,
                    "of_chunks": total_chunks,
                    "compressed_bytes": packed,
                    "uncompressed_bytes": plain,
                }
                for name, (n, packed, plain) in sorted(self.chunks.items())
            },
            "channels": channels,
            "attachments": self.attachments,
            "metadata": len(self.metadata),
            "complete": self.stopped is None and self.footer,
            "stopped": self.stopped,
        }


def read_profile(path: str) -> str | None:
    """The profile in an MCAP file's header, or None if the file does not begin like MCAP
    (or is no regular file, or cannot be read). Reads a few hundred bytes at most."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return None  # opening a FIFO or a device could block or never end
        with open(path, "rb") as f:
            head = f.read(len(MAGIC) + 1 + 8 + 4)
            if len(head) < len(MAGIC) + 13 or not head.startswith(MAGIC):
                return None
            opcode = head[len(MAGIC)]
            (length,) = struct.unpack_from("<Q", head, len(MAGIC) + 1)
            (size,) = struct.unpack_from("<I", head, len(MAGIC) + 9)
            if opcode != 0x01 or size > _MAX_PROFILE or size + 4 > length:
                return None
            raw = f.read(size)
    except OSError:
        return None
    if len(raw) != size:
        return None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return None


#: Called with each message, its channel (None if undeclared) and the scan so far.
OnMessage = Callable[[Message, "ChannelInfo | None", Scan], None]


def scan(path: str, on_message: OnMessage | None = None) -> Scan:
    """Walk the MCAP file at ``path``; raises TraceError only if it cannot be opened at all
    (missing, a directory, empty, over the size limit) or does not begin with MCAP's magic."""
    from .reader import TraceError

    _check_file(path)
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise TraceError(path, "not an MCAP file (wrong magic bytes)")
        f.seek(0)
        size = os.fstat(f.fileno()).st_size
        result = Scan(path=path, size=size)
        reader = StreamReader(
            cast(IO[bytes], _BoundedFile(f, size)),
            validate_crcs=True,
            emit_chunks=True,
            record_size_limit=MAX_CHUNK_BYTES,
        )
        _walk(result, reader, on_message)
    return result


def _walk(s: Scan, reader: StreamReader, on_message: OnMessage | None) -> None:
    in_summary = False
    records = iter(reader.records)
    first = True
    while True:
        try:
            record = next(records)
        except StopIteration:
            break
        except Exception as e:  # the stream broke: nothing after this point can be read
            s.stopped = _describe_break(e)
            s.error(f"the record stream breaks after {s.messages} messages: {s.stopped}")
            return
        if first and not isinstance(record, Header):
            s.error(f"the first record is a {type(record).__name__}, not a Header")
        first = False
        if isinstance(record, Header):
            s.header = record
            if not record.library:
                s.warn("Header.library is empty: nothing names the software that wrote the file")
        elif isinstance(record, Schema):
            _schema(s, record, in_summary)
        elif isinstance(record, Channel):
            _channel(s, record, in_summary)
        elif isinstance(record, Message):
            _message(s, record, on_message)
        elif isinstance(record, Chunk):
            _chunk(s, record, on_message)
        elif isinstance(record, Metadata):
            if not in_summary:
                s.metadata.append(record)
        elif isinstance(record, Attachment):
            s.attachments += 1
        elif isinstance(record, Statistics):
            if s.statistics is not None:
                s.error("the file has more than one Statistics record")
            s.statistics = record
        elif isinstance(record, DataEnd):
            s.data_end = True
            in_summary = True
        elif isinstance(record, Footer):
            s.footer = True
    if not s.data_end:
        s.error("no DataEnd record: the file was cut short")
    if not s.footer:
        s.error("no Footer record: the file was cut short")
    _statistics(s)


def _schema(s: Scan, schema: Schema, in_summary: bool) -> None:
    if schema.id == 0:
        s.error("a Schema record uses id 0, which is reserved")
    if not schema.encoding and schema.data:
        s.error(f"schema {schema.id} has data but no encoding")
    previous = s.schemas.get(schema.id)
    if previous is not None and (previous.name, previous.encoding, previous.data) != (
        schema.name,
        schema.encoding,
        schema.data,
    ):
        s.error(f"two different Schema records share id {schema.id}")
    if in_summary:
        if previous is None:
            s.error(f"schema {schema.id} of the summary section is not in the data section")
        return
    s.schemas.setdefault(schema.id, schema)


def _channel(s: Scan, channel: Channel, in_summary: bool) -> None:
    previous = s.channels.get(channel.id)
    if previous is not None and (
        previous.topic,
        previous.message_encoding,
        previous.schema_id,
        previous.metadata,
    ) != (channel.topic, channel.message_encoding, channel.schema_id, dict(channel.metadata)):
        s.error(f"two different Channel records share id {channel.id}")
    if in_summary:
        if previous is None:
            s.error(f"channel {channel.id} of the summary section is not in the data section")
        return
    if channel.schema_id != 0 and channel.schema_id not in s.schemas:
        s.error(f"channel {channel.id} ({channel.topic}) names unknown schema {channel.schema_id}")
    if previous is None:
        s.channels[channel.id] = ChannelInfo(
            channel.id,
            channel.topic,
            channel.message_encoding,
            channel.schema_id,
            dict(channel.metadata),
        )


def _message(s: Scan, message: Message, on_message: OnMessage | None) -> None:
    channel = s.channels.get(message.channel_id)
    if channel is None:
        s.error(f"a message on channel {message.channel_id} comes before its Channel record")
    else:
        channel.messages += 1
    s.messages += 1
    t = message.log_time
    s.start_time = t if s.start_time is None else min(s.start_time, t)
    s.end_time = t if s.end_time is None else max(s.end_time, t)
    if on_message is not None:
        on_message(message, channel, s)


def _chunk(s: Scan, chunk: Chunk, on_message: OnMessage | None) -> None:
    figures = s.chunks.setdefault(chunk.compression, [0, 0, 0])
    figures[0] += 1
    figures[1] += len(chunk.data)
    figures[2] += chunk.uncompressed_size
    try:
        inner = _chunk_records(chunk)
    except Exception as e:  # one bad chunk: say so and go on with the next record
        s.error(f"chunk {sum(c[0] for c in s.chunks.values())}: {_describe_break(e)}")
        return
    times = []
    for record in inner:
        if isinstance(record, Schema):
            _schema(s, record, False)
        elif isinstance(record, Channel):
            _channel(s, record, False)
        elif isinstance(record, Message):
            times.append(record.log_time)
            _message(s, record, on_message)
    if times and (min(times), max(times)) != (chunk.message_start_time, chunk.message_end_time):
        s.error(
            f"a chunk claims log times {chunk.message_start_time}..{chunk.message_end_time} "
            f"but holds {min(times)}..{max(times)}"
        )


def _statistics(s: Scan) -> None:
    """The Statistics record must agree with what the file holds."""
    st = s.statistics
    if st is None:
        if s.footer:
            s.warn("no Statistics record: readers must scan the whole file for counts")
        return
    counted = Counter({cid: ch.messages for cid, ch in s.channels.items() if ch.messages})
    claims: list[tuple[str, int, int | None]] = [
        ("message_count", st.message_count, s.messages),
        ("channel_count", st.channel_count, len(s.channels)),
        ("schema_count", st.schema_count, len(s.schemas)),
        ("chunk_count", st.chunk_count, sum(c[0] for c in s.chunks.values())),
        ("metadata_count", st.metadata_count, len(s.metadata)),
        ("attachment_count", st.attachment_count, s.attachments),
    ]
    if s.messages:
        claims.append(("message_start_time", st.message_start_time, s.start_time))
        claims.append(("message_end_time", st.message_end_time, s.end_time))
    for name, claimed, actual in claims:
        if claimed != actual:
            s.error(f"Statistics.{name} says {claimed}, the file has {actual}")
    listed = Counter({k: v for k, v in st.channel_message_counts.items() if v})
    if listed != counted:
        wrong = sorted(set(listed) ^ set(counted) | {k for k in listed if listed[k] != counted[k]})
        s.error(
            f"Statistics.channel_message_counts disagree with the file for channel {wrong[0]}: "
            f"{listed.get(wrong[0], 0)} claimed, {counted.get(wrong[0], 0)} found"
        )
