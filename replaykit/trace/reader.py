"""Reading traces, which are untrusted input.

Every failure is a :class:`TraceError` with one line saying what is wrong (exit code 2):
a missing or empty file, wrong magic, a cut or corrupt record, a record or a file over a
bound, an unknown or older or newer format, a record the format does not have, a message
that violates its channel's schema (checked in pydantic's strict mode: no string for a
number, no float for an integer). Nothing in a trace is executed, imported or used as a path.

The reader walks the MCAP framing itself, so every bound holds for the whole file: its
size, the number of records, chunk sizes, attachments; chunks are never decompressed (the
format stores them uncompressed), so no record can inflate. An attachment (an LF program's
source, for people to read) is kept as bytes to show, never parsed, run or opened. What
the reader accepts is still only what the trace *says*: :mod:`replaykit.replay.verify`
proves it.
"""

from __future__ import annotations

import io
import json
import mmap
import os
import stat
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.records import Attachment, Channel, Chunk, Header, Metadata, Schema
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
    Signature,
    Summary,
    TagDigest,
)
from ..reactor import Tag
from .format import (
    DIGEST,
    FORMAT_VERSION,
    MANIFEST,
    MAX_ATTACHMENT_BYTES,
    MAX_ATTACHMENT_NAME,
    MAX_ATTACHMENTS,
    PORT_PREFIX,
    PROFILE,
    SIGNATURE,
    SUMMARY,
    model_for,
)

MAGIC = b"\x89MCAP0\r\n"
#: Largest trace file replaykit opens (bytes).
MAX_TRACE_BYTES = 1024**3
#: Largest record (a chunk, in practice) replaykit reads (bytes).
MAX_CHUNK_BYTES = 4 * MAX_RECORD_BYTES
#: Most records (of any kind, inside chunks included) a trace may have: about 50 minutes of
#: the driving coach, and a bound any file reaches within seconds and a few hundred MB.
MAX_RECORDS = 300_000

# MCAP opcodes.
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_METADATA, _DATA_END, _ATTACHMENT, _ATTACHMENT_INDEX = 0x0C, 0x0F, 0x09, 0x0A
#: Index and summary records: the reader passes over them (verify proves them byte for byte).
_INDEXES = frozenset({0x07, 0x08, _ATTACHMENT_INDEX, 0x0B, 0x0D, 0x0E})
#: channel id (2), sequence (4), log time (8), publish time (8).
_MESSAGE_HEADER = 22
_message_header = struct.Struct("<HIQQ").unpack_from
_u64 = struct.Struct("<Q").unpack_from


class TraceError(ReplayKitError):
    """A trace cannot be used; the message says why in one line."""

    exit_code = 2

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}")


class RawMessage(NamedTuple):
    """One message as the file holds it."""

    topic: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


class TraceAttachment(NamedTuple):
    """A file the trace carries for people to read: bytes to show, never to run or open."""

    name: str
    media_type: str
    data: bytes


@dataclass
class RecordedOutput:
    """One recorded output: the parsed record and its exact bytes."""

    record: PortRecord
    data: bytes


@dataclass
class Trace:
    """A trace read into memory: what it says, not yet proven (see ``replay verify``)."""

    path: str
    manifest: Manifest
    summary: Summary | None
    entries: list[Entry] = field(default_factory=list)
    ports: list[RecordedOutput] = field(default_factory=list)
    digests: list[TagDigest] = field(default_factory=list)
    deadlines: list[DeadlineEvent] = field(default_factory=list)
    modes: list[ModeEvent] = field(default_factory=list)
    logs: list[FoxgloveLog] = field(default_factory=list)
    signatures: list[Signature] = field(default_factory=list)
    #: The program's files the trace carries (what verify's re-recording writes too).
    attachments: list[TraceAttachment] = field(default_factory=list)
    counts: Counter[str] = field(default_factory=Counter)
    truncated: str | None = None
    #: Every message, in file order.
    messages: list[RawMessage] = field(default_factory=list)
    #: The file's bytes, mapped (verify compares them with a re-recording).
    raw: bytes | mmap.mmap = b""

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

    def ports_by_tag(self) -> dict[tuple[int, int], list[RecordedOutput]]:
        """Output records grouped by tag, in recorded order."""
        out: dict[tuple[int, int], list[RecordedOutput]] = {}
        for p in self.ports:
            out.setdefault((p.record.time, p.record.microstep), []).append(p)
        return out


