"""Trace records and their digest, computed the same way live and in replay.

Every record is spliced from pre-encoded parts in sorted key order: byte for byte the
canonical encoding of the record's dict (a test checks), at a fraction of the cost, since a
value is encoded once, when it is set, and a call's request and reply once, for their digest.
"""

from __future__ import annotations

from .canonical import GENESIS, chain


def port_record(
    time: int, microstep: int, seq: int, reaction: str, port: str, value: bytes
) -> bytes:
    """Canonical bytes of one port record (``reaction``, ``port`` as JSON literals,
    ``value`` as its canonical encoding): the exact message data a trace stores."""
    return b"".join(
        (
            f'{{"microstep":{microstep},"port":{port},"reaction":{reaction},"seq":{seq},'
            f'"time":{time},"value":'.encode(),
            value,
            b"}",
        )
    )


def digest_record(time: int, microstep: int, digest: str, records: int) -> bytes:
    """Canonical bytes of a TagDigest."""
    return (
        f'{{"digest":"{digest}","microstep":{microstep},"records":{records},"time":{time}}}'
    ).encode()


class Digester:
    """Chains the tag digests: each tag's (topic, data) records after the previous digest.

    The chain starts from ``genesis`` (a trace's is the digest of its manifest's identity:
    see ``replaykit.trace.format.genesis``).
    """

    __slots__ = ("digest", "genesis", "tags")

    def __init__(self, genesis: str = GENESIS) -> None:
        self.genesis = genesis
        self.digest = genesis
        self.tags = 0

    def end(self, time: int, microstep: int, records: list[tuple[str, bytes]]) -> str:
        """Close a tag whose records are ``records``; return its digest."""
        self.digest = chain(self.digest, time, microstep, records)
        self.tags += 1
        return self.digest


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


def physical_entry(time: int, microstep: int, action: str, value: bytes) -> bytes:
    """Canonical bytes of a PhysicalEntry (``action`` as a JSON literal)."""
    return b"".join(
        (
            f'{{"action":{action},"kind":"physical","microstep":{microstep},'
            f'"time":{time},"value":'.encode(),
            value,
            b"}",
        )
    )
