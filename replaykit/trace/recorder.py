"""Recorders: observe a run and turn it into a trace.

Every recorder shares one :class:`TagEncoder`, which encodes records canonically, chains
the per-tag digests over all of a tag's records (inputs, outputs, events) and releases a
tag's records only once the tag has ended, and one :class:`TraceWriter`, which lays them out
in MCAP with the format's one chunking rule (a flush checkpoint after the first tag, then at
least once per logical second, and at the end). So the same run written by any of them is
the same file, byte for byte, and ``replay verify`` can re-record a replay and compare.

- :class:`Recorder` writes a file while the run goes on. The reaction thread encodes each
  value when it is set (a mutable value changed later must not change the record) and
  enqueues bytes; one writer thread owns the MCAP writer, which is not thread-safe. A crash
  loses at most the logical second since the last checkpoint, and :meth:`Recorder.stopped`
  finishes the file on every exit path, Ctrl-C included.
- :class:`MemoryRecorder` keeps the trace in memory and writes it on request: fuzzing
  records every run but saves only the failures, and a what-if run knows its full manifest
  (every filled-in answer) only at the end.
"""

from __future__ import annotations

import hashlib
import json
import os
import queue
import tempfile
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import IO, Any, NamedTuple

from mcap.writer import CompressionType, Writer

from ..errors import ReplayKitError
from ..journal.canonical import GENESIS, chain, encode, string
from ..journal.entries import Manifest, PortRecord, Signature, Summary
from ..journal.records import Digester, digest_record, port_record
from ..reactor import Environment, Mode, Observer, Port, Reaction, Reactor, Tag
from .format import (
    CHANNELS,
    CHECKPOINT_EVERY,
    DIGEST,
    LIBRARY,
    MANIFEST,
    MODELS,
    PORT_PREFIX,
    PROFILE,
    SIGNATURE,
    SUMMARY,
    Attachment,
    genesis,
    index_types,
    port_schema,
    schema_name,
    schema_text,
)

#: (topic, logical time, canonical data): one message of a trace.
Message = tuple[str, int, bytes]
#: A channel's schema: (name, JSON Schema text).
SchemaText = tuple[str, bytes]
#: ``sign(tag, chain digest, manifest digest)`` -> Signature message data, or None.
Signer = Callable[[Tag, str, str], bytes | None]

#: Largest chunk the writer builds before a checkpoint forces one (bytes).
CHUNK_BYTES = 8 * 1024 * 1024

_PHYSICAL = "/journal/physical"


class RecordingError(ReplayKitError):
    """The trace could not be written (disk full, bad path)."""


class TagRecords(NamedTuple):
    """One ended tag: its chain digest and its messages, the digest record last."""

    tag: Tag
    digest: str
    messages: list[Message]


def tally_index(topic: str) -> int:
    """Where a message on ``topic`` counts in ``[outputs, entries, deadline misses]`` (the
    summary's), or -1 if it counts in none."""
    if topic.startswith(PORT_PREFIX):
        return 0
    if topic.startswith("/journal/"):
        return 1
    if topic == "/events/deadline":
        return 2
    return -1


def tally(topic: str, counts: list[int]) -> None:
    """Count one message into ``[outputs, entries, deadline misses]`` (the summary's)."""
    i = tally_index(topic)
    if i >= 0:
        counts[i] += 1


def summary_of(
    end: Tag | None, tags: int, digest: str, counts: list[int], stopped_by: str
) -> Summary:
    """The summary of a recording whose last ended tag is ``end``."""
    end = end if end is not None else Tag(0, 0)
    return Summary(
        complete=stopped_by == "end",
        end_time=end.time,
        end_microstep=end.microstep,
        tags=tags,
        final_digest=digest,
        outputs=counts[0],
        entries=counts[1],
        deadline_misses=counts[2],
        stopped_by=stopped_by,
        recovered=stopped_by == "recovered",
    )


