"""A trace as its MCAP records, editable, and written back exactly as it was laid out.

:func:`load` reads a file with the raw ``mcap`` library (never replaykit's reader): the
header, then the data section as a list of items, each a metadata record or a chunk with
its records (schemas, channels, messages). :func:`write` writes such a list back with the
raw ``mcap`` writer, one chunk per item, so an unedited round trip is the original file byte
for byte (a test checks) and an edit changes only what it edits and the indexes and CRCs
that follow from it. This is how the tamper campaign and the tests forge traces: every CRC
valid, the framing faithful, one statement of the trace changed.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

from mcap.reader import breakup_chunk
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

Record = Schema | Channel | Message


@dataclass
class Item:
    """One data-section item: a metadata record, or a chunk's records."""

    metadata: Metadata | None = None
    records: list[Record] = field(default_factory=list)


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
        index_types=IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA,
    )
    w.start(profile=layout.header.profile, library=layout.header.library)
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    for it in layout.items:
        if it.metadata is not None:
            w.add_metadata(it.metadata.name, dict(it.metadata.metadata))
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