def read_trace(
    path: str, *, tolerate_truncation: bool = False, version: int = FORMAT_VERSION
) -> Trace:
    """Read and validate a whole trace.

    With ``tolerate_truncation`` (used by recovery), a file cut short or damaged part way
    yields what its complete records before the damage hold, with :attr:`Trace.truncated`
    saying where it broke. ``version=1`` reads a format-1 trace (only ``replay upgrade``
    does, to prove and convert it).
    """
    _check_file(path)
    try:
        with open(path, "rb") as f:
            # Mapped, not read: pages are touched only as records are walked, so a sparse
            # or zero-filled file costs nothing before its first bad record is refused.
            raw = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError) as e:
        raise TraceError(path, f"cannot read: {getattr(e, 'strerror', None) or e}") from None
    if len(raw) > MAX_TRACE_BYTES:
        raise TraceError(path, f"{len(raw)} bytes is over the {MAX_TRACE_BYTES} byte limit")
    if raw[: len(MAGIC)] != MAGIC:
        raise TraceError(path, "not an MCAP file (wrong magic bytes)")
    try:
        return _Reader(path, raw, tolerate_truncation, version).read()
    except MemoryError:
        raise TraceError(path, "not enough memory to read it") from None


def _check_file(path: str) -> None:
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise TraceError(path, "no such file") from None
    except OSError as e:
        raise TraceError(path, f"cannot read: {e.strerror or e}") from None
    except ValueError:  # e.g. a NUL byte in the path
        raise TraceError(path, "not a usable path") from None
    if stat.S_ISDIR(st.st_mode):
        raise TraceError(path, "is a directory, not a trace")
    if not stat.S_ISREG(st.st_mode):
        raise TraceError(path, "not a regular file (a trace is an MCAP file)")
    size = st.st_size
    if size == 0:
        raise TraceError(path, "empty file")
    if size > MAX_TRACE_BYTES:
        raise TraceError(path, f"{size} bytes is over the {MAX_TRACE_BYTES} byte limit")


class _Broken(Exception):
    """The framing is damaged (or cut short) here."""

    def __init__(self, problem: str) -> None:
        super().__init__(problem)
        self.problem = problem


class _Refused(Exception):
    """Well-formed MCAP that is not the replaykit format (never tolerated)."""


_NAMES = {
    _HEADER: "header",
    _FOOTER: "footer",
    _SCHEMA: "schema",
    _CHANNEL: "channel",
    _MESSAGE: "message",
    _CHUNK: "chunk",
    _METADATA: "metadata",
    _DATA_END: "data end",
    _ATTACHMENT: "attachment",
    _ATTACHMENT_INDEX: "attachment index",
}


class _Exact(ReadDataStream):
    """A record's fields, each read whole: a length field claiming more than the record
    holds is damage (mcap's stream would hand back a shorter read)."""

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise _Broken("a length field inside a record claims more than the record holds")
        return data


