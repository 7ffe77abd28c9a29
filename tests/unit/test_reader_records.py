"""The reader's own framing, record by record: each hostile record gets its one line.

Traces here are built from raw records (the oracle trace's header and manifest, then the
records under test, then a footer), so every field of every record can be wrong on its own.
The exact problem each one gets is asserted, through :func:`read_trace` and, for a few,
through the command line (exit 2, one line on stderr).
"""

from __future__ import annotations

import gc
import json
import struct
import zlib
from pathlib import Path
from typing import Any

import pytest

from replaykit.cli.main import main
from replaykit.journal.entries import MAX_RECORD_BYTES
from replaykit.trace import reader
from replaykit.trace.reader import MAX_CHUNK_BYTES, TraceError, read_trace
from replaykit.trace.recording import RunResult

MAGIC = b"\x89MCAP0\r\n"
HINT = " (if the recording was cut short, try `replay recover`)"


def rec(op: int, content: bytes) -> bytes:
    return bytes([op]) + struct.pack("<Q", len(content)) + content


def s(text: str | bytes) -> bytes:
    raw = text.encode() if isinstance(text, str) else text
    return struct.pack("<I", len(raw)) + raw


def strings(pairs: dict[str, str]) -> bytes:
    body = b"".join(s(k) + s(v) for k, v in pairs.items())
    return struct.pack("<I", len(body)) + body


def header(profile: str = "replaykit", library: str = "replaykit") -> bytes:
    return rec(0x01, s(profile) + s(library))


def schema(sid: int = 1, name: str = "n", text: bytes = b"{}") -> bytes:
    return rec(0x03, struct.pack("<H", sid) + s(name) + s("jsonschema") + s(text))


def channel(cid: int, topic: str, sid: int = 1, encoding: str = "json") -> bytes:
    return rec(0x04, struct.pack("<HH", cid, sid) + s(topic) + s(encoding) + strings({}))


def message(cid: int, data: bytes, log_time: int = 0, sequence: int = 0) -> bytes:
    return rec(0x05, struct.pack("<HIQQ", cid, sequence, log_time, log_time) + data)


def chunk(
    records: bytes, *, size: int | None = None, crc: int | None = None, compression: str = ""
) -> bytes:
    size = len(records) if size is None else size
    crc = zlib.crc32(records) if crc is None else crc
    return rec(0x06, struct.pack("<QQQI", 0, 0, size, crc) + s(compression) + s_u64(records))


def s_u64(data: bytes) -> bytes:
    return struct.pack("<Q", len(data)) + data


def metadata(name: str, pairs: dict[str, str]) -> bytes:
    return rec(0x0C, s(name) + strings(pairs))


def attachment(name: str = "a.lf", media: str = "text/plain", data: bytes = b"x") -> bytes:
    body = struct.pack("<QQ", 0, 0) + s(name) + s(media) + s_u64(data)
    return rec(0x09, body + struct.pack("<I", zlib.crc32(body)))


FOOTER = rec(0x02, bytes(20)) + MAGIC


@pytest.fixture
def head(oracle_trace: RunResult) -> bytes:
    """The oracle trace's first two records: its header and its manifest."""
    raw = Path(oracle_trace.path).read_bytes()
    pos = len(MAGIC)
    for _ in range(2):
        pos += 9 + struct.unpack_from("<Q", raw, pos + 1)[0]
    return raw[:pos]


@pytest.fixture
def manifest(oracle_trace: RunResult) -> dict[str, object]:
    raw = Path(oracle_trace.path).read_bytes()
    (length,) = struct.unpack_from("<Q", raw, len(MAGIC) + 1)
    pos = len(MAGIC) + 9 + length
    name_len = struct.unpack_from("<I", raw, pos + 9)[0]
    body = raw[pos + 9 + 4 + name_len + 4 :]
    (klen,) = struct.unpack_from("<I", body, 0)
    (vlen,) = struct.unpack_from("<I", body, 4 + klen)
    out: dict[str, object] = json.loads(body[8 + klen : 8 + klen + vlen])
    return out


def write(tmp_path: Path, data: bytes) -> str:
    path = tmp_path / "t.mcap"
    path.write_bytes(data)
    return str(path)


def refused(path: str, problem: str, *, tolerate: bool = False, version: int = 3) -> None:
    with pytest.raises(TraceError) as e:
        read_trace(path, tolerate_truncation=tolerate, version=version)
    assert e.value.problem == problem
    assert str(e.value) == f"{path}: {problem}"


CLOCK = {
    "time": 5,
    "microstep": 0,
    "reaction": "r",
    "index": 0,
    "kind": "clock",
    "reason": "read",
    "value": 7,
    "lag_ns": 2,
}
PORT = {"time": 5, "microstep": 0, "seq": 0, "reaction": "r", "port": "p", "value": 1}


def j(value: object) -> bytes:
    return json.dumps(value).encode()


