"""Mutations of a good trace: every way a file on disk can be damaged or crafted.

Each mutation writes one file (or makes a directory, or names a missing path) and says
what it did: a *class* (``bitflip``, ``truncate``, ``manifest``...) and a detail. Byte-level
classes work on the raw framing (:mod:`.mcapraw`); the ``+crc`` variants recompute the
CRCs afterwards so the damage gets past the CRC check into the record and JSON parsers.
Semantic classes (``manifest``, ``summary``, ``message``, ``schema``, ``channel``) rebuild
the file with the mcap writer, changing one thing.
"""

from __future__ import annotations

import json
import os
import random
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from . import mcapraw

#: Mutation classes and their weights in a random campaign.
WEIGHTS: dict[str, int] = {
    "bitflip": 22,
    "bitflip+crc": 14,
    "truncate": 8,
    "zero-range": 4,
    "zero-range+crc": 3,
    "chunk-order": 5,
    "magic": 2,
    "length-field": 8,
    "schema": 4,
    "manifest": 9,
    "summary": 4,
    "message": 11,
    "channel": 2,
    "foreign": 2,
    "random-bytes": 2,
}

#: Values of the wrong type (or absurd) for any JSON field.
WRONG: list[Any] = [
    None,
    "x",
    "",
    -1,
    0,
    1.5,
    True,
    [],
    {},
    [1, 2],
    {"a": 1},
    10**30,
    -(10**30),
    "9" * 500,
    "\u0000",
    "é" * 10,
    1e308,
    [[[[[[[[]]]]]]]],
]

NESTED = "[" * 100_000 + "]" * 100_000


@dataclass
class Mutant:
    """A damaged input: where it is and how it was made."""

    path: str
    cls: str
    detail: str


@dataclass
class Source:
    """A good trace, read once: its bytes, framing and decoded records."""

    name: str
    path: str
    raw: bytes
    recs: list[mcapraw.Rec]
    records: list[Schema | Channel | Message | Metadata]

    @classmethod
    def load(cls, name: str, path: str) -> Source:
        """Read ``path`` (a valid trace)."""
        raw = Path(path).read_bytes()
        with open(path, "rb") as f:
            records = [
                r
                for r in StreamReader(f).records
                if isinstance(r, Schema | Channel | Message | Metadata)
            ]
        # A chunk repeats no records; the summary section repeats schemas and channels.
        seen: set[tuple[str, int]] = set()
        unique: list[Schema | Channel | Message | Metadata] = []
        for r in records:
            if isinstance(r, Schema | Channel):
                key = (type(r).__name__, r.id)
                if key in seen:
                    continue
                seen.add(key)
            unique.append(r)
        return cls(name, path, raw, mcapraw.scan(raw), unique)


# --------------------------------------------------------------------------- rebuilding

MessageEdit = Callable[[str, Message], list[tuple[int, bytes]] | None]


def rebuild(
    src: Source,
    dst: str,
    *,
    metadata: Callable[[str, dict[str, str]], list[tuple[str, dict[str, str]]]] | None = None,
    schema: Callable[[Schema], tuple[str, str, bytes]] | None = None,
    channel: Callable[[str, str], tuple[str, str]] | None = None,
    message: Callable[[int, str, Message], list[tuple[int, bytes]]] | None = None,
    compression: CompressionType = CompressionType.NONE,
    chunked: bool = True,
) -> None:
    """Write ``src`` again to ``dst``, letting each callback replace what it is given.

    ``message(i, topic, msg)`` returns the (log time, data) pairs to write in its place
    (none drops it, two duplicate it).
    """
    with open(dst, "wb") as out:
        w = Writer(out, compression=compression, chunk_size=64 * 1024, use_chunking=chunked)
        w.start(profile="replaykit", library="campaign")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        topics: dict[int, str] = {}
        index = 0
        for r in src.records:
            if isinstance(r, Schema):
                name, enc, data = schema(r) if schema else (r.name, r.encoding, r.data)
                schema_ids[r.id] = w.register_schema(name, enc, data)
            elif isinstance(r, Channel):
                topic, enc = (
                    channel(r.topic, r.message_encoding)
                    if channel
                    else (r.topic, r.message_encoding)
                )
                channel_ids[r.id] = w.register_channel(
                    topic, enc, schema_ids.get(r.schema_id, 0), dict(r.metadata)
                )
                topics[r.id] = r.topic
            elif isinstance(r, Message):
                items = (
                    [(r.log_time, r.data)]
                    if message is None
                    else message(index, topics[r.channel_id], r)
                )
                index += 1
                for log_time, data in items:
                    w.add_message(channel_ids[r.channel_id], log_time, data, log_time, r.sequence)
            elif isinstance(r, Metadata):
                items_md = (
                    [(r.name, dict(r.metadata))]
                    if metadata is None
                    else metadata(r.name, dict(r.metadata))
                )
                for name, md in items_md:
                    w.flush()  # as the recorder: a metadata record follows whole chunks
                    w.add_metadata(name, md)
        w.finish()


