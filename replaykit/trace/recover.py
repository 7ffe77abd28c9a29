"""``replay recover``: salvage a trace cut short by a crash.

Every complete chunk of the cut file is read (the recorder writes only whole tags into a
chunk, and flushes at least once per logical second); the result ends at the last tag whose
digest survived, so its inputs and outputs are complete, and gets a fresh summary marked
``recovered``. ``replay verify`` then passes on that prefix.
"""

from __future__ import annotations

import os

from ..journal.canonical import encode
from ..journal.entries import Summary
from .format import ENTRY_TOPICS, PORT_PREFIX
from .reader import Trace, TraceError, read_trace
from .recorder import TraceWriter


def recover(src: str, dst: str) -> Trace:
    """Write the recoverable prefix of ``src`` to ``dst``; return what was kept."""
    if os.path.abspath(src) == os.path.abspath(dst):
        raise TraceError(dst, "refusing to overwrite the trace being recovered")
    trace = read_trace(src, tolerate_truncation=True)
    if not trace.digests:
        raise TraceError(src, "no complete tag survived; nothing to recover")
    last = trace.digests[-1]
    end = (last.time, last.microstep)
    if trace.summary is not None and trace.summary.complete and trace.truncated is None:
        end = (trace.summary.end_time, trace.summary.end_microstep)

    def keep(time: int, microstep: int) -> bool:
        return (time, microstep) <= end

    entries = [e for e in trace.entries if keep(e.time, e.microstep)]
    ports = [p for p in trace.ports if keep(p.record.time, p.record.microstep)]
    digests = [d for d in trace.digests if keep(d.time, d.microstep)]
    if not digests:  # a summary claiming an end before the first tag
        raise TraceError(src, "no complete tag survived; nothing to recover")
    deadlines = [d for d in trace.deadlines if keep(d.time, d.microstep)]
    modes = [m for m in trace.modes if keep(m.time, m.microstep)]
    logs = [
        lg for lg in trace.logs if (lg.timestamp.sec * 1_000_000_000 + lg.timestamp.nsec) <= end[0]
    ]
    summary = Summary(
        complete=False,
        end_time=end[0],
        end_microstep=end[1],
        tags=len(digests),
        final_digest=digests[-1].digest,
        outputs=len(ports),
        entries=len(entries),
        deadline_misses=len(deadlines),
        stopped_by="recovered",
        recovered=True,
    )
    try:
        out = open(dst, "wb")  # noqa: SIM115
    except OSError as e:
        raise TraceError(dst, f"cannot write: {e.strerror}") from None
    with out:
        writer = TraceWriter(out, trace.manifest)
        # Messages are re-emitted grouped by tag, in the order a replay consumes them.
        by_tag: dict[tuple[int, int], list[tuple[str, int, bytes]]] = {}
        for entry in entries:
            by_tag.setdefault((entry.time, entry.microstep), []).append(
                (ENTRY_TOPICS[entry.kind], entry.time, encode(entry.model_dump()))
            )
        for p in ports:
            by_tag.setdefault((p.record.time, p.record.microstep), []).append(
                (PORT_PREFIX + p.record.port, p.record.time, p.data)
            )
        for ev in deadlines:
            by_tag.setdefault((ev.time, ev.microstep), []).append(
                ("/events/deadline", ev.time, encode(ev.model_dump()))
            )
        for mv in modes:
            by_tag.setdefault((mv.time, mv.microstep), []).append(
                ("/events/mode", mv.time, encode(mv.model_dump()))
            )
        for lg in logs:
            t = lg.timestamp.sec * 1_000_000_000 + lg.timestamp.nsec
            by_tag.setdefault((t, 0), []).append(("/foxglove/log", t, encode(lg.model_dump())))
        for d in digests:
            by_tag.setdefault((d.time, d.microstep), []).append(
                ("/digest", d.time, encode(d.model_dump()))
            )
        for tag in sorted(by_tag):
            writer.write(by_tag[tag])
        writer.finish(summary)
    return read_trace(dst)
