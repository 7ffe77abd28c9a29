"""Recorders: observe a run and turn it into a trace.

Both recorders share one :class:`TagEncoder`, which encodes records canonically, chains the
per-tag digests and releases a tag's messages only once the tag has ended, so that every
chunk of a file holds whole tags.

- :class:`Recorder` writes a file while the run goes on. The reaction thread only enqueues
  plain tuples (the probe effect must stay small); one writer thread owns the MCAP writer,
  which is not thread-safe. It flushes a chunk at least once per logical second, so a crash
  loses at most that much, and :meth:`Recorder.stopped` finishes the file on every exit path,
  Ctrl-C included.
- :class:`MemoryRecorder` keeps the trace in memory and writes it on request: fuzzing
  records every run but saves only the failures, and a what-if run knows its full manifest
  (every filled-in answer) only at the end.
"""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Iterable
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from ..errors import ReplayKitError
from ..journal.canonical import encode
from ..journal.entries import Manifest, PortRecord, Summary
from ..journal.records import Digester, port_record
from ..reactor import Environment, Mode, Observer, Port, Reaction, Reactor, Tag
from ..reactor.tag import SEC
from .format import (
    CHANNELS,
    MANIFEST,
    MODELS,
    PORT_PREFIX,
    PROFILE,
    SUMMARY,
    schema_name,
    schema_text,
)

Message = tuple[str, int, bytes]
#: A file written into a trace as an MCAP attachment: (name, media type, content).
Attachment = tuple[str, str, bytes]


class RecordingError(ReplayKitError):
    """The trace could not be written (disk full, bad path)."""


class TagEncoder:
    """Turns a run's events into trace messages, one ended tag at a time."""

    def __init__(self, log_ports: frozenset[str] = frozenset()) -> None:
        self.log_ports = log_ports
        self.digester = Digester()
        self.pending: list[Message] = []
        self.seq = 0
        self.last_end: Tag | None = None
        self.outputs = 0
        self.entries = 0
        self.misses = 0

    def port(self, tag: Tag, reaction: str, port: str, value: Any) -> None:
        data = port_record(tag.time, tag.microstep, self.seq, reaction, port, value)
        self.seq += 1
        self.digester.add(data)
        self.pending.append((PORT_PREFIX + port, tag.time, data))
        if port in self.log_ports and isinstance(value, str) and value:
            self.pending.append(
                (
                    "/foxglove/log",
                    tag.time,
                    encode(
                        {
                            "timestamp": {
                                "sec": tag.time // 1_000_000_000,
                                "nsec": tag.time % 1_000_000_000,
                            },
                            "level": 2,
                            "message": value,
                            "name": port,
                            "file": "",
                            "line": 0,
                        }
                    ),
                )
            )

    def entry(self, topic: str, time: int, data: bytes) -> None:
        self.pending.append((topic, time, data))

    def deadline(self, tag: Tag, reaction: str, deadline: int | None, lag: int, where: str) -> None:
        self.pending.append(
            (
                "/events/deadline",
                tag.time,
                encode(
                    {
                        "time": tag.time,
                        "microstep": tag.microstep,
                        "reaction": reaction,
                        "deadline_ns": deadline,
                        "lag_ns": lag,
                        "where": where,
                    }
                ),
            )
        )

    def mode(self, tag: Tag, reactor: str, old: str | None, new: str, history: bool) -> None:
        self.pending.append(
            (
                "/events/mode",
                tag.time,
                encode(
                    {
                        "time": tag.time,
                        "microstep": tag.microstep,
                        "reactor": reactor,
                        "previous": old,
                        "mode": new,
                        "history": history,
                    }
                ),
            )
        )

    def end(self, tag: Tag) -> list[Message]:
        """Close ``tag``: its messages, ending with its digest."""
        digest, records = self.digester.end(tag.time, tag.microstep)
        out = self.pending
        out.append(
            (
                "/digest",
                tag.time,
                encode(
                    {
                        "time": tag.time,
                        "microstep": tag.microstep,
                        "digest": digest,
                        "records": len(records),
                    }
                ),
            )
        )
        for topic, _, _ in out:
            if topic.startswith(PORT_PREFIX):
                self.outputs += 1
            elif topic.startswith("/journal/"):
                self.entries += 1
            elif topic == "/events/deadline":
                self.misses += 1
        self.pending = []
        self.seq = 0
        self.last_end = tag
        return out

    def summary(self, stopped_by: str) -> Summary:
        """The summary of everything ended so far; a tag that never ended is dropped."""
        end = self.last_end if self.last_end is not None else Tag(0, 0)
        return Summary(
            complete=stopped_by == "end",
            end_time=end.time,
            end_microstep=end.microstep,
            tags=self.digester.tags,
            final_digest=self.digester.digest,
            outputs=self.outputs,
            entries=self.entries,
            deadline_misses=self.misses,
            stopped_by=stopped_by,
        )


