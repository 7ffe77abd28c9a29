"""Reading traces, which are untrusted input.

Every failure is a :class:`TraceError` with one line saying what is wrong (exit code 2):
a missing or empty file, wrong magic, a cut or corrupt record, a record or a file over a
bound, an unknown or older or newer format, a record the format does not have, a message
that violates its channel's schema (checked in pydantic's strict mode: no string for a
number, no float for an integer). Nothing in a trace is executed, imported or used as a path.

The reader walks the MCAP framing itself, reading each record's fields with ``struct``, so
every bound holds for the whole file: its size, the number of records, chunk sizes,
attachments; chunks are never decompressed (the format stores them uncompressed), so no
record can inflate. An attachment (an LF program's source, for people to read) is kept as
bytes to show, never parsed, run or opened. What the reader accepts is still only what the
trace *says*: :mod:`replaykit.replay.verify` proves it.

Every message passes through one loop (:meth:`_Reader._inner`): its channel's pydantic
validator in strict mode, then its integer fields checked against 64 bits at once; the
check that names the field runs only for a message that may fail it. The cyclic garbage
collector is paused during a read: nothing a read makes is cyclic, and walking the records
made so far again and again was a sixth of its time.
"""

from __future__ import annotations

import functools
import gc
import json
import mmap
import operator
import os
import stat
import struct
import zlib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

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
_TOO_MANY = f"more than {MAX_RECORDS} records (the limit a trace may have)"

# MCAP opcodes.
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_METADATA, _DATA_END, _ATTACHMENT, _ATTACHMENT_INDEX = 0x0C, 0x0F, 0x09, 0x0A
#: Index and summary records: the reader passes over them (verify proves them byte for byte).
_INDEXES = frozenset({0x07, 0x08, _ATTACHMENT_INDEX, 0x0B, 0x0D, 0x0E})
#: channel id (2), sequence (4), log time (8), publish time (8).
_MESSAGE_HEADER = 22
_message_header = struct.Struct("<HIQQ").unpack_from
_u16 = struct.Struct("<H").unpack_from
_u32 = struct.Struct("<I").unpack_from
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


class RecordedOutput(NamedTuple):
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
    #: Port topic -> its channel's schema (name, text), as the file has them.
    port_schemas: dict[str, tuple[str, bytes]] = field(default_factory=dict)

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
    saying where it broke. ``version=1`` reads a format-1 trace, and ``version=OLDER``
    one of any older format (only ``replay upgrade`` does, to prove and convert it).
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
    # A read makes a few objects per message, none of them in a cycle: the cyclic
    # collector would only walk them over and over (a sixth of the time of a read).
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _Reader(path, raw, tolerate_truncation, version).read()
    except MemoryError:
        raise TraceError(path, "not enough memory to read it") from None
    finally:
        if collecting:
            gc.enable()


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


class _Fields:
    """The fields of one record, ``data[pos:end]``, read in order, each whole.

    A field that starts where the record ends is a record shorter than its fields; one that
    starts inside it but claims more than is left is a length field claiming too much.
    Strings must be UTF-8. Nothing is copied but the fields asked for.
    """

    __slots__ = ("data", "end", "pos", "what")

    def __init__(self, what: str, data: bytes | mmap.mmap, pos: int, end: int) -> None:
        self.what = what
        self.data = data
        self.pos = pos
        self.end = end

    def _take(self, n: int) -> int:
        start = self.pos
        left = self.end - start
        if n > left:
            if left == 0:
                raise _Broken(f"{self.what} record is shorter than its fields (corrupt data)")
            raise _Broken("a length field inside a record claims more than the record holds")
        self.pos = start + n
        return start

    def u16(self) -> int:
        return int(_u16(self.data, self._take(2))[0])

    def u32(self) -> int:
        return int(_u32(self.data, self._take(4))[0])

    def u64(self) -> int:
        return int(_u64(self.data, self._take(8))[0])

    def raw(self, n: int) -> bytes:
        start = self._take(n)
        return self.data[start : start + n]

    def string(self) -> str:
        raw = self.raw(self.u32())
        try:
            return raw.decode()
        except UnicodeDecodeError:
            raise _Broken(f"{self.what} record is not UTF-8 text (corrupt data)") from None

    def strings(self) -> dict[str, str]:
        """A map of strings: its byte length, then key and value pairs (the last pair may
        run past the length, as mcap's own reader allows; the record's length still holds)."""
        stop = self.u32() + self.pos
        out: dict[str, str] = {}
        while self.pos < stop:
            key = self.string()
            out[key] = self.string()
        return out

    def done(self) -> None:
        if self.pos != self.end:
            raise _Broken(f"{self.what} record's fields do not fill its length (corrupt data)")


