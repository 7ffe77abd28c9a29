"""``replay recover``: salvage a trace cut short by a crash.

Every complete chunk of the cut file is read (the recorder writes only whole tags into a
chunk, and reaches a flush checkpoint at least once per logical second); the result keeps
every tag up to the last whose digest record survived, exactly as recorded (signatures at
its checkpoints and the program's attachments included), and gets the summary a recording
stopped there would have, marked ``recovered``. ``replay verify`` then proves that prefix
like any trace.
"""

from __future__ import annotations

import os

from .reader import Trace, TraceError, read_trace
from .recorder import RecordingError, save_atomically, split_tags, summary_of, tally, write_trace


def _same_file(src: str, dst: str) -> bool:
    if os.path.abspath(src) == os.path.abspath(dst):
        return True
    try:
        return os.path.samefile(src, dst)  # a symlink or hard link to the input
    except OSError:
        return False


def recover(src: str, dst: str) -> Trace:
    """Write the recoverable prefix of ``src`` to ``dst``; return what was kept."""
    if _same_file(src, dst):
        raise TraceError(dst, "refusing to overwrite the trace being recovered")
    trace = read_trace(src, tolerate_truncation=True)
    tags, _partial, signatures = split_tags(trace.messages)
    if trace.summary is not None and trace.summary.complete and trace.truncated is None:
        end = (trace.summary.end_time, trace.summary.end_microstep)
        tags = [t for t in tags if t.tag <= end]
    if not tags:
        raise TraceError(src, "no complete tag survived; nothing to recover")
    counts = [0, 0, 0]
    for t in tags:
        for topic, _, _ in t.messages:
            tally(topic, counts)
    last = tags[-1]
    summary = summary_of(last.tag, len(tags), last.digest, counts, "recovered")
    # Copied as bytes (the program's files, which verify then proves against the source).
    files = [(a.name, a.media_type, a.data) for a in trace.attachments]
    try:
        save_atomically(
            dst,
            lambda f: write_trace(
                f,
                trace.manifest,
                tags,
                summary,
                sign=lambda tag, _d, _m: signatures.get(tag),
                attachments=files,
            ),
        )
    except RecordingError as e:
        raise TraceError(dst, "cannot write: " + str(e).rsplit(": ", 1)[-1]) from None
    return read_trace(dst)