class TraceWriter:
    """An MCAP file of the replaykit format, written message by message."""

    def __init__(
        self, stream: IO[bytes], manifest: Manifest, attachments: Iterable[Attachment] = ()
    ) -> None:
        self.w = Writer(stream, chunk_size=8 * 1024 * 1024, compression=CompressionType.NONE)
        self.w.start(profile=PROFILE, library="replaykit")
        self.w.add_metadata(MANIFEST, {"manifest": manifest.model_dump_json()})
        for name, media_type, data in attachments:
            # For people and MCAP tools to inspect (an LF program's source); never read back.
            self.w.add_attachment(
                create_time=0, log_time=0, name=name, media_type=media_type, data=data
            )
        self.schemas = {
            model: self.w.register_schema(schema_name(model), "jsonschema", schema_text(model))
            for model in MODELS
        }
        self.channels = {
            topic: self.w.register_channel(topic, "json", self.schemas[model])
            for topic, model in CHANNELS.items()
        }
        self.seq = 0

    def write(self, messages: Iterable[Message]) -> None:
        for topic, time, data in messages:
            ch = self.channels.get(topic)
            if ch is None:
                ch = self.channels[topic] = self.w.register_channel(
                    topic, "json", self.schemas[PortRecord]
                )
            self.w.add_message(ch, time, data, time, self.seq)
            self.seq += 1

    def flush(self) -> None:
        self.w.flush()

    def finish(self, summary: Summary) -> None:
        self.w.add_metadata(SUMMARY, {"summary": summary.model_dump_json()})
        self.w.finish()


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
        flush_every: int = SEC,
        log_ports: frozenset[str] = frozenset(),
        attachments: Iterable[Attachment] = (),
    ) -> None:
        self.path = path
        self.attachments = list(attachments)
        self.log_ports = log_ports
        self.manifest = manifest
        self.flush_every = flush_every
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

    # ------------------------------------------- reaction-thread side: enqueue only

    def entry(self, topic: str, time: int, data: bytes) -> None:
        """Journal sink: one nondeterministic input, already in canonical form."""
        self._q.put(("entry", topic, time, data))

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        self._q.put(("port", tag, reaction.fqn, port.fqn, value))

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        self._q.put(("deadline", tag, reaction.fqn, reaction.deadline, lag, where))

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        self._q.put(("mode", tag, reactor.fqn, old.name if old else None, new.name, history))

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
        out = TraceWriter(self._stream, self.manifest, self.attachments)
        # The header, manifest and channels reach the disk at once: a crash at any later
        # moment leaves a file that identifies its program.
        out.flush()
        enc = TagEncoder(self.log_ports)
        # The first tag is flushed at once, then at least once per logical second.
        next_flush = 0
        get = self._q.get
        while True:
            item = get()
            kind = item[0]
            if kind == "port":
                enc.port(item[1], item[2], item[3], item[4])
            elif kind == "entry":
                enc.entry(item[1], item[2], item[3])
            elif kind == "end":
                tag = item[1]
                out.write(enc.end(tag))
                if tag.time >= next_flush:
                    out.flush()
                    next_flush = (tag.time // self.flush_every + 1) * self.flush_every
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
    """Records a run in memory; :meth:`save` writes it as a trace file."""

    def __init__(self, log_ports: frozenset[str] = frozenset()) -> None:
        self.enc = TagEncoder(log_ports)
        self.messages: list[Message] = []
        self.summary: Summary | None = None

    def entry(self, topic: str, time: int, data: bytes) -> None:
        """Journal sink."""
        self.enc.entry(topic, time, data)

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        self.enc.port(tag, reaction.fqn, port.fqn, value)

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        self.enc.deadline(tag, reaction.fqn, reaction.deadline, lag, where)

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        self.enc.mode(tag, reactor.fqn, old.name if old else None, new.name, history)

    def tag_ended(self, tag: Tag) -> None:
        self.messages.extend(self.enc.end(tag))

    def stopped(self, env: Environment, error: BaseException | None) -> None:
        self.summary = self.enc.summary(_stopped_by(error))

    @property
    def final_digest(self) -> str:
        """Digest of the last ended tag."""
        return self.enc.digester.digest

    def journal(self) -> list[dict[str, Any]]:
        """The recorded journal entries as plain data (a :class:`ReplaySource` takes them)."""
        return [json.loads(d) for t, _, d in self.messages if t.startswith("/journal/")]

    def save(self, path: str, manifest: Manifest) -> None:
        """Write the recorded run as a trace file."""
        if self.summary is None:
            raise RecordingError("the run has not stopped yet")
        try:
            with open(path, "wb") as f:
                out = TraceWriter(f, manifest)
                out.write(self.messages)
                out.finish(self.summary)
        except OSError as e:
            raise RecordingError(f"cannot write trace {path}: {e.strerror}") from None