#: Integers in a trace are nanoseconds, counts and indexes: they fit MCAP's 64 bits.
_INT_RANGE = range(-(2**63), 2**63)
_INT_MIN, _INT_END = -(2**63), 2**63


class _Plan(NamedTuple):
    """Where a model's fields may hold an integer: the integer fields (read at once) and
    the fields of any type."""

    ints: Callable[[dict[str, Any]], tuple[int, ...]]
    anys: tuple[str, ...]


@functools.cache
def _plan(model: type[BaseModel]) -> _Plan:
    ints = [n for n, f in model.model_fields.items() if f.annotation is int]
    anys = tuple(n for n, f in model.model_fields.items() if f.annotation is Any)
    # Every model has two integer fields at least (time and microstep, or level and line),
    # so the getter returns a tuple.
    return _Plan(operator.itemgetter(*ints), anys)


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


def _big(names: tuple[str, ...], fields: dict[str, Any]) -> bool:
    """Whether a field of any type (a reply, a port's value) holds an integer past 64 bits."""
    for name in names:
        value = fields[name]
        if type(value) is int and value not in _INT_RANGE:
            return True
    return False


class _Channel(NamedTuple):
    """A declared channel: its topic, its model's validator and fields to check, and the
    list of the trace its records go to."""

    topic: str
    validate: Callable[..., Any]
    #: The values of the model's integer fields, and the names of its fields of any type.
    ints: Callable[[dict[str, Any]], tuple[int, ...]]
    anys: tuple[str, ...]
    keep: Callable[[Any], None]
    #: 1 a port (its records keep their bytes and must have a value), 2 ``/foxglove/log``
    #: (a timestamp in 64 bits), 0 any other.
    kind: int


