"""Rewriting a trace record by record, through the raw ``mcap`` record stream.

:func:`rewrite` copies a trace, letting a function change or drop each message and each
metadata record; everything else (schemas, channels, message order, times) is copied as it
is. It is the one MCAP rewrite in replaykit: ``replay tamper`` changes one recorded value
with it (to see ``verify`` name the change), and the tests forge traces with it. It bypasses
replaykit's reader on purpose, so what it writes is what any MCAP consumer would see, with
no repair: a tampered trace stays tampered.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from ..journal.canonical import encode
from ..reactor.tag import format_time
from .reader import TraceError, read_trace

#: ``transform(topic, message) -> message`` (None drops it); ``message`` is the decoded JSON.
Transform = Callable[[str, dict[str, Any]], dict[str, Any] | None]
#: ``meta(name, metadata) -> metadata`` for each metadata record.
MetaTransform = Callable[[str, dict[str, str]], dict[str, str]]


def rewrite(
    src: str,
    dst: str,
    transform: Transform | None = None,
    meta: MetaTransform | None = None,
    *,
    library: str = "replaykit rewrite",
) -> int:
    """Copy ``src`` to ``dst``, applying ``transform`` to each message and ``meta`` to each
    metadata record. Returns how many messages it changed or dropped.

    A changed message is written in canonical form; an unchanged one keeps its bytes.
    ``src`` is read without validation (use :func:`tamper` for untrusted files).
    """
    changed = 0
    with open(src, "rb") as f:
        records = list(StreamReader(f).records)
    with open(dst, "wb") as out:
        w = Writer(out, compression=CompressionType.NONE)
        w.start(profile="replaykit", library=library)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        topics: dict[int, str] = {}
        for r in records:
            if isinstance(r, Schema):
                schema_ids[r.id] = w.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel):
                channel_ids[r.id] = w.register_channel(
                    r.topic, r.message_encoding, schema_ids[r.schema_id], dict(r.metadata)
                )
                topics[r.id] = r.topic
            elif isinstance(r, Message):
                data = r.data
                if transform is not None:
                    # A fresh copy for the transform, so an edit in place still counts.
                    new = transform(topics[r.channel_id], json.loads(data))
                    if new is None:
                        changed += 1
                        continue
                    if new != json.loads(data):
                        changed += 1
                        data = encode(new)
                w.add_message(
                    channel_ids[r.channel_id], r.log_time, data, r.publish_time, r.sequence
                )
            elif isinstance(r, Metadata):
                md = dict(r.metadata)
                w.add_metadata(r.name, meta(r.name, md) if meta is not None else md)
        w.finish()
    return changed


class TamperError(TraceError):
    """Nothing to tamper with: no message matches, or the new value does not apply."""


#: ``value`` not given.
_UNSET: Any = object()


def tamper(
    src: str,
    dst: str,
    topic: str,
    at: int,
    *,
    value: Any = _UNSET,
    text: str | None = None,
    index: int = 0,
) -> dict[str, Any]:
    """Change one message of ``src``, write the result to ``dst``; return the message as it
    was.

    The message is the ``index``-th (from 0) on ``topic`` at logical time ``at``. ``value``
    replaces its value: a port record's or clock reading's ``value``, a call's ``reply``.
    ``text`` replaces the text of a call's LLM reply (an object with a ``text`` field),
    keeping its other fields. ``src`` is first read and validated as a trace.
    """
    if (value is _UNSET) == (text is None):
        raise ValueError("tamper needs exactly one of value and text")
    read_trace(src)
    if os.path.exists(dst) and os.path.samefile(src, dst):
        raise TamperError(dst, "is the input trace; write the tampered copy elsewhere")
    hit: dict[str, Any] = {}
    seen = 0

    def edit(t: str, msg: dict[str, Any]) -> dict[str, Any]:
        nonlocal seen
        if hit or t != topic or msg.get("time") != at:
            return msg
        seen += 1
        if seen - 1 != index:
            return msg
        hit.update(msg)
        field = "reply" if "reply" in msg else "value"
        if field not in msg:
            raise TamperError(src, f"a message on {topic} has no value or reply to replace")
        if text is None:
            return {**msg, field: value}
        old = msg.get("reply")
        if not (isinstance(old, dict) and isinstance(old.get("text"), str)):
            raise TamperError(src, f"the message on {topic} at {format_time(at)} has no reply text")
        return {**msg, "reply": {**old, "text": text}}

    folder = os.path.dirname(os.path.abspath(dst))
    fd, tmp = tempfile.mkstemp(prefix=".tamper-", suffix=".mcap", dir=folder)
    os.close(fd)
    try:
        rewrite(src, tmp, edit, library="replay tamper")
        if not hit:
            raise TamperError(
                src, f"no message #{index} on {topic} at {format_time(at)} (logical time)"
            )
        os.replace(tmp, dst)
    except McapError as e:
        raise TraceError(src, f"cannot rewrite: {e}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return hit
