"""Output records and their digest, computed the same way live and in replay."""

from __future__ import annotations

from typing import Any

from .canonical import GENESIS, chain, encode


def port_record(time: int, microstep: int, seq: int, reaction: str, port: str, value: Any) -> bytes:
    """Canonical bytes of one port record: the exact message data a trace stores."""
    return encode({
        "time": time, "microstep": microstep, "seq": seq, "reaction": reaction, "port": port,
        "value": value,
    })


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
