"""Reading traces, which are untrusted input.

Every failure is a :class:`TraceError` with one line saying what is wrong (exit code 2):
a missing or empty file, wrong magic, a cut or corrupt record, a record over the size limit,
an unknown or newer format, a message that violates its channel's schema. Nothing in a
trace is executed, imported or used as a path.
"""

from __future__ import annotations

import io
import json
import os
import stat
import struct
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import IO, Any, cast

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from pydantic import BaseModel, ValidationError

from ..errors import ReplayKitError
from ..journal.entries import (
    MAX_RECORD_BYTES,
    DeadlineEvent,
    Entry,
    FoxgloveLog,
    Manifest,
    ModeEvent,
    PortRecord,
    Summary,
    TagDigest,
)
from ..reactor import Tag
from .format import FORMAT_VERSION, MANIFEST, PORT_PREFIX, SUMMARY, model_for

#: Largest trace file replaykit opens (bytes).
MAX_TRACE_BYTES = 2 * 1024**3
MAGIC = b"\x89MCAP0\r\n"


class TraceError(ReplayKitError):
    """A trace cannot be used; the message says why in one line."""

    exit_code = 2

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}")


@dataclass
class Port:
    """One recorded output: the parsed record and its exact bytes."""

    record: PortRecord
    data: bytes


@dataclass
class Trace:
    """A trace read into memory."""

    path: str
    manifest: Manifest
    summary: Summary | None
    entries: list[Entry] = field(default_factory=list)
    ports: list[Port] = field(default_factory=list)
    digests: list[TagDigest] = field(default_factory=list)
    deadlines: list[DeadlineEvent] = field(default_factory=list)
    modes: list[ModeEvent] = field(default_factory=list)
    logs: list[FoxgloveLog] = field(default_factory=list)
    counts: Counter[str] = field(default_factory=Counter)
    truncated: str | None = None

    @property
    def end_tag(self) -> Tag:
        """The last complete tag."""
        if self.summary is not None:
            return Tag(self.summary.end_time, self.summary.end_microstep)
        if self.digests:
            d = self.digests[-1]
            return Tag(d.time, d.microstep)
        return Tag(0, 0)

    @property
    def final_digest(self) -> str:
        """Digest of the last complete tag."""
        return self.digests[-1].digest if self.digests else ""

    def ports_by_tag(self) -> dict[tuple[int, int], list[Port]]:
        """Output records grouped by tag, in recorded order."""
        out: dict[tuple[int, int], list[Port]] = {}
        for p in self.ports:
            out.setdefault((p.record.time, p.record.microstep), []).append(p)
        return out


def read_trace(path: str, *, tolerate_truncation: bool = False) -> Trace:
    """Read and validate a whole trace.

    With ``tolerate_truncation`` (used by recovery), a file cut short yields what its
    complete records hold, with :attr:`Trace.truncated` saying where it broke.
    """
    _check_file(path)
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise TraceError(path, "not an MCAP file (wrong magic bytes)")
        f.seek(0)
        bounded = _BoundedFile(f, os.fstat(f.fileno()).st_size)
        reader = StreamReader(
            cast(IO[bytes], bounded),  # it only ever calls read()
            validate_crcs=True,
            emit_chunks=True,
            record_size_limit=MAX_CHUNK_BYTES,
        )
        return _consume(path, _records(reader), tolerate_truncation)


