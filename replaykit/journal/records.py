"""Output records and their digest, computed the same way live and in replay."""

from __future__ import annotations

from typing import Any

from .canonical import GENESIS, chain, encode


def port_record(time: int, microstep: int, seq: int, reaction: str, port: str, value: Any) -> bytes:
    """Canonical bytes of one port record: the exact message data a trace stores."""
    return encode(
        {
            "time": time,
            "microstep": microstep,
            "seq": seq,
            "reaction": reaction,
            "port": port,
            "value": value,
        }
    )


class Digester:
    """Accumulates one tag's port records and chains the tag digests."""

    __slots__ = ("digest", "records", "tags")

    def __init__(self) -> None:
        self.digest = GENESIS
        self.records: list[bytes] = []
        self.tags = 0

    def add(self, record: bytes) -> None:
        """A record of the current tag."""
        self.records.append(record)

    def end(self, time: int, microstep: int) -> tuple[str, list[bytes]]:
        """Close the tag: return its digest and records, start the next."""
        records = self.records
        self.digest = chain(self.digest, time, microstep, records)
        self.records = []
        self.tags += 1
        return self.digest, records


# Journal entries, spliced from pre-encoded parts in sorted key order: byte-for-byte the
# canonical encoding of the entry's dict (a test checks), at a fraction of the cost, since a
# call's request and reply are encoded once, for their digest, and reused here.


def clock_entry(
    time: int, microstep: int, reaction: str, index: int, reason: str, value: int
) -> bytes:
    """Canonical bytes of a ClockEntry (``reaction`` and ``reason`` as JSON literals)."""
    return (
        f'{{"index":{index},"kind":"clock","lag_ns":{value - time},"microstep":{microstep},'
        f'"reaction":{reaction},"reason":{reason},"time":{time},"value":{value}}}'
    ).encode()


def call_entry(
    time: int,
    microstep: int,
    reaction: str,
    index: int,
    name: str,
    request_digest: str,
    request: bytes,
    reply: bytes,
    duration: int,
    source: str,
) -> bytes:
    """Canonical bytes of a CallEntry (strings as JSON literals, request/reply encoded)."""
    return b"".join(
        (
            f'{{"duration_ns":{duration},"index":{index},"kind":"call","microstep":{microstep},'
            f'"name":{name},"reaction":{reaction},"reply":'.encode(),
            reply,
            b',"request":',
            request,
            f',"request_digest":"{request_digest}","source":{source},"time":{time}}}'.encode(),
        )
    )


def random_entry(
    time: int, microstep: int, reaction: str, index: int, name: str, value: float
) -> bytes:
    """Canonical bytes of a RandomEntry."""
    return (
        f'{{"index":{index},"kind":"random","microstep":{microstep},"name":{name},'
        f'"reaction":{reaction},"time":{time},"value":{value!r}}}'
    ).encode()