class _Reader:
    """One pass over the framing of a trace held in memory."""

    def __init__(self, path: str, raw: bytes | mmap.mmap, tolerate: bool, version: int) -> None:
        self.version = version
        self.path = path
        self.raw = raw
        self.tolerate = tolerate
        self.records = 0
        self.schemas: dict[int, tuple[str, bytes]] = {}
        self.channels: dict[int, _Channel] = {}
        self.port_schemas: dict[str, tuple[str, bytes]] = {}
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
                raise self.fail(f"{e}{hint}") from None
            truncated = str(e)
        self.counts.update(map(_topic, self.messages))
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
            port_schemas=self.port_schemas,
        )

    def _count(self) -> None:
        self.records += 1
        if self.records > MAX_RECORDS:
            raise _Refused(_TOO_MANY)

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
            if not self.header and op != _HEADER:
                raise _Refused("the file does not start with an MCAP header")
            if op != _MESSAGE:  # a message is counted with the records of chunks
                self._count()
            if op in (_CHUNK, _SCHEMA, _CHANNEL, _MESSAGE):
                self.defined = True
            if op == _CHUNK:
                self._chunk(body, end)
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
                self._inner(raw[pos:end])
            elif op == _ATTACHMENT:
                self._attachment(body, end)
            else:
                raise _Refused(f"a record of unknown type {op:#04x} at byte {pos}")
            pos = end

    def _header(self, body: int, end: int) -> None:
        if self.header:
            raise _Refused("a second MCAP header")
        fields = _Fields("a header", self.raw, body, end)
        profile = fields.string()
        fields.string()  # the library: any
        fields.done()
        if profile != PROFILE:
            raise _Refused(f"MCAP profile {profile[:40]!r}: not a replaykit trace")
        self.header = True

    def _chunk(self, body: int, end: int) -> None:
        if self.data_ended:
            raise _Refused("a chunk after the data section")
        if self.summary is not None and self.version >= 2:
            raise _Refused("records after the summary")
        fields = _Fields("a chunk", self.raw, body, end)
        fields.u64()  # message start and end time: proven by verify's byte comparison
        fields.u64()
        size = fields.u64()
        crc = fields.u32()
        compression = fields.string()
        data = fields.raw(fields.u64())
        fields.done()
        if compression != "":
            raise _Refused(
                f"a {compression[:20]!r}-compressed chunk: the replaykit format stores "
                "chunks uncompressed"
            )
        if size != len(data):
            raise _Broken("a chunk's size field disagrees with its data (corrupt data)")
        if crc != 0 and zlib.crc32(data) != crc:
            raise _Broken("a chunk fails its CRC check (corrupt data)")
        self._inner(data)

    def _inner(self, data: bytes) -> None:
        """The records of a chunk (or one message outside any): messages, schemas, channels.

        The loop every message of a trace passes through, so it keeps what it needs in
        locals; a message is validated by its model in pydantic's strict mode and its
        integers are checked at once, field by field only when one is out of range.
        """
        pos, n = 0, len(data)
        channels = self.channels
        keep_message = self.messages.append
        # No record of a chunk can change these (metadata and data end are top level).
        if self.manifest is None:
            refusal: str | None = "a message before the manifest"
        elif self.data_ended or (self.summary is not None and self.version >= 2):
            refusal = "records after the summary"
        else:
            refusal = None
        records = self.records  # counted in a local, kept in the reader however it ends
        try:
            while pos < n:
                if n - pos < 9:
                    raise _Broken("a record in a chunk is cut short (corrupt data)")
                op = data[pos]
                (length,) = _u64(data, pos + 1)
                body, end = pos + 9, pos + 9 + length
                if end > n:
                    raise _Broken("a record in a chunk claims more bytes than the chunk has")
                records += 1
                if records > MAX_RECORDS:
                    raise _Refused(_TOO_MANY)
                pos = end
                if op != _MESSAGE:
                    if op not in (_SCHEMA, _CHANNEL):
                        name = _NAMES.get(op, f"unknown type {op:#04x}")
                        raise _Refused(f"a {name} record inside a chunk")
                    self._definition(op, data, body, end)
                    continue
                if length < _MESSAGE_HEADER:
                    raise _Broken(f"a message record of {length} bytes (corrupt data)")
                if refusal is not None:
                    raise _Refused(refusal)
                channel_id, sequence, log_time, publish_time = _message_header(data, body)
                channel = channels.get(channel_id)
                if channel is None:
                    raise _Refused(f"message on undeclared channel id {channel_id}")
                topic, validate, integers, anys, keep, kind = channel
                if length - _MESSAGE_HEADER > MAX_RECORD_BYTES:
                    raise _Refused(f"message on {topic} exceeds {MAX_RECORD_BYTES} bytes")
                payload = data[body + _MESSAGE_HEADER : end]
                try:
                    parsed = validate(payload, strict=True)
                except ValidationError as e:
                    err = e.errors()[0]
                    loc = ".".join(str(x) for x in err["loc"]) or "message"
                    raise _Refused(
                        f"message on {topic} violates its schema: {loc}: {err['msg']}"
                    ) from None
                fields = parsed.__dict__
                ints = integers(fields)
                if (
                    max(ints) >= _INT_END
                    or min(ints) < _INT_MIN
                    or kind == 2
                    or (kind == 1 and "value" not in parsed.model_fields_set)
                    or (anys and _big(anys, fields))
                ):
                    _check_fields(topic, parsed)  # the exact check, naming the field
                keep_message(_new(RawMessage, (topic, log_time, publish_time, sequence, payload)))
                keep(_new(RecordedOutput, (parsed, payload)) if kind == 1 else parsed)
        finally:
            self.records = records

    def _definition(self, op: int, data: bytes | mmap.mmap, body: int, end: int) -> None:
        if op == _SCHEMA:
            fields = _Fields("a schema", data, body, end)
            schema_id = fields.u16()
            name = fields.string()
            fields.string()  # the encoding: proven by verify's byte comparison
            text = fields.raw(fields.u32())
            fields.done()
            self.schemas[schema_id] = (name, text)
            return
        fields = _Fields("a channel", data, body, end)
        channel_id = fields.u16()
        schema_id = fields.u16()
        topic = fields.string()
        encoding = fields.string()
        fields.strings()  # the channel's metadata: proven by verify's byte comparison
        fields.done()
        model = model_for(topic)
        if model is None:
            raise _Refused(f"unknown channel {topic[:80]!r}: not a replaykit trace")
        if encoding != "json":
            raise _Refused(f"channel {topic[:80]!r} is not JSON-encoded")
        port = topic.startswith(PORT_PREFIX)
        kind = 1 if port else 2 if model is FoxgloveLog else 0
        validate = model.__pydantic_validator__.validate_json
        keep = self._keep(topic).append
        self.channels[channel_id] = _Channel(topic, validate, *_plan(model), keep, kind)
        schema = self.schemas.get(schema_id)
        if schema is not None and port:
            self.port_schemas[topic] = schema

    def _keep(self, topic: str) -> list[Any]:
        """The list of the trace a topic's records go to."""
        lists = self.trace_lists
        if topic.startswith(PORT_PREFIX):
            return lists["ports"]
        if topic.startswith("/journal/"):
            return lists["entries"]
        return lists[_LISTS[topic]]

    def _attachment(self, body: int, end: int) -> None:
        """A program file the recorder writes right after the manifest: bounded, kept as
        bytes (verify proves it is the named source's)."""
        if self.manifest is None or self.defined or self.data_ended:
            raise _Refused("an attachment outside its place (right after the manifest)")
        if len(self.attachments) == MAX_ATTACHMENTS:
            raise _Refused(f"more than {MAX_ATTACHMENTS} attachments (the limit a trace may have)")
        fields = _Fields("an attachment", self.raw, body, end)
        fields.u64()  # log and create time: proven by verify's byte comparison
        fields.u64()
        name = fields.string()
        media_type = fields.string()
        data = fields.raw(fields.u64())
        crc = fields.u32()
        fields.done()
        if crc != 0 and zlib.crc32(self.raw[body : end - 4]) != crc:
            raise _Broken("an attachment fails its CRC check (corrupt data)")
        self.attachment_bytes += len(data)
        if self.attachment_bytes > MAX_ATTACHMENT_BYTES:
            raise _Refused(
                f"attachments over {MAX_ATTACHMENT_BYTES} bytes in all (the limit a trace may have)"
            )
        for what, text in (("name", name), ("media type", media_type)):
            if not text or len(text) > MAX_ATTACHMENT_NAME:
                raise _Refused(
                    f"an attachment {what} that is empty or over {MAX_ATTACHMENT_NAME} characters"
                )
        self.attachments.append(TraceAttachment(name, media_type, data))

    def _metadata(self, body: int, end: int) -> None:
        fields = _Fields("a metadata", self.raw, body, end)
        name = fields.string()
        metadata = fields.strings()
        fields.done()
        if self.data_ended:
            raise _Refused("metadata after the data section")
        if name == MANIFEST:
            if self.manifest is not None:
                raise _Refused("a second manifest")
            if self.records != 2:  # the header, then this
                raise _Refused("the manifest is not the first record after the header")
            self.manifest = _parse_manifest(self.path, metadata, self.version)
            self.version = self.manifest.format_version
        elif name == SUMMARY:
            if self.summary is not None:
                raise _Refused("a second summary")
            if self.manifest is None:
                raise _Refused("a summary before the manifest")
            summary: Summary = _parse_json_model(self.path, metadata, "summary", Summary)
            _check_summary(self.path, summary)
            self.summary = summary
        else:
            raise _Refused(f"metadata {name[:40]!r}: not part of the replaykit format")