class _Reader:
    """One pass over the framing of a trace held in memory."""

    def __init__(self, path: str, raw: bytes | mmap.mmap, tolerate: bool, version: int) -> None:
        self.version = version
        self.path = path
        self.raw = raw
        self.tolerate = tolerate
        self.records = 0
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, tuple[str, type[BaseModel]]] = {}
        self.manifest: Manifest | None = None
        self.summary: Summary | None = None
        self.header = False
        self.data_ended = False
        #: A schema, channel or chunk has been read: no attachment may follow.
        self.defined = False
        self.attachments: list[TraceAttachment] = []
        self.attachment_bytes = 0
        self.trace_lists: dict[str, list[Any]] = {
            "entries": [],
            "ports": [],
            "digests": [],
            "deadlines": [],
            "modes": [],
            "logs": [],
            "signatures": [],
        }
        self.messages: list[RawMessage] = []
        self.counts: Counter[str] = Counter()

    def fail(self, problem: str) -> TraceError:
        return TraceError(self.path, problem)

    def read(self) -> Trace:
        truncated: str | None = None
        try:
            self._walk()
        except _Refused as e:
            raise self.fail(str(e)) from None
        except _Broken as e:
            if not self.tolerate:
                hint = " (if the recording was cut short, try `replay recover`)"
                raise self.fail(e.problem + hint) from None
            truncated = e.problem
        if self.manifest is None:
            raise self.fail("no replaykit manifest: not a replaykit trace, or cut before it")
        lists = self.trace_lists
        return Trace(
            path=self.path,
            manifest=self.manifest,
            summary=self.summary,
            entries=lists["entries"],
            ports=lists["ports"],
            digests=lists["digests"],
            deadlines=lists["deadlines"],
            modes=lists["modes"],
            logs=lists["logs"],
            signatures=lists["signatures"],
            attachments=self.attachments,
            counts=self.counts,
            truncated=truncated,
            messages=self.messages,
            raw=self.raw,
        )

    def _count(self, n: int = 1) -> None:
        self.records += n
        if self.records > MAX_RECORDS:
            raise _Refused(f"more than {MAX_RECORDS} records (the limit a trace may have)")

    def _walk(self) -> None:
        raw = self.raw
        n = len(raw)
        pos = len(MAGIC)
        while True:
            if pos == n:
                raise _Broken("trace is cut short (no footer)")
            if n - pos < 9:
                raise _Broken("trace is cut short (truncated record)")
            op = raw[pos]
            (length,) = _u64(raw, pos + 1)
            body, end = pos + 9, pos + 9 + length
            if length > MAX_CHUNK_BYTES:
                raise _Broken(
                    f"a record claims an impossible length: {length} bytes, over the "
                    f"{MAX_CHUNK_BYTES} byte limit (corrupt data)"
                )
            if end > n:
                raise _Broken("trace is cut short (truncated record)")
            self._count()
            if not self.header and op != _HEADER:
                raise _Refused("the file does not start with an MCAP header")
            if op in (_CHUNK, _SCHEMA, _CHANNEL, _MESSAGE):
                self.defined = True
            if op == _CHUNK:
                self._chunk(body, end, pos)
            elif op == _FOOTER:
                if raw[end:] != MAGIC:
                    raise _Broken("the file does not end with the MCAP magic after its footer")
                return
            elif op in _INDEXES:
                pass
            elif op == _DATA_END:
                self.data_ended = True
            elif op == _METADATA:
                self._metadata(body, end)
            elif op == _HEADER:
                self._header(body, end)
            elif op in (_SCHEMA, _CHANNEL):
                if not self.data_ended:  # the summary section repeats them: proven by verify
                    self._definition(op, raw, body, end)
            elif op == _MESSAGE:
                self._message(raw, body, end)
            elif op == _ATTACHMENT:
                self._attachment(body, end)
            else:
                raise _Refused(f"a record of unknown type {op:#04x} at byte {pos}")
            pos = end

    def _stream(self, body: int, end: int) -> ReadDataStream:
        return _Exact(io.BytesIO(self.raw[body:end]))

    def _parse(self, what: str, body: int, end: int, read: Any) -> Any:
        stream = self._stream(body, end)
        try:
            record = read(stream)
        except (MemoryError, _Broken):
            raise
        except Exception:  # struct.error, UnicodeDecodeError, mcap's EndOfFile...
            raise _Broken(f"a {what} record is shorter than its fields (corrupt data)") from None
        if stream.count != end - body:
            raise _Broken(f"a {what} record's fields do not fill its length (corrupt data)")
        return record

    def _header(self, body: int, end: int) -> None:
        if self.header:
            raise _Refused("a second MCAP header")
        header: Header = self._parse("header", body, end, Header.read)
        if header.profile != PROFILE:
            raise _Refused(f"MCAP profile {header.profile[:40]!r}: not a replaykit trace")
        self.header = True

    def _chunk(self, body: int, end: int, at: int) -> None:
        if self.data_ended:
            raise _Refused("a chunk after the data section")
        if self.summary is not None and self.version >= 2:
            raise _Refused("records after the summary")
        chunk: Chunk = self._parse("chunk", body, end, Chunk.read)
        if chunk.compression != "":
            raise _Refused(
                f"a {chunk.compression[:20]!r}-compressed chunk: the replaykit format stores "
                "chunks uncompressed"
            )
        data = chunk.data
        if chunk.uncompressed_size != len(data):
            raise _Broken("a chunk's size field disagrees with its data (corrupt data)")
        if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
            raise _Broken("a chunk fails its CRC check (corrupt data)")
        self._inner(bytes(data))

    def _inner(self, data: bytes) -> None:
        pos, n = 0, len(data)
        while pos < n:
            if n - pos < 9:
                raise _Broken("a record in a chunk is cut short (corrupt data)")
            op = data[pos]
            (length,) = _u64(data, pos + 1)
            body, end = pos + 9, pos + 9 + length
            if end > n:
                raise _Broken("a record in a chunk claims more bytes than the chunk has")
            self._count()
            if op == _MESSAGE:
                self._message(data, body, end)
            elif op in (_SCHEMA, _CHANNEL):
                self._definition(op, data, body, end)
            else:
                name = _NAMES.get(op, f"unknown type {op:#04x}")
                raise _Refused(f"a {name} record inside a chunk")
            pos = end

    def _definition(self, op: int, data: bytes | mmap.mmap, body: int, end: int) -> None:
        stream = _Exact(io.BytesIO(data[body:end]))
        what = "schema" if op == _SCHEMA else "channel"
        try:
            record = Schema.read(stream) if op == _SCHEMA else Channel.read(stream)
        except (MemoryError, _Broken):
            raise
        except Exception:  # struct.error, UnicodeDecodeError, mcap's EndOfFile...
            raise _Broken(f"a {what} record is shorter than its fields (corrupt data)") from None
        if stream.count != end - body:
            raise _Broken(f"a {what} record's fields do not fill its length (corrupt data)")
        if isinstance(record, Schema):
            self.schemas[record.id] = record
            return
        model = model_for(record.topic)
        if model is None:
            raise _Refused(f"unknown channel {record.topic[:80]!r}: not a replaykit trace")
        if record.message_encoding != "json":
            raise _Refused(f"channel {record.topic[:80]!r} is not JSON-encoded")
        self.channels[record.id] = (record.topic, model)

    def _message(self, data: bytes | mmap.mmap, body: int, end: int) -> None:
        if end - body < _MESSAGE_HEADER:
            raise _Broken(f"a message record of {end - body} bytes (corrupt data)")
        if self.manifest is None:
            raise _Refused("a message before the manifest")
        if self.data_ended or (self.summary is not None and self.version >= 2):
            raise _Refused("records after the summary")
        channel_id, sequence, log_time, publish_time = _message_header(data, body)
        payload = data[body + _MESSAGE_HEADER : end]
        known = self.channels.get(channel_id)
        if known is None:
            raise _Refused(f"message on undeclared channel id {channel_id}")
        topic, model = known
        if len(payload) > MAX_RECORD_BYTES:
            raise _Refused(f"message on {topic} exceeds {MAX_RECORD_BYTES} bytes")
        try:
            parsed = model.model_validate_json(payload, strict=True)
        except ValidationError as e:
            err = e.errors()[0]
            loc = ".".join(str(x) for x in err["loc"]) or "message"
            raise _Refused(f"message on {topic} violates its schema: {loc}: {err['msg']}") from None
        _check_fields(topic, parsed)
        self.counts[topic] += 1
        self.messages.append(RawMessage(topic, log_time, publish_time, sequence, payload))
        lists = self.trace_lists
        if topic.startswith(PORT_PREFIX):
            lists["ports"].append(RecordedOutput(parsed, payload))  # type: ignore[arg-type]
        elif topic.startswith("/journal/"):
            lists["entries"].append(parsed)
        elif topic == DIGEST:
            lists["digests"].append(parsed)
        elif topic == "/events/deadline":
            lists["deadlines"].append(parsed)
        elif topic == "/events/mode":
            lists["modes"].append(parsed)
        elif topic == "/foxglove/log":
            lists["logs"].append(parsed)
        elif topic == SIGNATURE:
            lists["signatures"].append(parsed)

    def _attachment(self, body: int, end: int) -> None:
        """A program file the recorder writes right after the manifest: bounded, kept as
        bytes (verify proves it is the named source's)."""
        if self.manifest is None or self.defined or self.data_ended:
            raise _Refused("an attachment outside its place (right after the manifest)")
        if len(self.attachments) == MAX_ATTACHMENTS:
            raise _Refused(f"more than {MAX_ATTACHMENTS} attachments (the limit a trace may have)")
        record: Attachment = self._parse("attachment", body, end, Attachment.read)
        (crc,) = struct.unpack_from("<I", self.raw, end - 4)
        if crc != 0 and zlib.crc32(self.raw[body : end - 4]) != crc:
            raise _Broken("an attachment fails its CRC check (corrupt data)")
        self.attachment_bytes += len(record.data)
        if self.attachment_bytes > MAX_ATTACHMENT_BYTES:
            raise _Refused(
                f"attachments over {MAX_ATTACHMENT_BYTES} bytes in all (the limit a trace may have)"
            )
        for what, text in (("name", record.name), ("media type", record.media_type)):
            if not text or len(text) > MAX_ATTACHMENT_NAME:
                raise _Refused(
                    f"an attachment {what} that is empty or over {MAX_ATTACHMENT_NAME} characters"
                )
        self.attachments.append(TraceAttachment(record.name, record.media_type, bytes(record.data)))

    def _metadata(self, body: int, end: int) -> None:
        record: Metadata = self._parse("metadata", body, end, Metadata.read)
        if self.data_ended:
            raise _Refused("metadata after the data section")
        if record.name == MANIFEST:
            if self.manifest is not None:
                raise _Refused("a second manifest")
            if self.records != 2:  # the header, then this
                raise _Refused("the manifest is not the first record after the header")
            self.manifest = _parse_manifest(self.path, record.metadata, self.version)
        elif record.name == SUMMARY:
            if self.summary is not None:
                raise _Refused("a second summary")
            if self.manifest is None:
                raise _Refused("a summary before the manifest")
            summary: Summary = _parse_json_model(self.path, record.metadata, "summary", Summary)
            _check_summary(self.path, summary)
            self.summary = summary
        else:
            raise _Refused(f"metadata {record.name[:40]!r}: not part of the replaykit format")


