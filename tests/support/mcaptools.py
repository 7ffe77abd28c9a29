"""Test tools that edit MCAP traces through the raw mcap record stream.

This is the "second path" into a trace: it never uses replaykit's reader, so tests built
on it check what an independent MCAP consumer sees, and tamper with traces the way an
attacker or a disk fault would. :func:`rewrite` is the product's own raw rewrite (the one
``replay tamper`` uses), re-exported for the tests.
"""

from __future__ import annotations

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from replaykit.trace.rewrite import Transform, rewrite

__all__ = ["Transform", "cdr_string", "metadata", "raw_messages", "rewrite", "ros2_bag"]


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


def cdr_string(text: str) -> bytes:
    """A ``std_msgs/msg/String`` in CDR, as ROS 2 serialises it (little-endian header)."""
    body = text.encode() + b"\0"
    return b"\x00\x01\x00\x00" + len(body).to_bytes(4, "little") + body


def ros2_bag(path: str, messages: int = 5, period_ns: int = 100_000_000) -> None:
    """A small MCAP file as rosbag2 writes one: profile ``ros2``, a ``ros2msg`` schema, CDR
    messages on ``/chatter``, zstd chunks, wall-clock log times. Not a replaykit trace."""
    start = 1_700_000_000_000_000_000
    with open(path, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="rosbag2 (test)")
        schema = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        channel = w.register_channel("/chatter", "cdr", schema, {"offered_qos_profiles": ""})
        for i in range(messages):
            t = start + i * period_ns
            w.add_message(channel, t, cdr_string(f"hello {i}"), t, i)
        w.finish()