#: The fixed topics' lists in a :class:`Trace` (ports and journal entries go by prefix).
_LISTS = {
    DIGEST: "digests",
    "/events/deadline": "deadlines",
    "/events/mode": "modes",
    "/foxglove/log": "logs",
    SIGNATURE: "signatures",
}
_topic = operator.itemgetter(0)
#: A named tuple made without its Python-level ``__new__`` (one per message).
_new = tuple.__new__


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
        if expected == OLDER:
            if version >= FORMAT_VERSION:
                raise TraceError(path, f"trace format version {version} is current: no upgrade")
        elif version != expected and expected != FORMAT_VERSION:
            raise TraceError(path, f"trace format version {version}, not {expected}")
        elif version < expected:
            why = _OLD.get(version, "it is older than this replaykit reads")
            raise TraceError(
                path,
                f"trace format version {version}: {why}, so it cannot be proven; convert it "
                f"with `replay upgrade {os.path.basename(path)} -o NEW.mcap` (which replays "
                "and re-records it)",
            )
    return _validate(path, raw, "manifest", Manifest)


#: ``read_trace(version=OLDER)``: a trace of any format older than this one (for upgrade).
OLDER = 0
#: Why a trace of an older format cannot be proven as it is.
_OLD = {
    1: "its digests do not cover the inputs",
    2: "its schemas are not the ones this replaykit writes (Foxglove could not read them)",
}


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