def test_a_trace_of_raw_records_reads(head: bytes, tmp_path: Path) -> None:
    clock = j(CLOCK)
    port = j(PORT)
    inner = (
        schema(1, "s", b'{"a":1}')
        + channel(1, "/journal/clock")
        + channel(2, "/port/x.y", sid=1)
        + channel(3, "/port/x.z", sid=9)
        + message(1, clock, 5, 3)
        + message(2, port, 5, 4)
    )
    top = message(1, clock, 6, 7)
    path = write(tmp_path, head + chunk(inner) + top + FOOTER)
    t = read_trace(path)
    assert [tuple(m) for m in t.messages] == [
        ("/journal/clock", 5, 5, 3, clock),
        ("/port/x.y", 5, 5, 4, port),
        ("/journal/clock", 6, 6, 7, clock),
    ]
    assert dict(t.counts) == {"/journal/clock": 2, "/port/x.y": 1}
    assert [e.model_dump() for e in t.entries] == [CLOCK, CLOCK]
    assert [(p.record.model_dump(), p.data) for p in t.ports] == [(PORT, port)]
    assert t.port_schemas == {"/port/x.y": ("s", b'{"a":1}')}  # schema 9 is not declared
    assert t.digests == t.deadlines == t.modes == t.logs == t.signatures == []
    assert t.attachments == [] and t.summary is None and t.truncated is None


def test_each_fixed_topic_has_its_list(head: bytes, tmp_path: Path) -> None:
    records = {
        "/digest": {"time": 1, "microstep": 0, "digest": "d", "records": 2},
        "/events/deadline": {
            "time": 1,
            "microstep": 0,
            "reaction": "r",
            "deadline_ns": 3,
            "lag_ns": 4,
            "where": "start",
        },
        "/events/mode": {
            "time": 1,
            "microstep": 0,
            "reactor": "a",
            "previous": "",
            "mode": "m",
            "history": False,
        },
        "/foxglove/log": {
            "timestamp": {"sec": 1, "nsec": 2},
            "level": 1,
            "message": "m",
            "name": "n",
            "file": "f",
            "line": 3,
        },
        "/signature": {
            "time": 1,
            "microstep": 0,
            "digest": "d",
            "manifest_digest": "m",
            "algorithm": "ed25519",
            "public_key": "k",
            "signature": "s",
        },
        "/journal/call": {
            "time": 1,
            "microstep": 0,
            "reaction": "r",
            "index": 0,
            "kind": "call",
            "name": "llm",
            "request_digest": "x",
            "request": {"a": [1]},
            "reply": 2**70 * 0 + 5,
            "duration_ns": 3,
            "source": "live",
        },
        "/journal/random": {
            "time": 1,
            "microstep": 0,
            "reaction": "r",
            "index": 0,
            "kind": "random",
            "name": "n",
            "value": 0.5,
        },
        "/journal/physical": {"time": 1, "microstep": 0, "kind": "physical", "action": "a"},
    }
    inner = schema()
    for cid, (topic, body) in enumerate(records.items(), 1):
        inner += channel(cid, topic) + message(cid, j(body))
    t = read_trace(write(tmp_path, head + chunk(inner) + FOOTER))
    got: dict[str, list[Any]] = {
        "/digest": t.digests,
        "/events/deadline": t.deadlines,
        "/events/mode": t.modes,
        "/foxglove/log": t.logs,
        "/signature": t.signatures,
    }
    for topic, models in got.items():
        assert [m.model_dump() for m in models] == [records[topic]], topic
    assert [e.kind for e in t.entries] == ["call", "random", "physical"]
    assert t.entries[0].model_dump() == records["/journal/call"]
    assert t.entries[2].model_dump()["value"] is None  # a physical action's may be left out


@pytest.mark.parametrize(
    ("body", "problem"),
    [
        ({**CLOCK, "value": 2**63}, "value: outside the 64-bit range"),
        ({**CLOCK, "value": 2**63 - 1}, None),
        ({**CLOCK, "value": -(2**63)}, None),
        ({**CLOCK, "value": -(2**63) - 1}, "value: outside the 64-bit range"),
        ({**CLOCK, "lag_ns": 2**64, "value": 2**64}, "value: outside the 64-bit range"),
        ({**CLOCK, "time": 2**63}, "time: outside the 64-bit range"),
        ({**CLOCK, "time": -1}, "time: Input should be greater than or equal to 0"),
        ({**CLOCK, "value": "7"}, "value: Input should be a valid integer"),
        ({**CLOCK, "value": 7.0}, "value: Input should be a valid integer"),
        ({**CLOCK, "extra": 1}, "extra: Extra inputs are not permitted"),
        ("[]", "message: Input should be an object"),
    ],
)
def test_clock_entry_fields(head: bytes, tmp_path: Path, body: object, problem: str | None) -> None:
    data = body.encode() if isinstance(body, str) else j(body)
    path = write(
        tmp_path, head + chunk(schema() + channel(1, "/journal/clock") + message(1, data)) + FOOTER
    )
    if problem is None:
        assert isinstance(body, dict)
        assert read_trace(path).entries[0].model_dump()["value"] == body["value"]
    else:
        refused(path, f"message on /journal/clock violates its schema: {problem}")