def _json_edit(rng: random.Random, doc: Any) -> tuple[Any, str]:
    """One edit somewhere in a JSON document: remove a field, wrong type, deep nesting."""
    paths: list[list[str | int]] = []

    def walk(node: Any, path: list[str | int], depth: int) -> None:
        paths.append(path)
        if depth > 4:
            return
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, [*path, k], depth + 1)
        elif isinstance(node, list):
            for i, v in enumerate(node[:5]):
                walk(v, [*path, i], depth + 1)

    walk(doc, [], 0)
    path = rng.choice(paths[1:] or paths)
    op = rng.choice(["remove", "wrong-type", "wrong-type", "nest", "extra"])
    if not path:
        return rng.choice(WRONG), "whole document replaced"
    parent = doc
    for step in path[:-1]:
        parent = parent[step]
    last = path[-1]
    where = ".".join(str(p) for p in path)
    if op == "remove":
        if isinstance(parent, dict):
            del parent[last]
        else:
            parent.pop(int(last))
        return doc, f"{where} removed"
    if op == "extra" and isinstance(parent, dict):
        parent["unexpected_field"] = rng.choice(WRONG)
        return doc, f"extra field next to {where}"
    if op == "nest":
        depth = rng.choice([50, 200, 300, 990, 5000])
        value: Any = 0
        for _ in range(min(depth, 900)):
            value = [value]
        parent[last] = value  # json.dumps refuses deeper; deeper ones are spliced as text
        return doc, f"{where} nested {depth} deep"
    value = rng.choice(WRONG)
    parent[last] = value
    return doc, f"{where} = {json.dumps(value)[:30]}"


def _dumps(doc: Any) -> str:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


# ------------------------------------------------------------------------------ classes


def m_bitflip(rng: random.Random, src: Source, dst: str, crc: bool) -> str:
    buf = bytearray(src.raw)
    kinds = sorted({r.name for r in src.recs})
    kind = rng.choice(kinds)
    rec = rng.choice([r for r in src.recs if r.name == kind])
    flips = rng.choice([1, 1, 1, 2, 8])
    for _ in range(flips):
        pos = rng.randrange(rec.offset, rec.end)
        buf[pos] ^= 1 << rng.randrange(8)
    if crc:
        mcapraw.fix_crcs(buf)
    Path(dst).write_bytes(bytes(buf))
    return f"{kind}: {flips} bit(s)"


def m_truncate(rng: random.Random, src: Source, dst: str) -> str:
    if rng.random() < 0.5:
        cut = rng.randrange(0, len(src.raw))
    else:  # right at or next to a record boundary
        rec = rng.choice(src.recs)
        cut = max(0, rec.offset + rng.choice([0, 1, 9, rec.length + 9 - 1]))
    Path(dst).write_bytes(src.raw[:cut])
    return f"cut at {cut} of {len(src.raw)}"


def m_zero(rng: random.Random, src: Source, dst: str, crc: bool) -> str:
    buf = bytearray(src.raw)
    start = rng.randrange(0, len(buf))
    n = rng.choice([1, 4, 8, 64, 512, 4096, 65536])
    buf[start : start + n] = bytes(min(n, len(buf) - start))
    if crc:
        mcapraw.fix_crcs(buf)
    Path(dst).write_bytes(bytes(buf))
    return f"{n} bytes zeroed at {start}"


