"""The parts of a divergence report that name what differs: fields, records, file offsets.

``test_proof.py`` checks whole reports on forged traces; these are the helpers' contracts,
at the edges a forged trace rarely reaches (a field only one side has, a record that ends
exactly at the end of the file, an opcode MCAP does not define).
"""

from __future__ import annotations

from replaykit.replay.verify import _a, _fields, _file_difference, _record_at
from replaykit.trace.reader import MAGIC


def test_the_fields_two_records_differ_in() -> None:
    assert _fields({"a": 1, "b": 2, "c": 3}, {"a": 1, "b": 0, "c": 4}) == "b, c"
    # A field only one side has differs, even from a None on the other.
    assert _fields({"a": 1}, {"a": 1, "z": None}) == "z"
    assert _fields({"a": 1, "z": None}, {"a": 1}) == "z"
    assert _fields({"a": 1}, {"a": 1}) == "encoding (same content, other bytes: not canonical JSON)"
    assert _fields([1], [2]) == "content"
    assert _fields({"a": 1}, "text") == "content"


def test_an_article_for_what_a_record_is() -> None:
    assert _a("output main.out") == "an output main.out"
    assert _a("tag digest") == "a tag digest"


def _record(opcode: int, body: bytes) -> bytes:
    return bytes([opcode]) + len(body).to_bytes(8, "little") + body


HEADER = _record(0x01, b"abc")  # at byte 8, 12 bytes long
EMPTY = _record(0x42, b"")  # an opcode MCAP does not name, at byte 20, 9 bytes long
FILE = MAGIC + HEADER + EMPTY + _record(0x0F, b"\x00" * 4) + MAGIC  # data end at byte 29


def test_the_record_holding_a_byte() -> None:
    assert _record_at(FILE, 8) == ("header", 8)
    assert _record_at(FILE, 19) == ("header", 8)
    assert _record_at(FILE, 20) == ("unknown", 20)
    assert _record_at(FILE, 28) == ("unknown", 20)
    assert _record_at(FILE, 29) == ("data end", 29)
    assert _record_at(FILE, 41) == ("data end", 29)
    assert _record_at(FILE, 42) == ("closing magic", 42)
    # A record that ends exactly where the bytes do is still found.
    assert _record_at(MAGIC + EMPTY, 8) == ("unknown", 8)
    assert _record_at(MAGIC + EMPTY, 17) == ("closing magic", 17)
    assert _record_at(MAGIC + EMPTY, 10**6) == ("closing magic", 17)


def test_the_first_record_at_which_files_differ() -> None:
    changed = FILE[:25] + b"x" + FILE[26:]
    assert _file_difference(FILE, changed).message == (
        "the file differs from what the recorder writes for this run, in its unknown record "
        "at byte 20"
    )
    # A file cut short differs where it ends.
    d = _file_difference(FILE, FILE[:30])
    assert (d.kind, d.tag, d.message) == (
        "file",
        None,
        "the file differs from what the recorder writes for this run, in its data end record "
        "at byte 29",
    )


def test_the_attachments_must_be_the_programs_files() -> None:
    from types import SimpleNamespace

    from replaykit.replay.verify import _attachments
    from replaykit.trace.reader import TraceAttachment

    files = [("Main.lf", "text/x-lf", b"main"), ("lib/A.lf", "text/x-lf", b"a")]

    def check(*got: tuple[str, str, bytes]) -> str | None:
        trace = SimpleNamespace(attachments=[TraceAttachment(*a) for a in got])
        d = _attachments(trace, files)  # type: ignore[arg-type]
        assert d is None or (d.kind, d.tag) == ("attachment", None)
        return None if d is None else d.message

    assert check(*files) is None
    assert check(files[0]) == "the trace lacks the program's file 'lib/A.lf' as an attachment"
    assert check(*files, ("x.sh", "text/x-sh", b"rm")) == (
        "the trace has an attachment 'x.sh', which is no file of the program"
    )
    assert check(files[0], ("lib/B.lf", "text/x-lf", b"a")) == (
        "the trace's attachment 'lib/B.lf' (text/x-lf) is not the program's file 'lib/A.lf' "
        "(text/x-lf)"
    )
    assert check(files[0], ("lib/A.lf", "text/plain", b"a")) == (
        "the trace's attachment 'lib/A.lf' (text/plain) is not the program's file 'lib/A.lf' "
        "(text/x-lf)"
    )
    assert check(files[0], ("lib/A.lf", "text/x-lf", b"b")) == (
        "the trace's attachment 'lib/A.lf' is not the program's file of that name"
    )
    long = "d/" * 60
    assert check(*files, (long, "t" * 50, b"")) == (
        f"the trace has an attachment {long[:80]!r}, which is no file of the program"
    )
    assert check(files[0], (long, "t" * 50, b"")) == (
        f"the trace's attachment {long[:80]!r} ({'t' * 40}) is not the program's file "
        "'lib/A.lf' (text/x-lf)"
    )
    assert (
        _attachments(SimpleNamespace(attachments=[]), [(long, "t", b"")]).message
        == (  # type: ignore[arg-type,union-attr]
            f"the trace lacks the program's file {long[:80]!r} as an attachment"
        )
    )