#: Integers in a trace are nanoseconds, counts and indexes: they fit MCAP's 64 bits.
_INT_RANGE = range(-(2**63), 2**63)


def _check_fields(topic: str, parsed: BaseModel) -> None:
    """What the models' types do not say: 64-bit integers, a port record's value present.

    An integer past 64 bits would overflow float arithmetic on the clock; a port record
    without ``value`` would validate (it defaults to None) while its bytes lack the field
    every consumer of the raw record reads.
    """
    for name, value in parsed.__dict__.items():  # the fields (pydantic's iterator is slow)
        if type(value) is int and value not in _INT_RANGE:
            raise _Refused(
                f"message on {topic} violates its schema: {name}: outside the 64-bit range"
            )
    if isinstance(parsed, FoxgloveLog):
        stamp = parsed.timestamp
        if stamp.sec * 1_000_000_000 + stamp.nsec not in _INT_RANGE:
            raise _Refused(
                f"message on {topic} violates its schema: timestamp: outside the 64-bit range"
            )
    if isinstance(parsed, PortRecord) and "value" not in parsed.model_fields_set:
        raise _Refused(f"message on {topic} violates its schema: value: Field required")


def _check_summary(path: str, summary: Summary) -> None:
    """Counts and the end tag of a summary are non-negative 64-bit integers."""
    for name, value in summary:
        if type(value) is int and value not in range(2**63):
            raise TraceError(path, f"summary.{name}: not a non-negative 64-bit integer")