def m_chunk_order(rng: random.Random, src: Source, dst: str) -> str:
    raw = src.raw
    top = [r for r in src.recs if r.chunk is None]
    chunks = [r for r in top if r.opcode == mcapraw.CHUNK]
    pieces = [raw[r.offset : r.end] for r in chunks]
    op = rng.choice(
        ["swap", "duplicate", "drop", "reverse"] if len(chunks) > 1 else ["duplicate", "drop"]
    )
    detail = op
    if op == "swap":
        i, j = rng.sample(range(len(chunks)), 2)
        pieces[i], pieces[j] = pieces[j], pieces[i]
        detail = f"swap chunks {i} and {j}"
    elif op == "duplicate":
        i = rng.randrange(len(chunks))
        pieces.insert(rng.randrange(len(pieces) + 1), pieces[i])
        detail = f"duplicate chunk {i}"
    elif op == "drop":
        i = rng.randrange(len(chunks))
        pieces.pop(i)
        detail = f"drop chunk {i}"
    else:
        pieces.reverse()
    # Chunks, and the message indexes between them, sit between the first and last chunk.
    first, last = chunks[0].offset, chunks[-1].end
    body = b"".join(pieces)
    buf = bytearray(raw[:first] + body + raw[last:])
    if rng.random() < 0.7:
        mcapraw.fix_crcs(buf)
        detail += " (+crc)"
    Path(dst).write_bytes(bytes(buf))
    return detail


def m_magic(rng: random.Random, src: Source, dst: str) -> str:
    buf = bytearray(src.raw)
    where = rng.choice(["head", "tail", "both", "version"])
    if where in ("head", "both"):
        buf[0:8] = rng.choice([b"\x89MCAX0\r\n", b"\x00" * 8, b"PK\x03\x04....", b"\x89MCAP1\r\n"])
    if where in ("tail", "both"):
        buf[-8:] = b"\x89MCAX0\r\n"
    if where == "version":
        buf[5] = ord("9")
    Path(dst).write_bytes(bytes(buf))
    return where


def m_length(rng: random.Random, src: Source, dst: str) -> str:
    buf = bytearray(src.raw)
    rec = rng.choice(src.recs)
    fields = mcapraw.length_fields(buf, rec)
    name, at, width = rng.choice(fields)
    old = int.from_bytes(buf[at : at + width], "little")
    limit = 2 ** (8 * width) - 1
    value = rng.choice(
        [
            2**31,
            2**31 - 1,
            2**32 - 1,
            2**40,
            2**63,
            2**64 - 1,
            16 * 2**20 + 1,
            0,
            1,
            21,
            old - 1,
            old + 1,
            old * 2,
        ]
    )
    value = max(0, min(value, limit))
    buf[at : at + width] = value.to_bytes(width, "little")
    crc = rec.chunk is not None and rng.random() < 0.6
    if crc:
        mcapraw.fix_crcs(buf)
    Path(dst).write_bytes(bytes(buf))
    return f"{rec.name} {name} {old} -> {value}" + (" (+crc)" if crc else "")


def m_schema(rng: random.Random, src: Source, dst: str) -> str:
    target = rng.choice([r.id for r in src.records if isinstance(r, Schema)])
    what = rng.choice(
        [
            "text-garbage",
            "text-empty",
            "text-nested",
            "text-not-utf8",
            "text-other-schema",
            "name",
            "encoding",
        ]
    )

    def edit(s: Schema) -> tuple[str, str, bytes]:
        if s.id != target:
            return s.name, s.encoding, s.data
        if what == "text-garbage":
            return s.name, s.encoding, rng.randbytes(rng.randrange(1, 2000))
        if what == "text-empty":
            return s.name, s.encoding, b""
        if what == "text-nested":
            return s.name, s.encoding, NESTED.encode()
        if what == "text-not-utf8":
            return s.name, s.encoding, b"\xff\xfe" + s.data
        if what == "text-other-schema":
            return s.name, s.encoding, b'{"type":"object","properties":{"x":{"type":"string"}}}'
        if what == "name":
            return rng.choice(["", "evil.Schema", "x" * 10000]), s.encoding, s.data
        return s.name, rng.choice(["protobuf", "", "ros1msg"]), s.data

    rebuild(src, dst, schema=edit)
    return what