@pytest.mark.parametrize(
    ("topic", "body", "problem"),
    [
        ("/port/a", {**PORT, "value": 2**63}, "value: outside the 64-bit range"),
        ("/port/a", {**PORT, "value": -(2**63) - 1}, "value: outside the 64-bit range"),
        ("/port/a", {**PORT, "value": [2**64]}, None),  # only a top-level integer is bounded
        ("/port/a", {**PORT, "value": None}, None),
        ("/port/a", {k: v for k, v in PORT.items() if k != "value"}, "value: Field required"),
        ("/port/a", {**PORT, "seq": 2**63}, "seq: outside the 64-bit range"),
        (
            "/journal/call",
            {
                "time": 1,
                "microstep": 0,
                "reaction": "r",
                "index": 0,
                "kind": "call",
                "name": "n",
                "request_digest": "x",
                "request": 1,
                "reply": 2**63,
                "duration_ns": 0,
            },
            "reply: outside the 64-bit range",
        ),
        (
            "/foxglove/log",
            {
                "timestamp": {"sec": 9223372036, "nsec": 854775808},
                "level": 1,
                "message": "m",
                "name": "n",
                "file": "f",
                "line": 3,
            },
            "timestamp: outside the 64-bit range",
        ),
        (
            "/foxglove/log",
            {
                "timestamp": {"sec": 9223372036, "nsec": 854775807},
                "level": 1,
                "message": "m",
                "name": "n",
                "file": "f",
                "line": 2**63,
            },
            "line: outside the 64-bit range",
        ),
        (
            "/foxglove/log",
            {
                "timestamp": {"sec": 9223372036, "nsec": 854775807},
                "level": 1,
                "message": "m",
                "name": "n",
                "file": "f",
                "line": 3,
            },
            None,
        ),
    ],
)
def test_other_fields(
    head: bytes, tmp_path: Path, topic: str, body: dict[str, object], problem: str | None
) -> None:
    path = write(
        tmp_path, head + chunk(schema() + channel(1, topic) + message(1, j(body))) + FOOTER
    )
    if problem is None:
        t = read_trace(path)
        assert [m.data for m in t.messages] == [j(body)]
    else:
        refused(path, f"message on {topic} violates its schema: {problem}")


def test_message_refusals(head: bytes, tmp_path: Path) -> None:
    ok = j(CLOCK)
    decl = schema() + channel(1, "/journal/clock")
    big = b" " * (MAX_RECORD_BYTES - len(ok) + 1) + ok
    cases = {
        "message on undeclared channel id 2": chunk(decl + message(2, ok)),
        f"message on /journal/clock exceeds {MAX_RECORD_BYTES} bytes": chunk(
            decl + message(1, big)
        ),
        "message on /journal/clock violates its schema: message: Invalid JSON: EOF while "
        "parsing a value at line 1 column 0": chunk(decl + message(1, b"")),
        "unknown channel '/other': not a replaykit trace": chunk(schema() + channel(1, "/other")),
        "channel '/journal/clock' is not JSON-encoded": chunk(
            schema() + channel(1, "/journal/clock", encoding="cbor")
        ),
        "a header record inside a chunk": chunk(header()),
        "a chunk record inside a chunk": chunk(rec(0x06, b"")),
        "a metadata record inside a chunk": chunk(rec(0x0C, b"")),
        "a unknown type 0x42 record inside a chunk": chunk(rec(0x42, b"")),
        "message on /journal/clock violates its schema: value: outside the 64-bit range": decl
        + message(1, j({**CLOCK, "value": 2**63})),
    }
    for problem, records in cases.items():
        refused(write(tmp_path, head + records + FOOTER), problem)
    # The largest message there may be is read.
    exact = b" " * (MAX_RECORD_BYTES - len(ok)) + ok
    path = write(tmp_path, head + chunk(decl + message(1, exact)) + FOOTER)
    assert read_trace(path).messages[0].data == exact


def test_messages_out_of_their_place(
    head: bytes, tmp_path: Path, manifest: dict[str, object]
) -> None:
    decl = chunk(schema() + channel(1, "/journal/clock"))
    msg = chunk(message(1, j(CLOCK)))
    summary = metadata(
        "replaykit.summary",
        {
            "summary": json.dumps(
                {
                    "complete": True,
                    "end_time": 0,
                    "end_microstep": 0,
                    "tags": 0,
                    "final_digest": "",
                    "outputs": 0,
                    "entries": 0,
                    "deadline_misses": 0,
                }
            )
        },
    )
    only_header = header()
    cases = {
        "records after the summary": head + decl + summary + msg,
        "a chunk after the data section": head + rec(0x0F, b"") + decl,
        "records after the summary ": head + decl + summary + message(1, j(CLOCK)),
        "metadata after the data section": head + rec(0x0F, b"") + summary,
    }
    for problem, data in cases.items():
        refused(write(tmp_path, data + FOOTER), problem.strip())
    # A message before the manifest, in a chunk and outside one.
    m = metadata("replaykit.manifest", {"manifest": json.dumps(manifest)})
    for early in (chunk(schema() + channel(1, "/journal/clock") + message(1, j(CLOCK))),):
        refused(
            write(tmp_path, MAGIC + only_header + early + m + FOOTER),
            "a message before the manifest",
        )
    # Schemas and channels after the data end are the summary's copies: passed over.
    after = head + decl + msg + rec(0x0F, b"") + schema() + channel(1, "/other")
    assert len(read_trace(write(tmp_path, after + FOOTER)).messages) == 1


