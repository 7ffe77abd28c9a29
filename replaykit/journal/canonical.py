"""Canonical encoding of values, and the per-tag digest chain.

"Bit-identical" means identical canonical bytes. The encoding is JSON with sorted keys, no
whitespace, floats in their shortest round-trip form, enums by name, tuples as lists, bytes
and non-finite floats as tagged objects, and no object identity anywhere. Each tag's records
are chained into a SHA-256 digest (inputs, outputs and events alike, each with its channel),
so the final digest identifies a whole run.
"""

from __future__ import annotations

import enum
import hashlib
import json
import math
from typing import Any

from ..errors import ReplayKitError

#: Digest every chain starts from; changing the encoding or the chain must change this.
GENESIS = hashlib.sha256(b"replaykit trace v2").hexdigest()


class CanonicalError(ReplayKitError):
    """A value has no canonical encoding (e.g. an arbitrary object set on a port)."""


_SCALARS = frozenset({str, int, bool, type(None)})


def to_plain(value: Any) -> Any:
    """Reduce ``value`` to JSON-compatible data in canonical form."""
    t = type(value)
    if t in _SCALARS:
        return value
    if t is float:
        if math.isfinite(value):
            return value
        return {"$float": "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")}
    if t is list or t is tuple:
        return [to_plain(v) for v in value]
    if t is dict:
        for k in value:
            if type(k) is not str:
                raise CanonicalError(f"dict key {k!r} is not a string")
        # In sorted key order, as the encoding writes it and a replay decodes it.
        return {k: to_plain(value[k]) for k in sorted(value)}
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, bool | int | str):  # subclasses of the scalars
        return (
            bool(value)
            if isinstance(value, bool)
            else (int(value) if isinstance(value, int) else str(value))
        )
    if isinstance(value, float):
        return to_plain(float(value))
    if isinstance(value, list | tuple):
        return [to_plain(v) for v in value]
    if isinstance(value, dict):
        return to_plain(dict(value))
    if isinstance(value, bytes | bytearray):
        return {"$bytes": bytes(value).hex()}
    to_json = getattr(value, "to_json", None)
    if callable(to_json):
        return to_plain(to_json())
    fields = getattr(value, "__dict__", None)
    if type(fields) is dict and not isinstance(value, type):
        # A plain object (an LF program's values are arbitrary Python objects): its class
        # and its fields, never its identity.
        cls = type(value)
        return {"$object": f"{cls.__module__}.{cls.__qualname__}", "fields": to_plain(fields)}
    raise CanonicalError(f"{type(value).__name__} value has no canonical encoding: {value!r:.60}")


# No circular check: to_plain has already built a tree (a cyclic value never gets here).
_dumps = json.JSONEncoder(
    sort_keys=True,
    separators=(",", ":"),
    ensure_ascii=False,
    allow_nan=False,
    check_circular=False,
).encode


def string(text: str) -> str:
    """A JSON string literal, as the canonical encoding writes it."""
    return _dumps(text)


def encode(value: Any) -> bytes:
    """Canonical bytes of ``value``."""
    t = type(value)
    # The commonest port values, as the JSON encoder writes them (float.__repr__ and
    # int.__repr__ are what it calls), without its per-call set-up.
    if t is float and math.isfinite(value):
        return float.__repr__(value).encode()
    if t is int:
        return int.__repr__(value).encode()
    if t is str:
        return _dumps(value).encode()
    return _dumps(to_plain(value)).encode()


def digest(value: Any) -> str:
    """SHA-256 of the canonical encoding, hex."""
    return hashlib.sha256(encode(value)).hexdigest()


def chain(previous: str, time: int, microstep: int, records: list[tuple[str, bytes]]) -> str:
    """The digest of one tag: previous digest, the tag, and its (topic, data) records in order.

    Each record enters as its topic and its bytes, each prefixed by its length, so a record
    moved to another channel or split differently changes the digest.
    """
    h = hashlib.sha256(previous.encode())
    h.update(f"|{time}|{microstep}|{len(records)}|".encode())
    for topic, data in records:
        t = topic.encode()
        h.update(len(t).to_bytes(8, "little"))
        h.update(t)
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def roundtrip(value: Any) -> tuple[Any, bytes]:
    """``value`` as a replay will see it (canonical JSON decoded again), and its bytes.

    A live run hands the program this form, not the original object, so that live and
    replay cannot differ by a tuple that came back as a list.
    """
    # The plain form is what decoding the bytes gives (dicts in sorted key order, lists
    # for tuples, floats that round-trip exactly), without decoding them.
    plain = to_plain(value)
    return plain, _dumps(plain).encode()