def _metadata_edit(
    rng: random.Random, which: str
) -> tuple[Callable[[str, dict[str, str]], list[tuple[str, dict[str, str]]]], list[str]]:
    detail: list[str] = []
    key = "manifest" if which == "replaykit.manifest" else "summary"
    op = rng.choice(
        [
            "field",
            "field",
            "field",
            "field",
            "config",
            "not-json",
            "not-object",
            "nested",
            "no-key",
            "renamed",
            "duplicated",
            "extra-key",
            "version",
            "program",
        ]
    )

    def edit(name: str, md: dict[str, str]) -> list[tuple[str, dict[str, str]]]:
        if name != which:
            return [(name, md)]
        raw = md.get(key, "{}")
        doc = json.loads(raw)
        if op == "field" or (op == "config" and key == "summary"):
            doc, d = _json_edit(rng, doc)
            detail.append(d)
            return [(name, {key: _dumps(doc)})]
        if op == "config":
            cfg = doc.setdefault("config", {})
            field = rng.choice(sorted(cfg) or ["x"])
            value = rng.choice(
                [
                    *WRONG,
                    "/etc/passwd",
                    "stop_sign",
                    "nan",
                    "-5",
                    10**12,
                    {"name": "x"},
                    float("nan"),
                ]
            )
            cfg[field] = value
            detail.append(f"config.{field} = {json.dumps(value)[:30]}")
            return [(name, {key: _dumps(doc)})]
        if op == "not-json":
            detail.append("not JSON")
            return [(name, {key: raw[: len(raw) // 2]})]
        if op == "not-object":
            detail.append("JSON list")
            return [(name, {key: "[1, 2, 3]"})]
        if op == "nested":
            detail.append("nested 100,000 deep")
            return [(name, {key: NESTED})]
        if op == "no-key":
            detail.append(f"no '{key}' key")
            return [(name, {"other": raw})]
        if op == "renamed":
            detail.append("record renamed")
            return [(name + ".x", md)]
        if op == "duplicated":
            doc2, d = _json_edit(rng, json.loads(raw))
            detail.append(f"duplicated, second one with {d}")
            return [(name, md), (name, {key: _dumps(doc2)})]
        if op == "extra-key":
            detail.append("extra key")
            return [(name, {**md, "zzz": "1" * 1000})]
        if op == "version":
            v = rng.choice([99, 0, -1, "1", 1.0, True, None, 2**70])
            doc["format_version"] = v
            detail.append(f"format_version = {json.dumps(v)}")
            return [(name, {key: _dumps(doc)})]
        prog = rng.choice(
            ["replaykit.examples.oracle", "replaykit.coach", "os:system", "", "../../etc/passwd"]
        )
        if isinstance(doc.get("program"), dict):
            doc["program"]["id"] = prog
        detail.append(f"program.id = {prog!r}")
        return [(name, {key: _dumps(doc)})]

    return edit, detail


def m_metadata(rng: random.Random, src: Source, dst: str, which: str) -> str:
    edit, detail = _metadata_edit(rng, which)
    rebuild(src, dst, metadata=edit)
    return "; ".join(detail) or "no such record"


def _kind(topic: str) -> str:
    """``/port/<fqn>`` -> ``/port``; the fixed topics as they are."""
    return "/port" if topic.startswith("/port/") else topic


def m_message(rng: random.Random, src: Source, dst: str) -> str:
    msgs = [(i, r) for i, r in enumerate(r for r in src.records if isinstance(r, Message))]
    topics: dict[int, str] = {r.id: r.topic for r in src.records if isinstance(r, Channel)}
    kinds = sorted({_kind(topics[m.channel_id]) for _, m in msgs})
    kind = rng.choice(kinds)
    candidates = [i for i, m in msgs if _kind(topics[m.channel_id]) == kind]
    target = rng.choice(candidates)
    op = rng.choice(
        [
            "json",
            "json",
            "json",
            "value",
            "time",
            "drop",
            "duplicate",
            "move",
            "raw",
            "huge",
            "nested",
        ]
    )
    detail = [f"{kind} #{target}: {op}"]
    moved: list[tuple[int, bytes]] = []

    def edit(i: int, topic: str, m: Message) -> list[tuple[int, bytes]]:
        if i == target + 7 and moved:
            return [(m.log_time, m.data), *moved]
        if i != target:
            return [(m.log_time, m.data)]
        doc = json.loads(m.data)
        if op == "json":
            doc, d = _json_edit(rng, doc)
            detail.append(d)
            return [(m.log_time, _dumps(doc).encode())]
        if op == "value":
            field = rng.choice(
                [
                    k
                    for k in (
                        "value",
                        "digest",
                        "reply",
                        "request_digest",
                        "duration_ns",
                        "lag_ns",
                        "index",
                        "seq",
                        "reaction",
                        "port",
                        "name",
                    )
                    if k in doc
                ]
                or sorted(doc)
            )
            old = doc[field]
            doc[field] = (
                old + rng.choice([1, -1, 10**9, 10**18])
                if isinstance(old, int) and not isinstance(old, bool)
                else rng.choice(WRONG)
            )
            detail.append(f"{field}: {json.dumps(old)[:20]} -> {json.dumps(doc[field])[:20]}")
            return [(m.log_time, _dumps(doc).encode())]
        if op == "time":
            t = rng.choice([-1, 0, 2**63, 2**64, 10**18, max(0, m.log_time - 10**9)])
            doc["time"] = t
            detail.append(f"time {m.log_time} -> {t}")
            return [(max(0, min(t, 2**64 - 1)), _dumps(doc).encode())]
        if op == "drop":
            return []
        if op == "duplicate":
            return [(m.log_time, m.data), (m.log_time, m.data)]
        if op == "move":
            moved.append((m.log_time, m.data))
            return []
        if op == "raw":
            data = rng.choice(
                [
                    b"",
                    b"{",
                    b"[]",
                    b"null",
                    b"\xff\xfe\x00",
                    b"NaN",
                    b'{"time": NaN}',
                    m.data + b"garbage",
                    m.data[:-1],
                    m.data.replace(b"{", b'{"time":1,', 1),
                ]
            )
            detail.append(repr(data[:20]))
            return [(m.log_time, data)]
        if op == "huge":
            n = rng.choice([4 * 2**20 + 1, 5 * 2**20])
            doc[rng.choice(sorted(doc))] = "x" * n
            detail.append(f"{n} byte field")
            return [(m.log_time, _dumps(doc).encode())]
        field = rng.choice(sorted(doc))
        depth = rng.choice([100, 240, 260, 1000, 100_000])
        text = _dumps({**doc, field: 0}).replace(
            f'"{field}":0', f'"{field}":' + "[" * depth + "]" * depth, 1
        )
        detail.append(f"{field} nested {depth} deep")
        return [(m.log_time, text.encode())]

    rebuild(src, dst, message=edit)
    return "; ".join(detail)


def m_channel(rng: random.Random, src: Source, dst: str) -> str:
    topics = [r.topic for r in src.records if isinstance(r, Channel)]
    target = rng.choice(topics)
    op = rng.choice(["topic", "encoding", "undeclared", "schema-missing"])
    if op == "undeclared":
        raw = bytearray(src.raw)
        msgs = [r for r in src.recs if r.name == "chunk:Message"]
        rec = rng.choice(msgs)
        struct.pack_into("<H", raw, rec.content, rng.choice([999, 0xFFFF]))
        mcapraw.fix_crcs(raw)
        Path(dst).write_bytes(bytes(raw))
        return "message on an undeclared channel id"
    if op == "schema-missing":
        rebuild(src, dst)  # then point one channel at a schema id that does not exist
        raw = bytearray(Path(dst).read_bytes())
        chans = [r for r in mcapraw.scan(raw) if r.name.endswith("Channel")]
        rec = rng.choice(chans)
        struct.pack_into("<H", raw, rec.content + 2, 777)
        mcapraw.fix_crcs(raw)
        Path(dst).write_bytes(bytes(raw))
        return "channel names a schema id that does not exist"

    def edit(topic: str, enc: str) -> tuple[str, str]:
        if topic != target:
            return topic, enc
        if op == "topic":
            return rng.choice(
                ["/robot/pose", "", "/port/", "/journal/clockx", "/digest/x", "/port/" + "x" * 5000]
            ), enc
        return topic, rng.choice(["protobuf", "cbor", "", "JSON"])

    rebuild(src, dst, channel=edit)
    return f"{target}: {op}"


FOREIGN = (
    "robot",
    "empty-mcap",
    "metadata-only",
    "channels-no-manifest",
    "lz4",
    "zstd",
    "unknown-compression",
    "zstd-bomb",
    "attachment",
    "unchunked",
    "ros1",
)


def m_foreign(rng: random.Random, src: Source, dst: str, kind: str | None = None) -> str:
    kind = kind or rng.choice(FOREIGN)
    if kind in ("lz4", "zstd", "unchunked"):
        comp = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}.get(
            kind, CompressionType.NONE
        )
        rebuild(src, dst, compression=comp, chunked=kind != "unchunked")
        return kind
    if kind == "unknown-compression":
        Path(dst).write_bytes(mcapraw.set_chunk_compression(src.raw, "brotli"))
        return kind
    if kind == "zstd-bomb":
        Path(dst).write_bytes(zstd_bomb(src, rng.choice([2**33, 1000, 16 * 2**20])))
        return kind
    with open(dst, "wb") as f:
        w = Writer(f)
        w.start(profile="ros1" if kind == "ros1" else "", library="foreign")
        if kind == "robot":
            sid = w.register_schema("pose", "jsonschema", b"{}")
            ch = w.register_channel("/robot/pose", "json", sid)
            for i in range(20):
                w.add_message(ch, i, b'{"x": %d}' % i, i)
        elif kind == "metadata-only":
            w.add_metadata("other.tool", {"k": "v"})
        elif kind == "channels-no-manifest":
            sid = w.register_schema("replaykit.TagDigest", "jsonschema", b"{}")
            ch = w.register_channel("/digest", "json", sid)
            w.add_message(ch, 0, b'{"time":0,"microstep":0,"digest":"00","records":0}', 0)
        elif kind == "attachment":
            w.add_attachment(0, 0, "blob.bin", "application/octet-stream", b"\x00" * 1000)
            for name, md in ((r.name, r.metadata) for r in src.records if isinstance(r, Metadata)):
                w.add_metadata(name, dict(md))
        elif kind == "ros1":
            sid = w.register_schema("std_msgs/String", "ros1msg", b"string data")
            ch = w.register_channel("/chatter", "ros1", sid)
            w.add_message(ch, 0, b"\x05\x00\x00\x00hello", 0)
        w.finish()
    return kind


def zstd_bomb(src: Source, claim: int) -> bytes:
    """A valid trace plus one zstd chunk of 64 MiB of zeros (a few KiB compressed) that
    claims ``claim`` uncompressed bytes."""
    import zstandard

    data = zstandard.ZstdCompressor(level=3, write_content_size=False).compress(bytes(64 * 2**20))
    comp = b"zstd"
    content = (
        struct.pack("<QQQI", 0, 0, claim, 0)
        + struct.pack("<I", len(comp))
        + comp
        + struct.pack("<Q", len(data))
        + data
    )
    chunk = bytes([mcapraw.CHUNK]) + struct.pack("<Q", len(content)) + content
    first = next(r for r in src.recs if r.opcode == mcapraw.CHUNK)
    return src.raw[: first.offset] + chunk + src.raw[first.offset :]


def m_random(rng: random.Random, src: Source, dst: str) -> str:
    n = rng.choice([1, 7, 8, 9, 100, 5000, 200_000])
    op = rng.choice(["bytes", "magic+bytes", "magic+frames"])
    if op == "bytes":
        data = rng.randbytes(n)
    elif op == "magic+bytes":
        data = mcapraw.MAGIC + rng.randbytes(n)
    else:  # plausible framing with random content
        parts = [mcapraw.MAGIC]
        for _ in range(rng.randrange(1, 50)):
            body = rng.randbytes(rng.randrange(0, 200))
            parts.append(bytes([rng.randrange(1, 16)]) + len(body).to_bytes(8, "little") + body)
        data = b"".join(parts)
    Path(dst).write_bytes(data)
    return f"{op} ({len(data)} bytes)"


SPECIALS = (
    "empty",
    "directory",
    "missing",
    "fifo",
    "dev-null",
    "sparse-3GiB",
    "only-magic",
    "header-only",
    "nested-manifest",
    "2GiB-record",
    "nested-message",
)


def m_special(kind: str, src: Source, dst: str) -> str:
    if kind == "empty":
        Path(dst).write_bytes(b"")
    elif kind == "directory":
        os.makedirs(dst, exist_ok=True)
    elif kind == "missing":
        pass
    elif kind == "fifo":
        os.mkfifo(dst)
    elif kind == "dev-null":
        os.symlink("/dev/null", dst)
    elif kind == "sparse-3GiB":
        with open(dst, "wb") as f:
            f.write(src.raw[:4096])
            f.truncate(3 * 2**30)
    elif kind == "only-magic":
        Path(dst).write_bytes(mcapraw.MAGIC)
    elif kind == "header-only":
        Path(dst).write_bytes(src.raw[: src.recs[0].end])
    elif kind == "nested-manifest":
        rebuild(
            src,
            dst,
            metadata=lambda n, md: [(n, {"manifest": NESTED} if n.endswith("manifest") else md)],
        )
    elif kind == "2GiB-record":
        buf = bytearray(src.raw)
        chunk = next(r for r in src.recs if r.opcode == mcapraw.CHUNK)
        for name, at, width in mcapraw.length_fields(buf, chunk):
            if name == "chunk.records-length":
                buf[at : at + width] = (2 * 2**30).to_bytes(width, "little")
        Path(dst).write_bytes(bytes(buf))
    elif kind == "nested-message":

        def nest(i: int, topic: str, m: Message) -> list[tuple[int, bytes]]:
            if topic.startswith("/port/") and i % 3 == 0:
                doc = json.loads(m.data)
                text = _dumps({**doc, "value": 0}).replace('"value":0', '"value":' + NESTED)
                return [(m.log_time, text.encode())]
            return [(m.log_time, m.data)]

        rebuild(src, dst, message=nest)
    return kind


def mutate(rng: random.Random, cls: str, src: Source, dst: str) -> Mutant:
    """Apply one mutation of class ``cls`` to ``src``, writing ``dst``."""
    if cls == "bitflip":
        detail = m_bitflip(rng, src, dst, crc=False)
    elif cls == "bitflip+crc":
        detail = m_bitflip(rng, src, dst, crc=True)
    elif cls == "truncate":
        detail = m_truncate(rng, src, dst)
    elif cls == "zero-range":
        detail = m_zero(rng, src, dst, crc=False)
    elif cls == "zero-range+crc":
        detail = m_zero(rng, src, dst, crc=True)
    elif cls == "chunk-order":
        detail = m_chunk_order(rng, src, dst)
    elif cls == "magic":
        detail = m_magic(rng, src, dst)
    elif cls == "length-field":
        detail = m_length(rng, src, dst)
    elif cls == "schema":
        detail = m_schema(rng, src, dst)
    elif cls == "manifest":
        detail = m_metadata(rng, src, dst, "replaykit.manifest")
    elif cls == "summary":
        detail = m_metadata(rng, src, dst, "replaykit.summary")
    elif cls == "message":
        detail = m_message(rng, src, dst)
    elif cls == "channel":
        detail = m_channel(rng, src, dst)
    elif cls == "foreign":
        detail = m_foreign(rng, src, dst)
    elif cls == "random-bytes":
        detail = m_random(rng, src, dst)
    elif cls.startswith("special:"):
        detail = m_special(cls.split(":", 1)[1], src, dst)
        cls = "special"
    elif cls.startswith("foreign:"):
        detail = m_foreign(rng, src, dst, cls.split(":", 1)[1])
        cls = "foreign"
    else:
        raise ValueError(f"unknown mutation class {cls}")
    return Mutant(dst, cls, detail)


def plan(n: int, rng: random.Random, only: tuple[str, ...] = ()) -> list[str]:
    """``n`` mutation classes: every special and foreign case once, then weighted draws
    (of the classes in ``only``, if given)."""
    fixed = [] if only else [f"special:{k}" for k in SPECIALS] + [f"foreign:{k}" for k in FOREIGN]
    table = {k: v for k, v in WEIGHTS.items() if not only or k in only}
    names, weights = zip(*table.items(), strict=True)
    rest = rng.choices(names, weights=weights, k=max(0, n - len(fixed)))
    return (fixed + rest)[:n]