#: Largest record (a chunk, in practice) replaykit reads, compressed or not (bytes).
MAX_CHUNK_BYTES = 4 * MAX_RECORD_BYTES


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
    length is shorter than its header as the whole rest of the chunk.
    """
    data = _inflate(chunk)
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise CRCValidationError(chunk.uncompressed_crc, zlib.crc32(data), chunk)
    stream = ReadDataStream(io.BytesIO(data))
    out: list[McapRecord] = []
    while stream.count < len(data):
        opcode = stream.read1()
        length = stream.read8()
        if length > len(data) - stream.count:
            raise _ImpossibleLength(f"a record in a chunk claims {length} bytes")
        start = stream.count
        if opcode == Opcode.CHANNEL:
            out.append(Channel.read(stream))
        elif opcode == Opcode.SCHEMA:
            out.append(Schema.read(stream))
        elif opcode == Opcode.MESSAGE:
            if length < _MESSAGE_HEADER:
                raise _ImpossibleLength(f"a message record of {length} bytes")
            out.append(Message.read(stream, length))
        if stream.count - start > length:
            raise _ImpossibleLength("a record in a chunk is longer than its length says")
        skip = length - (stream.count - start)
        if skip:
            stream.read(skip)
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


def _check_file(path: str) -> None:
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise TraceError(path, "no such file") from None
    except OSError as e:
        raise TraceError(path, f"cannot read: {e.strerror or e}") from None
    if stat.S_ISDIR(st.st_mode):
        raise TraceError(path, "is a directory, not a trace")
    if not stat.S_ISREG(st.st_mode):
        raise TraceError(path, "not a regular file (a trace is an MCAP file)")
    size = st.st_size
    if size == 0:
        raise TraceError(path, "empty file")
    if size > MAX_TRACE_BYTES:
        raise TraceError(path, f"{size} bytes is over the {MAX_TRACE_BYTES} byte limit")


def _consume(path: str, it: Iterator[McapRecord], tolerate: bool) -> Trace:
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, type[BaseModel]]] = {}
    manifest: Manifest | None = None
    summary: Summary | None = None
    found_footer = False
    collected: dict[str, list[Any]] = {
        "entries": [],
        "ports": [],
        "digests": [],
        "deadlines": [],
        "modes": [],
        "logs": [],
    }
    counts: Counter[str] = Counter()
    truncated: str | None = None
    while True:
        try:
            record = next(it)
        except StopIteration:
            break
        except (
            McapError,
            EOFError,
            ValueError,
            OSError,
            MemoryError,
            OverflowError,
            UnicodeDecodeError,
            KeyError,
            IndexError,
            TypeError,
            struct.error,
        ) as e:
            # The mcap reader raises many shapes of error on damaged input; all mean the
            # same to a user: this record is unreadable.
            problem = _describe_break(e)
            if tolerate:
                truncated = problem
                break
            hint = (
                ""
                if isinstance(e, _Unsupported)
                else (" (if the recording was cut short, try `replay recover`)")
            )
            raise TraceError(path, problem + hint) from None
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            model = model_for(record.topic)
            if model is None:
                raise TraceError(path, f"unknown channel {record.topic!r}: not a replaykit trace")
            if record.message_encoding != "json":
                raise TraceError(path, f"channel {record.topic} is not JSON-encoded")
            channels[record.id] = (record.topic, model)
        elif isinstance(record, Message):
            if record.channel_id not in channels:
                raise TraceError(path, f"message on undeclared channel id {record.channel_id}")
            topic, model = channels[record.channel_id]
            if len(record.data) > MAX_RECORD_BYTES:
                raise TraceError(path, f"message on {topic} exceeds {MAX_RECORD_BYTES} bytes")
            try:
                parsed = model.model_validate_json(record.data)
            except ValidationError as e:
                err = e.errors()[0]
                loc = ".".join(str(x) for x in err["loc"]) or "message"
                raise TraceError(
                    path, f"message on {topic} violates its schema: {loc}: {err['msg']}"
                ) from None
            _check_fields(path, topic, parsed)
            counts[topic] += 1
            if topic.startswith(PORT_PREFIX):
                assert isinstance(parsed, PortRecord)
                collected["ports"].append(Port(parsed, bytes(record.data)))
            elif topic.startswith("/journal/"):
                collected["entries"].append(parsed)
            elif topic == "/digest":
                collected["digests"].append(parsed)
            elif topic == "/events/deadline":
                collected["deadlines"].append(parsed)
            elif topic == "/events/mode":
                collected["modes"].append(parsed)
            elif topic == "/foxglove/log":
                collected["logs"].append(parsed)
        elif isinstance(record, Metadata):
            if record.name == MANIFEST:
                manifest = _parse_manifest(path, record.metadata)
            elif record.name == SUMMARY:
                summary = _parse_json_model(path, record.metadata, "summary", Summary)
                _check_summary(path, summary)
        elif isinstance(record, Footer):
            found_footer = True
        elif isinstance(record, Chunk | DataEnd):
            pass
    if manifest is None:
        raise TraceError(path, "no replaykit manifest: not a replaykit trace, or cut before it")
    if not found_footer and truncated is None:
        truncated = "file ends without a footer"
        if not tolerate:
            raise TraceError(path, "trace is cut short (no footer); try `replay recover`")
    return Trace(
        path=path,
        manifest=manifest,
        summary=summary,
        entries=collected["entries"],
        ports=collected["ports"],
        digests=collected["digests"],
        deadlines=collected["deadlines"],
        modes=collected["modes"],
        logs=collected["logs"],
        counts=counts,
        truncated=truncated,
    )


#: Integers in a trace are nanoseconds, counts and indexes: they fit MCAP's 64 bits.
_INT_RANGE = range(-(2**63), 2**63)


def _check_fields(path: str, topic: str, parsed: BaseModel) -> None:
    """What the models' types do not say: 64-bit integers, a port record's value present.

    An integer past 64 bits would overflow float arithmetic on the clock; a port record
    without ``value`` would validate (it defaults to None) while its bytes lack the field
    every consumer of the raw record reads.
    """
    for name, value in parsed:
        if type(value) is int and value not in _INT_RANGE:
            raise TraceError(
                path, f"message on {topic} violates its schema: {name}: outside the 64-bit range"
            )
    if isinstance(parsed, FoxgloveLog):
        stamp = parsed.timestamp
        if stamp.sec * 1_000_000_000 + stamp.nsec not in _INT_RANGE:
            raise TraceError(
                path, f"message on {topic} violates its schema: timestamp: outside the 64-bit range"
            )
    if isinstance(parsed, PortRecord) and "value" not in parsed.model_fields_set:
        raise TraceError(path, f"message on {topic} violates its schema: value: Field required")


def _check_summary(path: str, summary: Summary) -> None:
    """Counts and the end tag of a summary are non-negative 64-bit integers."""
    for name, value in summary:
        if type(value) is int and value not in range(2**63):
            raise TraceError(path, f"summary.{name}: not a non-negative 64-bit integer")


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
    if "CRC" in name:
        return "a chunk fails its CRC check (corrupt data)"
    if "RecordLength" in name:
        return "a record claims an impossible length (corrupt data)"
    return f"corrupt record ({name}{': ' + text[:80] if text else ''})"


def _parse_manifest(path: str, metadata: dict[str, str]) -> Manifest:
    raw = metadata.get("manifest")
    if raw is None:
        raise TraceError(path, "manifest metadata has no 'manifest' field")
    data = _load_json(path, raw, "manifest")
    if not isinstance(data, dict):
        raise TraceError(path, "manifest is not a JSON object")
    version = data.get("format_version")
    if isinstance(version, int) and not isinstance(version, bool) and version > FORMAT_VERSION:
        raise TraceError(
            path,
            f"trace format version {version} is newer than this replaykit "
            f"reads (up to {FORMAT_VERSION}); upgrade replaykit",
        )
    return _validate(path, data, "manifest", Manifest)


def _parse_json_model(path: str, metadata: dict[str, str], key: str, model: type[Any]) -> Any:
    raw = metadata.get(key)
    if raw is None:
        raise TraceError(path, f"{key} metadata has no '{key}' field")
    return _validate(path, _load_json(path, raw, key), key, model)


#: Deepest nesting of lists and objects replaykit accepts in metadata JSON (the manifest's
#: scenario config needs about six levels; pydantic refuses messages past about 255).
MAX_JSON_DEPTH = 100


def _load_json(path: str, raw: str, what: str) -> Any:
    """``json.loads`` of a metadata value, refusing bad JSON and deep nesting in one line."""
    try:
        data = json.loads(raw)
    except RecursionError:
        raise TraceError(path, f"{what} nests deeper than {MAX_JSON_DEPTH} levels") from None
    except ValueError:
        raise TraceError(path, f"{what} is not valid JSON") from None
    if _depth(data) > MAX_JSON_DEPTH:
        raise TraceError(path, f"{what} nests deeper than {MAX_JSON_DEPTH} levels")
    return data


def _depth(data: Any) -> int:
    """Nesting depth of a JSON value, without recursion (stops counting past the limit)."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(data, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            children: Any = node.values()
        elif isinstance(node, list):
            children = node
        else:
            continue
        deepest = max(deepest, depth)
        if depth > MAX_JSON_DEPTH:
            break
        stack.extend((child, depth + 1) for child in children)
    return deepest


def _validate(path: str, data: Any, what: str, model: type[Any]) -> Any:
    try:
        return model.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(x) for x in err["loc"]) or what
        raise TraceError(path, f"{what}.{loc}: {err['msg']}") from None
