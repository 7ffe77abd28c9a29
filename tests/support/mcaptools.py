"""Test tools that edit MCAP traces through the raw mcap record stream.

This is the "second path" into a trace: it never uses replaykit's reader, so tests built
on it check what an independent MCAP consumer sees, and tamper with traces the way an
attacker or a disk fault would. :func:`rewrite` is the product's own raw rewrite (the one
``replay tamper`` uses), re-exported for the tests.
"""

from __future__ import annotations

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from replaykit.trace.rewrite import Transform, rewrite

__all__ = ["Transform", "metadata", "raw_messages", "rewrite"]


def raw_messages(path: str) -> list[tuple[str, Message, bytes]]:
    """(topic, message, schema text) for every message, via the raw record stream."""
    schemas: dict[int, bytes] = {}
    channels: dict[int, Channel] = {}
    out = []
    with open(path, "rb") as f:
        for r in StreamReader(f, validate_crcs=True).records:
            if isinstance(r, Schema):
                schemas[r.id] = r.data
            elif isinstance(r, Channel):
                channels[r.id] = r
            elif isinstance(r, Message):
                ch = channels[r.channel_id]
                out.append((ch.topic, r, schemas[ch.schema_id]))
    return out


def metadata(path: str) -> dict[str, dict[str, str]]:
    """Every metadata record, by name."""
    with open(path, "rb") as f:
        return {
            r.name: dict(r.metadata) for r in StreamReader(f).records if isinstance(r, Metadata)
        }