def test_fields_of_top_level_records(head: bytes, tmp_path: Path) -> None:
    cases = {
        # A field starting where the record ends, or one claiming more than is left.
        "a header record is shorter than its fields (corrupt data)": MAGIC + rec(0x01, s("x")),
        "a length field inside a record claims more than the record holds": MAGIC
        + rec(0x01, s("replaykit") + struct.pack("<I", 5) + b"ab"),
        "a header record is not UTF-8 text (corrupt data)": MAGIC + rec(0x01, s(b"\xff") + s("")),
        "a header record's fields do not fill its length (corrupt data)": MAGIC
        + rec(0x01, s("replaykit") + s("l") + b"z"),
        "a chunk record is shorter than its fields (corrupt data)": head
        + rec(0x06, struct.pack("<QQ", 0, 0)),
        "a length field inside a record claims more than the record holds ": head
        + rec(0x06, struct.pack("<QQQI", 0, 0, 0, 0) + s("") + struct.pack("<Q", 9) + b"abc"),
        "a chunk record's fields do not fill its length (corrupt data)": head
        + rec(0x06, struct.pack("<QQQI", 0, 0, 0, 0) + s("") + s_u64(b"") + b"z"),
        "a schema record's fields do not fill its length (corrupt data)": head
        + chunk(rec(0x03, struct.pack("<H", 1) + s("n") + s("e") + s("") + b"z")),
        "a channel record is shorter than its fields (corrupt data)": head
        + chunk(rec(0x04, struct.pack("<HH", 1, 1) + s("/journal/clock") + s("json"))),
        "a metadata record's fields do not fill its length (corrupt data)": head
        + rec(0x0C, s("replaykit.summary") + strings({}) + b"z"),
        "an attachment record is shorter than its fields (corrupt data)": head
        + rec(0x09, struct.pack("<QQ", 0, 0) + s("a") + s("b") + s_u64(b"x")),
    }
    for problem, data in cases.items():
        refused(write(tmp_path, data + FOOTER), problem.strip() + HINT)


def test_chunk_and_record_framing(head: bytes, tmp_path: Path) -> None:
    decl = schema() + channel(1, "/journal/clock")
    cases = {
        "a record in a chunk is cut short (corrupt data)": chunk(decl + b"\x05\x00"),
        "a record in a chunk claims more bytes than the chunk has": chunk(
            decl + b"\x05" + struct.pack("<Q", 100)
        ),
        "a message record of 21 bytes (corrupt data)": chunk(decl + rec(0x05, bytes(21))),
        "a chunk's size field disagrees with its data (corrupt data)": chunk(decl, size=1),
        "a chunk fails its CRC check (corrupt data)": chunk(decl, crc=1),
        f"a record claims an impossible length: {MAX_CHUNK_BYTES + 1} bytes, over the "
        f"{MAX_CHUNK_BYTES} byte limit (corrupt data)": b"\x06"
        + struct.pack("<Q", MAX_CHUNK_BYTES + 1),
        "trace is cut short (truncated record)": b"\x06" + struct.pack("<Q", 100),
        "trace is cut short (truncated record) ": b"\x06\x00",
    }
    for problem, data in cases.items():
        tail = b"" if problem.startswith("trace is cut") else FOOTER
        refused(write(tmp_path, head + data + tail), problem.strip() + HINT)
    # A chunk without a CRC (0) is not checked; a compressed one is refused.
    assert read_trace(write(tmp_path, head + chunk(decl, crc=0) + FOOTER)).messages == []
    refused(
        write(tmp_path, head + chunk(decl, compression="lz4") + FOOTER),
        "a 'lz4'-compressed chunk: the replaykit format stores chunks uncompressed",
    )
    # The largest record there may be is framed (then refused for what it is).
    refused(
        write(tmp_path, head + rec(0x42, bytes(MAX_CHUNK_BYTES)) + FOOTER),
        f"a record of unknown type 0x42 at byte {len(head)}",
    )


def test_tolerated_damage_keeps_what_came_before(head: bytes, tmp_path: Path) -> None:
    decl = schema() + channel(1, "/journal/clock")
    good = chunk(decl + message(1, j(CLOCK), 5))
    cut = chunk(message(1, j(CLOCK), 6) + b"\x05\x00")
    path = write(tmp_path, head + good + cut)
    t = read_trace(path, tolerate_truncation=True)
    assert t.truncated == "a record in a chunk is cut short (corrupt data)"
    assert [m.log_time for m in t.messages] == [5, 6]
    assert t.counts["/journal/clock"] == 2
    # A refusal is never tolerated.
    path = write(tmp_path, head + good + chunk(message(2, j(CLOCK))))
    refused(path, "message on undeclared channel id 2", tolerate=True)


