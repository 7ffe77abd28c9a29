"""The recorder: observes a run and writes it as an MCAP trace, off the reaction thread.

The reaction thread only enqueues plain tuples (the probe effect must stay small). One writer
thread owns the MCAP writer, which is not thread-safe: it encodes records canonically,
chains the per-tag digests, and writes a tag's messages only once the tag has ended, so
every chunk holds whole tags. It flushes a chunk at least once per logical second, so a
crash loses at most that much, and :meth:`Recorder.stopped` finishes the file on every exit
path, Ctrl-C included.
"""

from __future__ import annotations

import json
import queue
import threading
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
    PORT_PREFIX,
    PROFILE,
    SUMMARY,
    schema_name,
    schema_text,
)



class RecordingError(ReplayKitError):
    """The trace could not be written (disk full, bad path)."""


_STOP = object()


class Recorder(Observer):
    """Observer and journal sink writing one trace. Use :meth:`entry` as the boundary sink."""

    def __init__(self, path: str, manifest: Manifest, flush_every: int = SEC) -> None:
        self.path = path
        self.manifest = manifest
        self.flush_every = flush_every
        try:
            self._stream: IO[bytes] = open(path, "wb")  # noqa: SIM115 (closed by the writer thread)
        except OSError as e:
            raise RecordingError(f"cannot write trace {path}: {e.strerror}") from None
        self._q: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._seq = 0
        self.summary: Summary | None = None
        self.error: BaseException | None = None
        self._stopped_by = ""
        self._thread = threading.Thread(target=self._write_loop, name="replaykit-recorder",
                                        daemon=True)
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
        if error is None:
            self._stopped_by = "end"
        elif isinstance(error, KeyboardInterrupt):
            self._stopped_by = "interrupt"
        else:
            self._stopped_by = f"error: {type(error).__name__}"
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
        w = Writer(self._stream, chunk_size=8 * 1024 * 1024, compression=CompressionType.NONE)
        w.start(profile=PROFILE, library="replaykit")
        w.add_metadata(MANIFEST, {"manifest": self.manifest.model_dump_json()})
        schemas: dict[type, int] = {}
        for model in (*CHANNELS.values(), PortRecord):
            schemas[model] = w.register_schema(schema_name(model), "jsonschema", schema_text(model))
        channels: dict[str, int] = {
            topic: w.register_channel(topic, "json", schemas[model])
            for topic, model in CHANNELS.items()
        }
        port_schema = schemas[PortRecord]
        # The header, manifest and channels reach the disk at once: a crash at any later
        # moment leaves a file that identifies its program.
        w.flush()
        digester = Digester()
        pending: list[tuple[str, int, bytes]] = []
        seq_in_tag = 0
        next_flush = self.flush_every
        last_end: Tag | None = None
        outputs = entries = misses = 0
        seq = 0
        while True:
            item = self._q.get()
            kind = item[0]
            if kind == "port":
                _, tag, reaction, port, value = item
                data = port_record(tag.time, tag.microstep, seq_in_tag, reaction, port, value)
                seq_in_tag += 1
                digester.add(data)
                pending.append((PORT_PREFIX + port, tag.time, data))
            elif kind == "entry":
                pending.append(item[1:])
            elif kind == "deadline":
                _, tag, reaction, deadline, lag, where = item
                misses += 1
                pending.append(("/events/deadline", tag.time, encode({
                    "time": tag.time, "microstep": tag.microstep, "reaction": reaction,
                    "deadline_ns": deadline, "lag_ns": lag, "where": where,
                })))
            elif kind == "mode":
                _, tag, reactor, old, new, history = item
                pending.append(("/events/mode", tag.time, encode({
                    "time": tag.time, "microstep": tag.microstep, "reactor": reactor,
                    "previous": old, "mode": new, "history": history,
                })))
            elif kind == "end":
                tag = item[1]
                dig, records = digester.end(tag.time, tag.microstep)
                pending.append(("/digest", tag.time, encode({
                    "time": tag.time, "microstep": tag.microstep, "digest": dig,
                    "records": len(records),
                })))
                for topic, log_time, data in pending:
                    ch = channels.get(topic)
                    if ch is None:
                        ch = channels[topic] = w.register_channel(topic, "json", port_schema)
                    if topic.startswith(PORT_PREFIX):
                        outputs += 1
                    elif topic.startswith("/journal/"):
                        entries += 1
                    w.add_message(ch, log_time, data, log_time, seq)
                    seq += 1
                pending.clear()
                seq_in_tag = 0
                last_end = tag
                if tag.time >= next_flush:
                    w.flush()
                    next_flush = (tag.time // self.flush_every + 1) * self.flush_every
            elif kind is _STOP:
                break
        # Records of a tag that never ended (interrupted mid-tag) are dropped: the trace
        # ends at the last complete tag, which is what a replay can reproduce.
        end = last_end if last_end is not None else Tag(0, 0)
        self.summary = Summary(
            complete=self._stopped_by == "end",
            end_time=end.time,
            end_microstep=end.microstep,
            tags=digester.tags,
            final_digest=digester.digest,
            outputs=outputs,
            entries=entries,
            deadline_misses=misses,
            stopped_by=self._stopped_by,
        )
        w.add_metadata(SUMMARY, {"summary": self.summary.model_dump_json()})
        w.finish()
        self._stream.close()


def manifest_json(manifest: Manifest) -> str:
    """The manifest as stored in the trace's metadata."""
    return json.dumps(manifest.model_dump(), sort_keys=True)