def _parse_manifest(path: str, metadata: dict[str, str], expected: int) -> Manifest:
    raw = metadata.get("manifest")
    if raw is None:
        raise TraceError(path, "manifest metadata has no 'manifest' field")
    data = _load_json(path, raw, "manifest")
    if not isinstance(data, dict):
        raise TraceError(path, "manifest is not a JSON object")
    version = data.get("format_version")
    if isinstance(version, int) and not isinstance(version, bool):
        if version > FORMAT_VERSION:
            raise TraceError(
                path,
                f"trace format version {version} is newer than this replaykit "
                f"reads (up to {FORMAT_VERSION}); upgrade replaykit",
            )
        if version != expected and expected != FORMAT_VERSION:
            raise TraceError(path, f"trace format version {version}, not {expected}")
        if version < expected:
            raise TraceError(
                path,
                f"trace format version {version}: its digests do not cover the inputs, so "
                f"it cannot be proven; convert it with `replay upgrade {os.path.basename(path)}"
                " -o NEW.mcap` (which replays and re-records it)",
            )
    return _validate(path, raw, "manifest", Manifest)


def _parse_json_model(path: str, metadata: dict[str, str], key: str, model: type[Any]) -> Any:
    raw = metadata.get(key)
    if raw is None:
        raise TraceError(path, f"{key} metadata has no '{key}' field")
    _load_json(path, raw, key)
    return _validate(path, raw, key, model)


#: Deepest nesting of lists and objects replaykit accepts in metadata JSON (the manifest's
#: scenario config needs about six levels; pydantic refuses messages past about 255).
MAX_JSON_DEPTH = 100


def _load_json(path: str, raw: str, what: str) -> Any:
    """``json.loads`` of a metadata value, refusing bad JSON, deep nesting and text that is
    not Unicode (a lone surrogate escape) in one line."""
    try:
        data = json.loads(raw)
    except RecursionError:
        raise TraceError(path, f"{what} nests deeper than {MAX_JSON_DEPTH} levels") from None
    except ValueError:
        raise TraceError(path, f"{what} is not valid JSON") from None
    if _depth(data) > MAX_JSON_DEPTH:
        raise TraceError(path, f"{what} nests deeper than {MAX_JSON_DEPTH} levels")
    try:
        json.dumps(data, ensure_ascii=False).encode()
    except UnicodeEncodeError:
        raise TraceError(
            path, f"{what} holds a lone surrogate (\\ud800-\\udfff): not text"
        ) from None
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


def _validate(path: str, raw: str, what: str, model: type[Any]) -> Any:
    try:
        return model.model_validate_json(raw, strict=True)
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(x) for x in err["loc"]) or what
        raise TraceError(path, f"{what}.{loc}: {err['msg']}") from None
