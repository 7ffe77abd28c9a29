"""Rewriting a trace record by record, through the raw ``mcap`` record stream.

:func:`load` reads a file as its header and data-section items (each a metadata record, an
attachment, or a chunk with its records); :func:`write` writes such a :class:`Layout` back
with the raw mcap writer, one chunk per chunk item, so an unedited round trip is the
original file byte for byte. :func:`rewrite` copies a trace that way, letting a function
change or drop each message and each metadata record; everything else (schemas, channels,
attachments, chunks, message order, times) is copied as it is. It is the one MCAP rewrite
in replaykit: ``replay tamper`` changes one recorded value with it (to see ``verify`` name
the change), and the tests and the tamper campaign forge traces with it. It bypasses
replaykit's reader on purpose, so what it writes is what any MCAP consumer would see, with
no repair: a tampered trace stays tampered.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import breakup_chunk
from mcap.records import Attachment, Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from ..journal.canonical import encode
from ..reactor.tag import format_time
from .format import index_types
from .reader import TraceError, read_trace

#: ``transform(topic, message) -> message`` (None drops it); ``message`` is the decoded JSON.
Transform = Callable[[str, dict[str, Any]], dict[str, Any] | None]
#: ``meta(name, metadata) -> metadata`` for each metadata record.
MetaTransform = Callable[[str, dict[str, str]], dict[str, str]]


Record = Schema | Channel | Message


@dataclass
class Item:
    """One data-section item: a metadata record, an attachment, or a chunk's records."""

    metadata: Metadata | None = None
    records: list[Record] = field(default_factory=list)
    attachment: Attachment | None = None


@dataclass
class Layout:
    """A trace file as its header and data-section items."""

    header: Header
    items: list[Item]

    def topics(self) -> dict[int, str]:
        """Channel id -> topic."""
        return {r.id: r.topic for it in self.items for r in it.records if isinstance(r, Channel)}

    def messages(self) -> list[tuple[Item, int, Message]]:
        """Every message with its item and position, in file order."""
        return [
            (it, k, r)
            for it in self.items
            for k, r in enumerate(it.records)
            if isinstance(r, Message)
        ]


def load(path: str) -> Layout:
    """The layout of the trace at ``path``."""
    with open(path, "rb") as f:
        return loads(f.read())


def loads(raw: bytes) -> Layout:
    """The layout of a trace held in memory."""
    header: Header | None = None
    items: list[Item] = []
    for r in StreamReader(io.BytesIO(raw), emit_chunks=True, validate_crcs=True).records:
        if isinstance(r, Header):
            header = r
        elif isinstance(r, Chunk):
            inner = breakup_chunk(r, validate_crc=True)
            items.append(Item(records=[x for x in inner if isinstance(x, Record)]))
        elif isinstance(r, Metadata):
            items.append(Item(metadata=r))
        elif isinstance(r, Attachment):
            items.append(Item(attachment=r))
        elif isinstance(r, Footer):  # the data section is done
            break
    assert header is not None, "no MCAP header"
    return Layout(header, items)


def write(layout: Layout, path: str) -> None:
    """Write ``layout`` with the raw mcap writer, one chunk per chunk item."""
    with open(path, "wb") as f:
        f.write(dumps(layout))


def dumps(layout: Layout) -> bytes:
    """``layout`` as file bytes."""
    out = io.BytesIO()
    w = Writer(
        out,
        chunk_size=1 << 40,
        compression=CompressionType.NONE,
        index_types=index_types(any(it.attachment is not None for it in layout.items)),
    )
    w.start(profile=layout.header.profile, library=layout.header.library)
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    for it in layout.items:
        if it.metadata is not None:
            w.add_metadata(it.metadata.name, dict(it.metadata.metadata))
            continue
        if it.attachment is not None:
            a = it.attachment
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            continue
        for r in it.records:
            if isinstance(r, Schema):
                schema_ids[r.id] = w.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel):
                channel_ids[r.id] = w.register_channel(
                    r.topic, r.message_encoding, schema_ids.get(r.schema_id, 0), r.metadata
                )
            else:
                w.add_message(
                    channel_ids.get(r.channel_id, r.channel_id),
                    r.log_time,
                    r.data,
                    r.publish_time,
                    r.sequence,
                )
        w.flush()
    w.finish()
    return out.getvalue()


def rewrite(
    src: str,
    dst: str,
    transform: Transform | None = None,
    meta: MetaTransform | None = None,
    *,
    library: str | None = None,
) -> int:
    """Copy ``src`` to ``dst``, applying ``transform`` to each message and ``meta`` to each
    metadata record. Returns how many messages it changed or dropped.

    The copy keeps the original's layout record for record (its chunks, its header unless
    ``library`` names another writer), so an unedited copy is the original byte for byte and
    an edited one differs only in what was edited and the indexes and CRCs that follow. A
    changed message is written in canonical form; an unchanged one keeps its bytes. ``src``
    is read without validation (use :func:`tamper` for untrusted files).
    """
    layout = load(src)
    if library is not None:
        layout.header = Header(profile=layout.header.profile, library=library)
    topics = layout.topics()
    changed = 0
    for item in layout.items:
        if item.metadata is not None:
            if meta is not None:
                md = meta(item.metadata.name, dict(item.metadata.metadata))
                item.metadata = Metadata(name=item.metadata.name, metadata=md)
            continue
        kept: list[Record] = []
        for r in item.records:
            if isinstance(r, Message) and transform is not None:
                # A fresh copy for the transform, so an edit in place still counts.
                new = transform(topics[r.channel_id], json.loads(r.data))
                if new is None:
                    changed += 1
                    continue
                if new != json.loads(r.data):
                    changed += 1
                    r = dataclasses.replace(r, data=encode(new))
            kept.append(r)
        item.records = kept
    write(layout, dst)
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
        rewrite(src, tmp, edit)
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