def test_attachments(head: bytes, tmp_path: Path) -> None:
    a = attachment("prog.lf", "text/x-lf", b"main reactor {}")
    t = read_trace(write(tmp_path, head + a + a + FOOTER))
    assert [tuple(x) for x in t.attachments] == [("prog.lf", "text/x-lf", b"main reactor {}")] * 2
    bad_crc = a[:-4] + struct.pack("<I", 1)
    no_crc = a[:-4] + struct.pack("<I", 0)
    assert len(read_trace(write(tmp_path, head + no_crc + FOOTER)).attachments) == 1
    cases = {
        "an attachment fails its CRC check (corrupt data)" + HINT: head + bad_crc,
        "an attachment name that is empty or over 1024 characters": head + attachment(""),
        "an attachment media type that is empty or over 1024 characters": head
        + attachment(media="m" * 1025),
        "more than 64 attachments (the limit a trace may have)": head + attachment() * 65,
        "attachments over 8388608 bytes in all (the limit a trace may have)": head
        + attachment(data=bytes(4 * 2**20))
        + attachment(data=bytes(4 * 2**20 + 1)),
        "an attachment outside its place (right after the manifest)": head + chunk(schema()) + a,
    }
    for problem, data in cases.items():
        refused(write(tmp_path, data + FOOTER), problem)
    # The bounds themselves are allowed.
    edge = attachment("n" * 1024, "m" * 1024, bytes(4 * 2**20)) + attachment(
        data=bytes(4 * 2**20 - 62)
    )
    t = read_trace(write(tmp_path, head + edge + attachment() * 62 + FOOTER))
    assert len(t.attachments) == 64 and sum(len(x.data) for x in t.attachments) == 8 * 2**20


def test_a_read_restores_the_collector(oracle_trace: RunResult, tmp_path: Path) -> None:
    assert gc.isenabled()
    read_trace(oracle_trace.path)
    assert gc.isenabled()
    with pytest.raises(TraceError):
        read_trace(write(tmp_path, MAGIC + header("ros2") + FOOTER))
    assert gc.isenabled()
    gc.disable()
    try:
        read_trace(oracle_trace.path)
        assert not gc.isenabled()  # a caller's choice stays
    finally:
        gc.enable()


def test_the_command_line_says_one_line(head: bytes, tmp_path: Path, capsys: object) -> None:
    path = write(tmp_path, head + chunk(schema() + channel(1, "/journal/clock") + message(1, b"{")))
    assert main(["info", path]) == 2
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    assert err.splitlines() == [
        f"replay: error: {path}: message on /journal/clock violates its schema: message: "
        "Invalid JSON: EOF while parsing an object at line 1 column 1"
    ]


def test_plan_reads_every_integer_field() -> None:
    from replaykit.journal.entries import CallEntry, FoxgloveLog, PortRecord

    fields = {n: i for i, n in enumerate(CallEntry.model_fields)}
    plan = reader._plan(CallEntry)
    assert plan.ints(fields) == (0, 1, 3, 9)  # time, microstep, index, duration_ns
    assert plan.anys == ("request", "reply")
    assert reader._plan(PortRecord).anys == ("value",)
    assert reader._plan(FoxgloveLog).ints({"level": 1, "line": 2}) == (1, 2)


def test_scan_reads_a_chunks_records_inside_their_lengths(head: bytes, tmp_path: Path) -> None:
    from replaykit.trace.mcapscan import scan

    inner = (
        schema(1, "s", b"{}")
        + channel(1, "/journal/clock")
        + rec(
            0x04, struct.pack("<HH", 2, 1) + s("/port/a") + s("json") + strings({"k": "v"}) + b"+"
        )
        + message(1, j(CLOCK), 5, 9)
    )
    sc = scan(write(tmp_path, head + chunk(inner) + FOOTER))
    assert (sc.schemas[1].name, sc.schemas[1].encoding, sc.schemas[1].data) == (
        "s",
        "jsonschema",
        b"{}",
    )
    assert [(c.topic, c.metadata, c.messages) for c in sc.channels.values()] == [
        ("/journal/clock", {}, 1),
        ("/port/a", {"k": "v"}, 0),  # a byte past the fields is skipped
    ]
    assert (sc.messages, sc.start_time, sc.end_time) == (1, 5, 5)
    for records, problem in (
        (
            rec(0x04, struct.pack("<HH", 1, 1) + s("/x")),
            "a channel record is shorter than its fields",
        ),
        (rec(0x05, bytes(21)), "a record claims an impossible length"),
        (b"\x05" + struct.pack("<Q", 9), "a record claims an impossible length"),
        (b"\x05\x00", "a record claims an impossible length"),
    ):
        sc = scan(write(tmp_path, head + chunk(records) + FOOTER))
        assert [i.message for i in sc.errors][:1] == [f"chunk 1: {problem} (corrupt data)"]


SUMMARY = {
    "complete": True,
    "end_time": 0,
    "end_microstep": 0,
    "tags": 0,
    "final_digest": "",
    "outputs": 0,
    "entries": 0,
    "deadline_misses": 0,
}


def manifest_record(value: object) -> bytes:
    return metadata("replaykit.manifest", {"manifest": json.dumps(value)})


