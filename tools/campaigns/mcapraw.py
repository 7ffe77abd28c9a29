"""MCAP framing at the byte level, independent of any MCAP library.

A record is an opcode byte, a little-endian uint64 content length, then the content. A
Chunk's content holds more records, framed the same way. :func:`scan` finds every record
(top-level and inside chunks) so a mutation can aim at one record type, and
:func:`fix_crcs` recomputes chunk and data-section CRCs afterwards so a corruption can get
past the CRC check and reach the parsers behind it.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

MAGIC = b"\x89MCAP0\r\n"

OPCODES: dict[int, str] = {
    0x01: "Header",
    0x02: "Footer",
    0x03: "Schema",
    0x04: "Channel",
    0x05: "Message",
    0x06: "Chunk",
    0x07: "MessageIndex",
    0x08: "ChunkIndex",
    0x09: "Attachment",
    0x0A: "AttachmentIndex",
    0x0B: "Statistics",
    0x0C: "Metadata",
    0x0D: "MetadataIndex",
    0x0E: "SummaryOffset",
    0x0F: "DataEnd",
}
CHUNK, DATA_END, FOOTER = 0x06, 0x0F, 0x02

#: Offsets inside a Chunk's content: start, end, uncompressed size (uint64 each), crc (uint32).
_CHUNK_CRC = 24
_CHUNK_COMPRESSION = 28


@dataclass(frozen=True)
class Rec:
    """One framed record: where it is and what it is."""

    offset: int  # of the opcode byte, in the file
    opcode: int
    length: int  # of the content
    chunk: int | None = None  # offset of the enclosing Chunk record, None at top level

    @property
    def content(self) -> int:
        """Offset of the first content byte."""
        return self.offset + 9

    @property
    def end(self) -> int:
        """Offset just past the record."""
        return self.offset + 9 + self.length

    @property
    def name(self) -> str:
        """Record type, with ``chunk:`` for records inside a chunk."""
        base = OPCODES.get(self.opcode, f"op{self.opcode:#04x}")
        return f"chunk:{base}" if self.chunk is not None else base


def _u32(raw: bytes | bytearray, at: int) -> int:
    return int(struct.unpack_from("<I", raw, at)[0])


def _u64(raw: bytes | bytearray, at: int) -> int:
    return int(struct.unpack_from("<Q", raw, at)[0])


def chunk_records_span(raw: bytes | bytearray, chunk: Rec) -> tuple[int, int] | None:
    """(offset of the records length field, offset of the first inner record), or None."""
    c = chunk.content
    if c + _CHUNK_COMPRESSION + 4 > chunk.end:
        return None
    comp_len = _u32(raw, c + _CHUNK_COMPRESSION)
    length_at = c + _CHUNK_COMPRESSION + 4 + comp_len
    if length_at + 8 > chunk.end:
        return None
    return length_at, length_at + 8


def scan(raw: bytes | bytearray) -> list[Rec]:
    """Every well-framed record of ``raw``, top level and inside chunks, in file order."""
    out: list[Rec] = []
    pos = len(MAGIC)
    while pos + 9 <= len(raw):
        op = raw[pos]
        length = _u64(raw, pos + 1)
        if pos + 9 + length > len(raw):
            break
        rec = Rec(pos, op, length)
        out.append(rec)
        if op == CHUNK:
            out.extend(_inner(raw, rec))
        if op == FOOTER:
            break
        pos = rec.end
    return out


def _inner(raw: bytes | bytearray, chunk: Rec) -> list[Rec]:
    span = chunk_records_span(raw, chunk)
    if span is None:
        return []
    length_at, pos = span
    end = min(chunk.end, pos + _u64(raw, length_at))
    out: list[Rec] = []
    while pos + 9 <= end:
        length = _u64(raw, pos + 1)
        if pos + 9 + length > end:
            break
        out.append(Rec(pos, raw[pos], length, chunk.offset))
        pos += 9 + length
    return out


def fix_crcs(buf: bytearray) -> None:
    """Recompute every chunk's CRC and the data-section CRC of ``buf`` in place."""
    for rec in scan(buf):
        if rec.opcode == CHUNK and rec.chunk is None:
            span = chunk_records_span(buf, rec)
            if span is None:
                continue
            length_at, start = span
            end = min(rec.end, start + _u64(buf, length_at))
            struct.pack_into("<I", buf, rec.content + _CHUNK_CRC, zlib.crc32(buf[start:end]))
        elif rec.opcode == DATA_END and rec.chunk is None and rec.length >= 4:
            struct.pack_into("<I", buf, rec.content, zlib.crc32(buf[: rec.offset]))


