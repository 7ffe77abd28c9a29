"""The reader refuses what the format does not have, each with its own one line (exit 2)."""

from __future__ import annotations

import dataclasses
import json
import os
import struct
import zlib
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.records import Header, Metadata

from replaykit.trace.reader import TraceError, read_trace
from replaykit.trace.recording import RunResult
from tools.campaigns import retrace

MAGIC = b"\x89MCAP0\r\n"


def _raw_edit(src: str, dst: Path, edit: Callable[[bytes], bytes]) -> str:
    dst.write_bytes(edit(Path(src).read_bytes()))
    return str(dst)


def _records(raw: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, end) of each top-level record."""
    out, pos = [], len(MAGIC)
    while pos + 9 <= len(raw):
        end = pos + 9 + int.from_bytes(raw[pos + 1 : pos + 9], "little")
        out.append((pos, raw[pos], end))
        pos = end
    return out


def _insert_after_header(raw: bytes, record: bytes) -> bytes:
    _, _, end = _records(raw)[0]
    return raw[:end] + record + raw[end:]


def _record(op: int, content: bytes) -> bytes:
    return bytes([op]) + struct.pack("<Q", len(content)) + content


def _string(s: str) -> bytes:
    return struct.pack("<I", len(s)) + s.encode()


def _refused(path: str, problem: str) -> None:
    with pytest.raises(TraceError) as e:
        read_trace(path)
    assert str(e.value) == f"{path}: {problem}"
    assert e.value.path == path and e.value.problem == problem and e.value.exit_code == 2


def test_framing_refusals(oracle_trace: RunResult, tmp_path: Path) -> None:
    src = oracle_trace.path
    raw = Path(src).read_bytes()
    header = _records(raw)[0]
    cases = {
        "a second MCAP header": _insert_after_header(raw, raw[header[0] : header[2]]),
        "an attachment outside its place (right after the manifest)": _insert_after_header(
            raw, _record(0x09, b"\0" * 40)
        ),
        "a record of unknown type 0x42 at byte " + str(header[2]): _insert_after_header(
            raw, _record(0x42, b"")
        ),
        "metadata 'x': not part of the replaykit format": _insert_after_header(
            raw, _record(0x0C, _string("x") + struct.pack("<I", 0))
        ),
        "the file does not end with the MCAP magic after its footer (if the recording was "
        "cut short, try `replay recover`)": raw + b"extra",
        "trace is cut short (no footer) (if the recording was cut short, try `replay "
        "recover`)": raw[: _records(raw)[-1][0]],
        "the file does not start with an MCAP header": MAGIC + raw[header[2] :],
        "the manifest is not the first record after the header": _insert_after_header(
            raw, _record(0x0D, b"")
        ),
    }
    for problem, data in cases.items():
        path = tmp_path / "x.mcap"
        path.write_bytes(data)
        _refused(str(path), problem)


def test_chunk_refusals(oracle_trace: RunResult, tmp_path: Path) -> None:
    raw = bytearray(Path(oracle_trace.path).read_bytes())
    chunk = next((o, e) for o, op, e in _records(bytes(raw)) if op == 0x06)
    c = chunk[0] + 9  # content: start, end, uncompressed size, crc, compression...
    bad_crc = bytearray(raw)
    struct.pack_into("<I", bad_crc, c + 24, (zlib.crc32(b"x")))
    bad_size = bytearray(raw)
    struct.pack_into("<Q", bad_size, c + 16, 1)
    for data, problem in (
        (bad_crc, "a chunk fails its CRC check (corrupt data)"),
        (bad_size, "a chunk's size field disagrees with its data (corrupt data)"),
    ):
        path = tmp_path / "c.mcap"
        path.write_bytes(bytes(data))
        _refused(str(path), problem + " (if the recording was cut short, try `replay recover`)")


def test_order_and_metadata_refusals(oracle_trace: RunResult, tmp_path: Path) -> None:
    def second(name: str) -> Callable[[retrace.Layout], None]:
        def edit(layout: retrace.Layout) -> None:
            item = next(i for i in layout.items if i.metadata and i.metadata.name == name)
            layout.items.append(dataclasses.replace(item))

        return edit

    def summary_first(layout: retrace.Layout) -> None:
        item = next(i for i in layout.items if i.metadata and i.metadata.name.endswith("summary"))
        layout.items.remove(item)
        layout.items.insert(1, item)

    def manifest_late(layout: retrace.Layout) -> None:
        item = layout.items.pop(0)
        layout.items.insert(2, item)

    def field(name: str, value: object) -> Callable[[retrace.Layout], None]:
        def edit(layout: retrace.Layout) -> None:
            item = layout.items[0]
            assert item.metadata is not None
            m = json.loads(item.metadata.metadata["manifest"])
            m[name] = value
            item.metadata = Metadata(name=item.metadata.name, metadata={"manifest": json.dumps(m)})

        return edit

    def profile(layout: retrace.Layout) -> None:
        layout.header = Header(profile="ros2", library="x")

    for edit, problem in (
        (second("replaykit.manifest"), "a second manifest"),
        (second("replaykit.summary"), "a second summary"),
        (summary_first, "records after the summary"),
        (manifest_late, "a message before the manifest"),
        (field("clock", 3), "manifest.clock: Input should be 'real' or 'simulated'"),
        (field("keepalive", 1), "manifest.keepalive: Input should be a valid boolean"),
        (profile, "MCAP profile 'ros2': not a replaykit trace"),
    ):
        layout = retrace.load(oracle_trace.path)
        edit(layout)
        path = str(tmp_path / "m.mcap")
        retrace.write(layout, path)
        _refused(path, problem)


def test_files_that_are_no_trace(tmp_path: Path) -> None:
    one = tmp_path / "one.mcap"
    one.write_bytes(b"\x89")
    _refused(str(one), "not an MCAP file (wrong magic bytes)")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    _refused(str(empty), "empty file")
    _refused(str(tmp_path), "is a directory, not a trace")
    _refused(str(tmp_path / "none.mcap"), "no such file")
    _refused("a\0b", "not a usable path")
    os.mkfifo(tmp_path / "fifo")
    _refused(str(tmp_path / "fifo"), "not a regular file (a trace is an MCAP file)")
    only = tmp_path / "magic.mcap"
    only.write_bytes(MAGIC)
    _refused(
        str(only),
        "trace is cut short (no footer) (if the recording was cut short, try `replay recover`)",
    )


def test_what_a_trace_holds(oracle_trace: RunResult) -> None:
    t = read_trace(oracle_trace.path)
    assert t.manifest.program.id == "replaykit.examples.oracle"
    assert len(t.digests) == 31 and t.end_tag == (2_900_000_000, 1)
    assert len(t.deadlines) == oracle_trace.summary.deadline_misses
    assert t.modes == [] and t.logs == [] and t.signatures == []
    assert len(t.entries) == oracle_trace.summary.entries
    assert len(t.ports) == oracle_trace.summary.outputs
    assert sum(t.counts.values()) == len(t.messages)
    assert t.raw[:8] == MAGIC and t.truncated is None
    assert [m.topic for m in t.messages if m.topic == "/digest"] == ["/digest"] * 31