@pytest.mark.parametrize(
    ("summary", "problem"),
    [
        ({**SUMMARY, "tags": 2**63 - 1, "end_time": 5}, None),
        ({**SUMMARY, "tags": 2**63}, "summary.tags: not a non-negative 64-bit integer"),
        ({**SUMMARY, "end_time": -1}, "summary.end_time: not a non-negative 64-bit integer"),
        ({**SUMMARY, "outputs": 2**64}, "summary.outputs: not a non-negative 64-bit integer"),
        ({**SUMMARY, "complete": 1}, "summary.complete: Input should be a valid boolean"),
        ({**SUMMARY, "stopped_by": 3}, "summary.stopped_by: Input should be a valid string"),
        ([], "summary.summary: Input should be an object"),
    ],
)
def test_summary_fields(head: bytes, tmp_path: Path, summary: object, problem: str | None) -> None:
    path = write(
        tmp_path, head + metadata("replaykit.summary", {"summary": json.dumps(summary)}) + FOOTER
    )
    if problem is None:
        t = read_trace(path)
        assert t.summary is not None and t.summary.tags == 2**63 - 1
        assert t.end_tag == (5, 0)
    else:
        refused(path, problem)


def test_metadata_refusals(head: bytes, tmp_path: Path, manifest: dict[str, object]) -> None:
    summary = metadata("replaykit.summary", {"summary": json.dumps(SUMMARY)})
    deep = "[" * 101 + "]" * 101
    cases = {
        "summary metadata has no 'summary' field": head + metadata("replaykit.summary", {}),
        "summary is not valid JSON": head + metadata("replaykit.summary", {"summary": "{"}),
        "summary nests deeper than 100 levels": head
        + metadata("replaykit.summary", {"summary": deep}),
        # deeper than json.loads itself goes
        "summary nests deeper than 100 levels ": head
        + metadata("replaykit.summary", {"summary": "[" * 200_000 + "]" * 200_000}),
        "summary holds a lone surrogate (\\ud800-\\udfff): not text": head
        + metadata("replaykit.summary", {"summary": '{"stopped_by": "\\ud800"}'}),
        "a summary before the manifest": MAGIC + header() + summary,
        "manifest metadata has no 'manifest' field": MAGIC
        + header()
        + metadata("replaykit.manifest", {}),
        "manifest is not a JSON object": MAGIC + header() + manifest_record([1]),
        "manifest.format_version: Input should be a valid integer": MAGIC
        + header()
        + manifest_record({**manifest, "format_version": True}),
        "manifest.program: Input should be an object": MAGIC
        + header()
        + manifest_record({**manifest, "program": 1}),
        "manifest.program.id: Input should be a valid string": MAGIC
        + header()
        + manifest_record({**manifest, "program": {"id": 1, "source_digest": ""}}),
        "trace format version 4 is newer than this replaykit reads (up to 3); upgrade "
        "replaykit": MAGIC + header() + manifest_record({**manifest, "format_version": 4}),
        "no replaykit manifest: not a replaykit trace, or cut before it": MAGIC + header(),
        "MCAP profile '': not a replaykit trace": MAGIC + header(""),
    }
    for problem, data in cases.items():
        refused(write(tmp_path, data + FOOTER), problem.strip())
    # The summary may stand anywhere after the manifest; the deepest metadata accepted.
    deepest: list[tuple[int, str | None]] = [
        (98, None),
        (99, "manifest nests deeper than 100 levels"),
    ]
    for depth, too_deep in deepest:
        # The manifest is one level and its config another.
        cfg = {**manifest, "config": {"x": json.loads("[" * depth + "]" * depth)}}
        path = write(tmp_path, MAGIC + header() + manifest_record(cfg) + summary + FOOTER)
        if too_deep is None:
            assert read_trace(path).summary is not None
        else:
            refused(path, too_deep)


def test_older_and_other_versions(head: bytes, tmp_path: Path, manifest: dict[str, object]) -> None:
    def trace(version: int) -> str:
        name = tmp_path / f"v{version}.mcap"
        name.write_bytes(
            MAGIC + header() + manifest_record({**manifest, "format_version": version}) + FOOTER
        )
        return str(name)

    for version, why in (
        (1, "its digests do not cover the inputs"),
        (2, "its schemas are not the ones this replaykit writes (Foxglove could not read them)"),
        (0, "it is older than this replaykit reads"),
    ):
        path = trace(version)
        refused(
            path,
            f"trace format version {version}: {why}, so it cannot be proven; convert it with "
            f"`replay upgrade v{version}.mcap -o NEW.mcap` (which replays and re-records it)",
        )
    refused(trace(2), "trace format version 2, not 1", version=1)
    assert read_trace(trace(1), version=1).manifest.format_version == 1
    assert read_trace(trace(2), version=reader.OLDER).manifest.format_version == 2
    refused(trace(3), "trace format version 3 is current: no upgrade", version=reader.OLDER)


def test_check_fields_passes_a_whole_record() -> None:
    from replaykit.journal.entries import FoxgloveLog, PortRecord

    reader._check_fields("/port/a", PortRecord.model_validate(PORT))  # what the doctor asks
    log = {"timestamp": {"sec": 1, "nsec": 2}, "level": 1, "message": "", "name": "", "file": ""}
    reader._check_fields("/foxglove/log", FoxgloveLog.model_validate({**log, "line": 0}))
    no_value = PortRecord.model_validate({k: v for k, v in PORT.items() if k != "value"})
    with pytest.raises(reader._Refused) as e:
        reader._check_fields("/port/a", no_value)
    assert str(e.value) == "message on /port/a violates its schema: value: Field required"