class TagEncoder:
    """Turns a run's events into trace messages, one ended tag at a time.

    A physical action's entry is held until its tag ends and opens that tag's records: it
    is written with the tag that consumed it, and never if the run ends before that tag.
    """

    def __init__(self, log_ports: frozenset[str] = frozenset(), genesis: str = GENESIS) -> None:
        self.log_ports = log_ports
        self.digester = Digester(genesis)
        self.pending: list[Message] = []
        self.physical: dict[tuple[int, int], list[Message]] = {}
        self.seq = 0
        self.last_end: Tag | None = None
        self.counts = [0, 0, 0]
        self._literals: dict[str, str] = {}
        #: Topic -> its tally_index (a run has few topics; each is classified once).
        self._tally: dict[str, int] = {}
        #: Port topic -> the schema of its channel, from the port's declared value type.
        self.schemas: dict[str, SchemaText] = {}

    def _literal(self, name: str) -> str:
        lit = self._literals.get(name)
        if lit is None:
            lit = self._literals[name] = string(name)
        return lit

    def port(
        self, tag: Tag, reaction: str, port: str, value: bytes, value_type: Any = None
    ) -> None:
        """A value (already canonical bytes) a reaction set on ``port``, whose values are
        declared to be ``value_type`` (see :attr:`Port.type <replaykit.reactor.Port>`)."""
        data = port_record(
            tag.time, tag.microstep, self.seq, self._literal(reaction), self._literal(port), value
        )
        self.seq += 1
        topic = PORT_PREFIX + port
        if topic not in self.schemas:
            self.schemas[topic] = port_schema(value_type)
        self.pending.append((topic, tag.time, data))
        if port in self.log_ports and value[:1] == b'"':
            text = json.loads(value)
            if text:
                self.pending.append(("/foxglove/log", tag.time, _log(tag, port, text)))

    def entry(self, topic: str, time: int, data: bytes) -> None:
        """A journal entry, in canonical form (the journal boundary's sink)."""
        if topic == _PHYSICAL:
            key = (time, int(json.loads(data)["microstep"]))
            self.physical.setdefault(key, []).append((topic, time, data))
        else:
            self.pending.append((topic, time, data))

    def deadline(self, tag: Tag, reaction: str, deadline: int | None, lag: int, where: str) -> None:
        # Spliced in sorted key order: the canonical encoding of the DeadlineEvent's dict
        # (a test checks), without building and encoding the dict.
        if type(lag) is not int or not (deadline is None or type(deadline) is int):
            data = encode(
                {
                    "time": tag.time,
                    "microstep": tag.microstep,
                    "reaction": reaction,
                    "deadline_ns": deadline,
                    "lag_ns": lag,
                    "where": where,
                }
            )
            self.pending.append(("/events/deadline", tag.time, data))
            return
        bound = "null" if deadline is None else int.__repr__(deadline)
        data = (
            f'{{"deadline_ns":{bound},"lag_ns":{int.__repr__(lag)},'
            f'"microstep":{tag.microstep},"reaction":{self._literal(reaction)},'
            f'"time":{tag.time},"where":{self._literal(where)}}}'
        ).encode()
        self.pending.append(("/events/deadline", tag.time, data))

    def mode(self, tag: Tag, reactor: str, old: str, new: str, history: bool) -> None:
        # Spliced as deadline() is (the canonical encoding of the ModeEvent's dict).
        data = (
            f'{{"history":{"true" if history else "false"},"microstep":{tag.microstep},'
            f'"mode":{self._literal(new)},"previous":{self._literal(old)},'
            f'"reactor":{self._literal(reactor)},"time":{tag.time}}}'
        ).encode()
        self.pending.append(("/events/mode", tag.time, data))

    def end(self, tag: Tag) -> TagRecords:
        """Close ``tag``: its messages, ending with its digest record."""
        out = self.physical.pop((tag.time, tag.microstep), [])
        out.extend(self.pending)
        digest = self.digester.end(tag.time, tag.microstep, [(t, d) for t, _, d in out])
        counts, where = self.counts, self._tally
        for topic, _, _ in out:
            i = where.get(topic)
            if i is None:
                i = where[topic] = tally_index(topic)
            if i >= 0:
                counts[i] += 1
        out.append((DIGEST, tag.time, digest_record(tag.time, tag.microstep, digest, len(out))))
        self.pending = []
        self.seq = 0
        self.last_end = tag
        return TagRecords(tag, digest, out)

    def summary(self, stopped_by: str) -> Summary:
        """The summary of everything ended so far; a tag that never ended is dropped."""
        return summary_of(
            self.last_end, self.digester.tags, self.digester.digest, self.counts, stopped_by
        )