def length_fields(raw: bytes | bytearray, rec: Rec) -> list[tuple[str, int, int]]:
    """The length fields of ``rec`` as (name, offset, width in bytes).

    The framing length always; for the record types whose content starts with
    length-prefixed fields, those too (the places a "2 GiB" claim hides).
    """
    fields = [("record-length", rec.offset + 1, 8)]
    c = rec.content
    try:
        if rec.opcode == CHUNK:
            fields.append(("chunk.compression-length", c + _CHUNK_COMPRESSION, 4))
            span = chunk_records_span(raw, rec)
            if span is not None:
                fields.append(("chunk.records-length", span[0], 8))
            fields.append(("chunk.uncompressed-size", c + 16, 8))
        elif rec.opcode == 0x03:  # Schema: id u16, name, encoding, data (u32 length)
            fields.append(("schema.name-length", c + 2, 4))
            name_len = _u32(raw, c + 2)
            enc_at = c + 6 + name_len
            fields.append(("schema.encoding-length", enc_at, 4))
            data_at = enc_at + 4 + _u32(raw, enc_at)
            fields.append(("schema.data-length", data_at, 4))
        elif rec.opcode == 0x04:  # Channel: id u16, schema u16, topic, encoding, metadata map
            fields.append(("channel.topic-length", c + 4, 4))
            enc_at = c + 8 + _u32(raw, c + 4)
            fields.append(("channel.encoding-length", enc_at, 4))
            fields.append(("channel.metadata-length", enc_at + 4 + _u32(raw, enc_at), 4))
        elif rec.opcode == 0x0C:  # Metadata: name, map (u32 byte length), key, value...
            fields.append(("metadata.name-length", c, 4))
            map_at = c + 4 + _u32(raw, c)
            fields.append(("metadata.map-length", map_at, 4))
            fields.append(("metadata.key-length", map_at + 4, 4))
            key_at = map_at + 4
            fields.append(("metadata.value-length", key_at + 4 + _u32(raw, key_at), 4))
        elif rec.opcode == 0x01:  # Header: profile, library
            fields.append(("header.profile-length", c, 4))
        elif rec.opcode == 0x07:  # MessageIndex: channel u16, records (u32 byte length)
            fields.append(("message-index.records-length", c + 2, 4))
    except struct.error:
        pass
    return [(n, at, w) for n, at, w in fields if at + w <= len(raw)]


def set_chunk_compression(raw: bytes, name: str) -> bytes:
    """``raw`` with every top-level chunk claiming compression ``name`` (data unchanged)."""
    out = bytearray(raw[: len(MAGIC)])
    pos = len(MAGIC)
    for rec in scan(raw):
        if rec.chunk is not None:
            continue
        out += raw[pos : rec.offset]
        if rec.opcode == CHUNK:
            c = rec.content
            comp_len = _u32(raw, c + _CHUNK_COMPRESSION)
            content = (
                raw[c : c + _CHUNK_COMPRESSION]
                + struct.pack("<I", len(name))
                + name.encode()
                + raw[c + _CHUNK_COMPRESSION + 4 + comp_len : rec.end]
            )
            out += bytes([CHUNK]) + struct.pack("<Q", len(content)) + content
        else:
            out += raw[rec.offset : rec.end]
        pos = rec.end
    out += raw[pos:]
    return bytes(out)