def test_records_after_the_summary_by_version(tmp_path: Path, manifest: dict[str, object]) -> None:
    summary = metadata("replaykit.summary", {"summary": json.dumps(SUMMARY)})
    decl = chunk(schema() + channel(1, "/journal/clock"))
    late = message(1, j(CLOCK))
    for version, read_as in ((2, reader.OLDER), (3, 3)):
        m = manifest_record({**manifest, "format_version": version})
        for after in (late, chunk(late)):
            path = write(tmp_path, MAGIC + header() + m + decl + summary + after + FOOTER)
            with pytest.raises(TraceError) as e:
                read_trace(path, version=read_as)
            assert e.value.problem == "records after the summary", version
    # Format 1 wrote its summary where it pleased: a record after it is read.
    m = manifest_record({**manifest, "format_version": 1})
    path = write(tmp_path, MAGIC + header() + m + decl + summary + chunk(late) + late + FOOTER)
    assert len(read_trace(path, version=1).messages) == 2
    # After the data section, no message in any version.
    path = write(tmp_path, MAGIC + header() + m + decl + rec(0x0F, b"") + late + FOOTER)
    with pytest.raises(TraceError) as e:
        read_trace(path, version=1)
    assert e.value.problem == "records after the summary"


def test_the_record_count_bound_is_exact(head: bytes, tmp_path: Path) -> None:
    limit = reader.MAX_RECORDS
    tiny = schema(1, "", b"")
    # header, manifest, chunk and footer are records too
    inside = chunk(tiny * (limit - 4))
    assert len(read_trace(write(tmp_path, head + inside + FOOTER)).messages) == 0
    over = chunk(tiny * (limit - 3))
    refused(
        write(tmp_path, head + over + FOOTER),
        f"more than {limit} records (the limit a trace may have)",
    )
    # The same at the top level (index records, which the reader passes over), and across
    # chunks and the records around them.
    index = rec(0x07, b"")
    assert read_trace(write(tmp_path, head + index * (limit - 3) + FOOTER)).messages == []
    refused(
        write(tmp_path, head + index * (limit - 2) + FOOTER),
        f"more than {limit} records (the limit a trace may have)",
    )
    half = (limit - 6) // 2
    split = chunk(tiny * half) + index + chunk(tiny * (limit - 6 - half))
    assert read_trace(write(tmp_path, head + split + FOOTER)).messages == []
    split = chunk(tiny * half) + index + chunk(tiny * (limit - 5 - half))
    refused(
        write(tmp_path, head + split + FOOTER),
        f"more than {limit} records (the limit a trace may have)",
    )