def _log(tag: Tag, port: str, text: str) -> bytes:
    return encode(
        {
            "timestamp": {"sec": tag.time // 1_000_000_000, "nsec": tag.time % 1_000_000_000},
            "level": 2,
            "message": text,
            "name": port,
            "file": "",
            "line": 0,
        }
    )


def split_tags(
    messages: Iterable[tuple[str, int, int, int, bytes]],
) -> tuple[list[TagRecords], list[Message], dict[Tag, bytes]]:
    """A trace's messages (topic, log time, publish time, sequence, data) as the recorder
    wrote them: the ended tags, the messages after the last digest record (a cut tag, or
    records a recorder never writes there), and the signature records by checkpoint tag."""
    tags: list[TagRecords] = []
    group: list[Message] = []
    signatures: dict[Tag, bytes] = {}
    for topic, time, _publish, _sequence, data in messages:
        if topic == SIGNATURE:
            d = json.loads(data)
            signatures[Tag(d["time"], d["microstep"])] = data
            continue
        group.append((topic, time, data))
        if topic == DIGEST:
            d = json.loads(data)
            tags.append(TagRecords(Tag(d["time"], d["microstep"]), d["digest"], group))
            group = []
    return tags, group, signatures


def rechain(tags: list[TagRecords], start: str) -> list[TagRecords]:
    """The same tags with their digest chain started from ``start`` instead."""
    out = []
    digest = start
    for t in tags:
        records = t.messages[:-1]
        digest = chain(digest, t.tag.time, t.tag.microstep, [(m[0], m[2]) for m in records])
        last = (
            DIGEST,
            t.tag.time,
            digest_record(t.tag.time, t.tag.microstep, digest, len(records)),
        )
        out.append(TagRecords(t.tag, digest, [*records, last]))
    return out


def manifest_json(manifest: Manifest) -> str:
    """The manifest as a trace stores it: canonical JSON."""
    return encode(manifest.model_dump()).decode()


def summary_json(summary: Summary) -> str:
    """The summary as a trace stores it: canonical JSON."""
    return encode(summary.model_dump()).decode()


class TraceWriter:
    """An MCAP file of the replaykit format, written one ended tag at a time.

    A *flush checkpoint* follows the first tag, every tag that reaches the next logical
    second, and the last tag: there the chunk is closed (and a signer, if any, signs the
    chain digest), so a crash loses at most a logical second. The program's attachments
    (an LF program's source files) follow the manifest, before any schema.
    """

    def __init__(
        self,
        stream: IO[bytes],
        manifest: Manifest,
        sign: Signer | None = None,
        attachments: Sequence[Attachment] = (),
        ports: Mapping[str, SchemaText] | None = None,
    ) -> None:
        """``ports`` maps a port's topic to its channel's schema (an :class:`TagEncoder`'s
        ``schemas``: it may still grow while the writer writes); a port it does not name has
        the untyped ``PortRecord`` schema."""
        self.w = Writer(
            stream,
            chunk_size=CHUNK_BYTES,
            compression=CompressionType.NONE,
            index_types=index_types(bool(attachments)),
        )
        self.w.start(profile=PROFILE, library=LIBRARY)
        text = manifest_json(manifest)
        self.manifest_digest = hashlib.sha256(text.encode()).hexdigest()
        self.w.add_metadata(MANIFEST, {"manifest": text})
        for name, media_type, data in attachments:
            self.w.add_attachment(
                create_time=0, log_time=0, name=name, media_type=media_type, data=data
            )
        self.ports = ports if ports is not None else {}
        self.schemas = {
            model: self.w.register_schema(schema_name(model), "jsonschema", schema_text(model))
            for model in MODELS
        }
        self.schema_ids = {(schema_name(m), schema_text(m)): i for m, i in self.schemas.items()}
        self.channels = {
            topic: self.w.register_channel(topic, "json", self.schemas[model])
            for topic, model in CHANNELS.items()
        }
        self.sign = sign
        self.seq = 0
        self.next_checkpoint = 0
        self.last: TagRecords | None = None
        self.checkpointed = True
        self.w.flush()

    def write_tag(self, records: TagRecords) -> bool:
        """Write one ended tag; return whether it was a flush checkpoint."""
        add = self.w.add_message
        channels = self.channels
        seq = self.seq
        for topic, time, data in records.messages:
            ch = channels.get(topic)
            if ch is None:
                ch = channels[topic] = self._port_channel(topic)
            add(ch, time, data, time, seq)
            seq += 1
        self.seq = seq
        self.last = records
        self.checkpointed = False
        if records.tag.time >= self.next_checkpoint:
            self._checkpoint(records)
            return True
        return False

    def _port_channel(self, topic: str) -> int:
        """Register a port's channel, and its schema the first time a port has it."""
        schema = self.ports.get(topic, (schema_name(PortRecord), schema_text(PortRecord)))
        sid = self.schema_ids.get(schema)
        if sid is None:
            sid = self.schema_ids[schema] = self.w.register_schema(
                schema[0], "jsonschema", schema[1]
            )
        return self.w.register_channel(topic, "json", sid)

    def _checkpoint(self, records: TagRecords) -> None:
        tag = records.tag
        if self.sign is not None:
            data = self.sign(tag, records.digest, self.manifest_digest)
            if data is not None:
                ch = self.channels.get(SIGNATURE)
                if ch is None:
                    ch = self.channels[SIGNATURE] = self.w.register_channel(
                        SIGNATURE, "json", self.schemas[Signature]
                    )
                self.w.add_message(ch, tag.time, data, tag.time, self.seq)
                self.seq += 1
        self.w.flush()
        self.checkpointed = True
        self.next_checkpoint = (tag.time // CHECKPOINT_EVERY + 1) * CHECKPOINT_EVERY

    def finish(self, summary: Summary) -> None:
        """The last checkpoint, the summary, the index: the file is complete."""
        if self.last is not None and not self.checkpointed:
            self._checkpoint(self.last)
        self.w.add_metadata(SUMMARY, {"summary": summary_json(summary)})
        self.w.finish()


def write_trace(
    stream: IO[bytes],
    manifest: Manifest,
    tags: Iterable[TagRecords],
    summary: Summary,
    sign: Signer | None = None,
    attachments: Sequence[Attachment] = (),
    ports: Mapping[str, SchemaText] | None = None,
) -> None:
    """A whole trace from its ended tags (what every recorder writes for them); ``ports``
    as for :class:`TraceWriter`."""
    out = TraceWriter(stream, manifest, sign, attachments, ports)
    for records in tags:
        out.write_tag(records)
    out.finish(summary)


def save_atomically(path: str, write: Callable[[IO[bytes]], None]) -> None:
    """Write a file through ``write`` into a temporary file beside ``path``, then rename it:
    a failure leaves no half-written trace (and an existing ``path`` untouched)."""
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=".replaykit-", suffix=".mcap.tmp", dir=folder)
    except OSError as e:
        raise RecordingError(f"cannot write trace {path}: {e.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except OSError as e:
        os.unlink(tmp)
        raise RecordingError(f"cannot write trace {path}: {e.strerror}") from None
    except BaseException:
        os.unlink(tmp)
        raise


def _stopped_by(error: BaseException | None) -> str:
    if error is None:
        return "end"
    if isinstance(error, KeyboardInterrupt):
        return "interrupt"
    return f"error: {type(error).__name__}"


_STOP = object()


class Recorder(Observer):
    """Observer and journal sink writing one trace file. Use :meth:`entry` as the sink."""

    def __init__(
        self,
        path: str,
        manifest: Manifest,
        log_ports: frozenset[str] = frozenset(),
        sign: Signer | None = None,
        attachments: Sequence[Attachment] = (),
    ) -> None:
        self.path = path
        self.attachments = attachments
        self.log_ports = log_ports
        self.manifest = manifest
        self.sign = sign
        try:
            self._stream: IO[bytes] = open(path, "wb")  # noqa: SIM115 (the writer closes it)
        except OSError as e:
            raise RecordingError(f"cannot write trace {path}: {e.strerror}") from None
        self._q: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.summary: Summary | None = None
        self.error: BaseException | None = None
        self._stopped = "end"
        self._thread = threading.Thread(
            target=self._write_loop, name="replaykit-recorder", daemon=True
        )
        self._thread.start()

    # ----------------------------------- reaction-thread side: encode and enqueue only

    def entry(self, topic: str, time: int, data: bytes) -> None:
        """Journal sink: one nondeterministic input, already in canonical form."""
        self._q.put(("entry", topic, time, data))

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        # Encoded now: the program may change a mutable value after setting it.
        self._q.put(("port", tag, reaction.fqn, port.fqn, encode(value), port.type))

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        self._q.put(("deadline", tag, reaction.fqn, reaction.deadline, lag, where))

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        self._q.put(("mode", tag, reactor.fqn, old.name if old else "", new.name, history))

    def tag_ended(self, tag: Tag) -> None:
        self._q.put(("end", tag))

    def stopped(self, env: Environment, error: BaseException | None) -> None:
        self._stopped = _stopped_by(error)
        self.finish()

    def finish(self) -> Summary | None:
        """Flush everything and close the file; safe to call more than once."""
        if self._thread.is_alive():
            self._q.put((_STOP,))
            self._thread.join()
        if self.error is not None:
            err, self.error = self.error, None
            raise RecordingError(f"writing {self.path} failed: {err}") from err
        return self.summary

    # ------------------------------------------------------------- writer thread

    def _write_loop(self) -> None:
        try:
            self._write_all()
        except BaseException as e:  # reported by finish() on the main thread
            self.error = e
            try:
                self._stream.close()
            except OSError:
                pass
            while True:  # keep draining so producers never block on a dead writer
                if self._q.get()[0] is _STOP:
                    return

    def _write_all(self) -> None:
        # The header, manifest and channels reach the disk at once: a crash at any later
        # moment leaves a file that identifies its program.
        enc = TagEncoder(self.log_ports, genesis(self.manifest))
        out = TraceWriter(self._stream, self.manifest, self.sign, self.attachments, enc.schemas)
        get = self._q.get
        while True:
            item = get()
            kind = item[0]
            if kind == "port":
                enc.port(item[1], item[2], item[3], item[4], item[5])
            elif kind == "entry":
                enc.entry(item[1], item[2], item[3])
            elif kind == "end":
                out.write_tag(enc.end(item[1]))
            elif kind == "deadline":
                enc.deadline(*item[1:])
            elif kind == "mode":
                enc.mode(*item[1:])
            elif kind is _STOP:
                break
        self.summary = enc.summary(self._stopped)
        out.finish(self.summary)
        self._stream.close()


class MemoryRecorder(Observer):
    """Records a run in memory; :meth:`save` writes it as a trace file.

    The digest chain starts from ``genesis``; a trace saved with a manifest of another
    identity has its chain started from that manifest's (see :func:`genesis`).
    """

    def __init__(self, log_ports: frozenset[str] = frozenset(), genesis: str = GENESIS) -> None:
        self.enc = TagEncoder(log_ports, genesis)
        self.tags: list[TagRecords] = []
        self.summary: Summary | None = None

    def entry(self, topic: str, time: int, data: bytes) -> None:
        """Journal sink."""
        self.enc.entry(topic, time, data)

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        self.enc.port(tag, reaction.fqn, port.fqn, encode(value), port.type)

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        self.enc.deadline(tag, reaction.fqn, reaction.deadline, lag, where)

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        self.enc.mode(tag, reactor.fqn, old.name if old else "", new.name, history)

    def tag_ended(self, tag: Tag) -> None:
        self.tags.append(self.enc.end(tag))

    def stopped(self, env: Environment, error: BaseException | None) -> None:
        self.summary = self.enc.summary(_stopped_by(error))

    @property
    def messages(self) -> list[Message]:
        """Every message of the ended tags, in order."""
        return [m for t in self.tags for m in t.messages]

    @property
    def final_digest(self) -> str:
        """Digest of the last ended tag."""
        return self.enc.digester.digest

    def journal(self) -> list[dict[str, Any]]:
        """The recorded journal entries as plain data (a :class:`ReplaySource` takes them)."""
        return [json.loads(d) for t, _, d in self.messages if t.startswith("/journal/")]

    def save(self, path: str, manifest: Manifest, attachments: Sequence[Attachment] = ()) -> None:
        """Write the recorded run as a trace file (whole or not at all), carrying the
        program's ``attachments``."""
        summary = self.summary
        if summary is None:
            raise RecordingError("the run has not stopped yet")
        tags = self.tags
        start = genesis(manifest)
        if start != self.enc.digester.genesis:
            tags = rechain(tags, start)
            summary = summary.model_copy(
                update={"final_digest": tags[-1].digest if tags else start}
            )
        ports = self.enc.schemas
        save_atomically(
            path,
            lambda f: write_trace(f, manifest, tags, summary, attachments=attachments, ports=ports),
        )