def test_the_exact_field_check_runs_only_on_suspicion(
    head: bytes, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every message's integers are checked at once; the field-by-field check (which names
    the field) runs only for a message that may fail it, and for every Foxglove log (its
    timestamp is two fields)."""
    asked: list[str] = []
    check = reader._check_fields

    def counted(topic: str, parsed: Any) -> None:
        asked.append(topic)
        check(topic, parsed)

    monkeypatch.setattr(reader, "_check_fields", counted)
    edge = {**CLOCK, "value": -(2**63), "lag_ns": 2**63 - 1}
    call = {
        "time": 1,
        "microstep": 0,
        "reaction": "r",
        "index": 0,
        "kind": "call",
        "name": "n",
        "request_digest": "x",
        "request": 2**63 - 1,
        "reply": -(2**63),
        "duration_ns": 0,
    }
    log = {
        "timestamp": {"sec": 1, "nsec": 2},
        "level": 1,
        "message": "m",
        "name": "n",
        "file": "f",
        "line": 3,
    }
    inner = schema()
    for cid, (topic, body) in enumerate(
        (
            ("/journal/clock", edge),
            ("/journal/call", call),
            ("/port/a", {**PORT, "value": 2**63 - 1}),
            ("/port/b", {**PORT, "value": "text"}),
            ("/foxglove/log", log),
        ),
        1,
    ):
        inner += channel(cid, topic) + message(cid, j(body))
    t = read_trace(write(tmp_path, head + chunk(inner) + FOOTER))
    assert len(t.messages) == 5
    assert asked == ["/foxglove/log"]
    # A port record without its value, and an integer out of range, are suspects.
    for topic, body in (
        ("/port/a", {k: v for k, v in PORT.items() if k != "value"}),
        ("/journal/call", {**call, "reply": 2**63}),
        ("/journal/clock", {**CLOCK, "value": -(2**63) - 1}),
    ):
        asked.clear()
        path = write(
            tmp_path, head + chunk(schema() + channel(1, topic) + message(1, j(body))) + FOOTER
        )
        with pytest.raises(TraceError):
            read_trace(path)
        assert asked == [topic]


def test_long_names_are_cut_in_refusals(head: bytes, tmp_path: Path) -> None:
    topic = "/" + "x" * 99
    cases = {
        f"unknown channel {topic[:80]!r}: not a replaykit trace": chunk(
            schema() + channel(1, topic)
        ),
        f"channel {'/port/' + 'y' * 74!r} is not JSON-encoded": chunk(
            schema() + channel(1, "/port/" + "y" * 99, encoding="cbor")
        ),
        f"MCAP profile {'p' * 40!r}: not a replaykit trace": header("p" * 41),
        f"metadata {'m' * 40!r}: not part of the replaykit format": metadata("m" * 41, {}),
        f"a {'z' * 20!r}-compressed chunk: the replaykit format stores chunks uncompressed": chunk(
            b"", compression="z" * 21
        ),
    }
    for problem, data in cases.items():
        start = MAGIC if data.startswith(b"\x01") else head
        refused(write(tmp_path, start + data + FOOTER), problem)


def test_a_nested_field_is_named_by_its_path(head: bytes, tmp_path: Path) -> None:
    log = {
        "timestamp": {"sec": 1, "nsec": 10**9},
        "level": 1,
        "message": "m",
        "name": "n",
        "file": "f",
        "line": 3,
    }
    path = write(
        tmp_path, head + chunk(schema() + channel(1, "/foxglove/log") + message(1, j(log))) + FOOTER
    )
    refused(
        path,
        "message on /foxglove/log violates its schema: timestamp.nsec: Input should be less "
        "than 1000000000",
    )


def test_what_changes_between_stat_and_map(
    oracle_trace: RunResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A file that changes after it was checked, or memory that runs out, is still one line
    naming the file (each staged here: a race the tests cannot win on their own)."""
    path = oracle_trace.path

    def fails(error: Exception) -> Any:
        def raise_(*args: object, **kwargs: object) -> None:
            raise error

        return raise_

    with monkeypatch.context() as m:
        m.setattr(reader.mmap, "mmap", fails(OSError(13, "Permission denied")))
        refused(path, "cannot read: Permission denied")
    with monkeypatch.context() as m:
        m.setattr(reader.mmap, "mmap", fails(ValueError("cannot mmap an empty file")))
        refused(path, "cannot read: cannot mmap an empty file")
    size = Path(path).stat().st_size
    with monkeypatch.context() as m:  # grown past the limit after the check
        m.setattr(reader, "_check_file", lambda path: None)
        m.setattr(reader, "MAX_TRACE_BYTES", size - 1)
        refused(path, f"{size} bytes is over the {size - 1} byte limit")
    with monkeypatch.context() as m:
        m.setattr(reader._Reader, "read", fails(MemoryError()))
        refused(path, "not enough memory to read it")
    assert gc.isenabled()


def test_files_the_reader_cannot_open(
    tmp_path: Path, oracle_trace: RunResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    long = str(tmp_path / ("x" * 300))
    refused(long, "cannot read: File name too long")
    loop = tmp_path / "loop.mcap"
    loop.symlink_to(loop)
    refused(str(loop), "cannot read: Too many levels of symbolic links")
    size = Path(oracle_trace.path).stat().st_size
    monkeypatch.setattr(reader, "MAX_TRACE_BYTES", size)
    assert read_trace(oracle_trace.path).path == oracle_trace.path  # at the bound: read
    monkeypatch.setattr(reader, "MAX_TRACE_BYTES", size - 1)
    refused(oracle_trace.path, f"{size} bytes is over the {size - 1} byte limit")


def test_a_file_ending_after_a_record(head: bytes, tmp_path: Path) -> None:
    for tail, problem in (
        (rec(0x0F, b""), "trace is cut short (no footer)"),
        (rec(0x0F, b"")[:8], "trace is cut short (truncated record)"),
        (rec(0x0F, b"x")[:9], "trace is cut short (truncated record)"),
    ):
        refused(write(tmp_path, head + tail), problem + HINT)
        t = read_trace(write(tmp_path, head + tail), tolerate_truncation=True)
        assert t.truncated == problem and t.path == str(tmp_path / "t.mcap")


def test_the_record_count_bound_inside_a_chunk(head: bytes, tmp_path: Path) -> None:
    limit = reader.MAX_RECORDS
    tiny = schema(1, "", b"")
    # A chunk's last record is the limit-th: read (the file is cut after it).
    t = read_trace(write(tmp_path, head + chunk(tiny * (limit - 3))), tolerate_truncation=True)
    assert t.truncated == "trace is cut short (no footer)"
    refused(
        write(tmp_path, head + chunk(tiny * (limit - 2))),
        f"more than {limit} records (the limit a trace may have)",
        tolerate=True,
    )


def test_a_chunk_of_definitions_after_a_format_2_summary(
    tmp_path: Path, manifest: dict[str, object]
) -> None:
    summary = metadata("replaykit.summary", {"summary": json.dumps(SUMMARY)})
    m = manifest_record({**manifest, "format_version": 2})
    path = write(tmp_path, MAGIC + header() + m + summary + chunk(schema()) + FOOTER)
    refused(path, "records after the summary", version=reader.OLDER)
    m = manifest_record({**manifest, "format_version": 1})
    path = write(tmp_path, MAGIC + header() + m + summary + chunk(schema()) + FOOTER)
    assert read_trace(path, version=1).summary is not None
