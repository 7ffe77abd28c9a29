"""An LF trace carries the program's ``.lf`` files as MCAP attachments, for people to read.

They are part of what verify proves (re-recording writes the files of the source the user
names, and the file comparison covers them), the reader accepts them only in their place
and within bounds, keeps them as bytes, and every MCAP tool (``pymcap-cli doctor``,
``replay doctor``) finds the file sound.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import textwrap
from pathlib import Path

import pytest
from mcap.records import Attachment

from replaykit.cli.main import main
from replaykit.lf.registration import register_source
from replaykit.replay.verify import check
from replaykit.trace.reader import TraceError, read_trace
from replaykit.trace.recover import recover
from replaykit.trace.rewrite import Item, dumps, load, loads

LIB = """
    target Python

    reactor Count {
      output out
      state n = 0
      timer t(0, 100 msec)

      reaction(t) -> out {=
        self.n += 1
        out.set(self.n)
      =}
    }
"""

MAIN = """
    target Python {
      timeout: 1 sec
    }

    import Count from "lib/Count.lf"

    main reactor Counting {
      c = new Count()

      reaction(c.out) {=
        print("count", c.out.value)
      =}
    }
"""


@pytest.fixture
def program(tmp_path: Path) -> str:
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "Count.lf").write_text(textwrap.dedent(LIB).lstrip())
    main_file = tmp_path / "Counting.lf"
    main_file.write_text(textwrap.dedent(MAIN).lstrip())
    return str(main_file)


@pytest.fixture
def trace(program: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> str:
    path = str(tmp_path / "run.mcap")
    assert main(["run", program, "-o", path]) == 0
    capsys.readouterr()
    return path


def _texts(program: str) -> list[tuple[str, str, bytes]]:
    folder = os.path.dirname(program)
    return [
        (name, "text/x-lingua-franca", Path(folder, name).read_bytes())
        for name in ("Counting.lf", "lib/Count.lf")
    ]


def test_the_trace_carries_every_lf_file_and_verifies(
    program: str, trace: str, capsys: pytest.CaptureFixture[str]
) -> None:
    t = read_trace(trace)
    assert [tuple(a) for a in t.attachments] == _texts(program)
    assert main(["verify", trace, "--source", program]) == 0
    capsys.readouterr()
    assert main(["info", trace, "--source", program, "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["verified"] is True
    assert [(a["name"], a["bytes"]) for a in info["attachments"]] == [
        (name, len(data)) for name, _, data in _texts(program)
    ]
    # An unedited rewrite is the file byte for byte (attachments in their place).
    raw = Path(trace).read_bytes()
    assert dumps(loads(raw)) == raw


def test_mcap_doctors_find_no_error(
    program: str, trace: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["doctor", trace, "--source", program]) == 0
    assert "healthy" in capsys.readouterr().out
    doctor = shutil.which("pymcap-cli")
    if doctor is None:
        pytest.skip("pymcap-cli (the dev extra) is not installed")
    r = subprocess.run(
        [doctor, "doctor", trace],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "COLUMNS": "1000"},
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "passed MCAP doctor checks" in r.stdout
    assert "error" not in r.stdout.lower()


def _edited(trace: str, out: Path, edit: object) -> str:
    layout = load(trace)
    edit(layout)  # type: ignore[operator]
    out.write_bytes(dumps(layout))
    return str(out)


def _attachment_items(layout: object) -> list[Item]:
    return [it for it in layout.items if it.attachment is not None]  # type: ignore[attr-defined]


def test_an_attachment_that_is_not_the_source_does_not_verify(
    program: str, trace: str, tmp_path: Path
) -> None:
    register_source(program)

    def changed(layout: object) -> None:
        item = _attachment_items(layout)[1]
        assert item.attachment is not None
        item.attachment = dataclasses.replace(item.attachment, data=b"reactor Evil {}\n")

    def dropped(layout: object) -> None:
        layout.items.remove(_attachment_items(layout)[1])  # type: ignore[attr-defined]

    def extra(layout: object) -> None:
        first = _attachment_items(layout)[-1]
        at = layout.items.index(first) + 1  # type: ignore[attr-defined]
        blob = Attachment(0, 0, "notes.txt", "text/plain", b"hello")
        layout.items.insert(at, Item(attachment=blob))  # type: ignore[attr-defined]

    def renamed(layout: object) -> None:
        item = _attachment_items(layout)[0]
        assert item.attachment is not None
        item.attachment = dataclasses.replace(item.attachment, name="Other.lf")

    for edit, message in (
        (changed, "the trace's attachment 'lib/Count.lf' is not the program's file of that name"),
        (dropped, "the trace lacks the program's file 'lib/Count.lf' as an attachment"),
        (extra, "the trace has an attachment 'notes.txt', which is no file of the program"),
        (
            renamed,
            "the trace's attachment 'Other.lf' (text/x-lingua-franca) is not the program's "
            "file 'Counting.lf' (text/x-lingua-franca)",
        ),
    ):
        forged = _edited(trace, tmp_path / "forged.mcap", edit)
        report = check(read_trace(forged))
        assert not report.identical
        assert report.divergence is not None
        assert (report.divergence.kind, report.divergence.message) == ("attachment", message)
        # The run itself is the recorded one: only the attachment is wrong.
        assert report.final_digest == report.expected_digest


def test_the_reader_bounds_attachments(trace: str, tmp_path: Path) -> None:
    def refused(edit: object, problem: str) -> None:
        path = _edited(trace, tmp_path / "bad.mcap", edit)
        with pytest.raises(TraceError) as e:
            read_trace(path)
        assert e.value.problem == problem

    def many(layout: object) -> None:
        blob = Item(attachment=Attachment(0, 0, "x.lf", "text/x-lingua-franca", b"x"))
        for _ in range(65):
            layout.items.insert(1, blob)  # type: ignore[attr-defined]

    def large(layout: object) -> None:
        big = b"x" * (3 * 1024 * 1024)
        for k in range(3):
            item = Item(attachment=Attachment(0, 0, f"{k}.lf", "text/plain", big))
            layout.items.insert(1, item)  # type: ignore[attr-defined]

    def late(layout: object) -> None:
        item = _attachment_items(layout)[0]
        layout.items.remove(item)  # type: ignore[attr-defined]
        layout.items.insert(3, item)  # type: ignore[attr-defined]

    def unnamed(layout: object) -> None:
        item = _attachment_items(layout)[0]
        assert item.attachment is not None
        item.attachment = dataclasses.replace(item.attachment, name="")

    refused(many, "more than 64 attachments (the limit a trace may have)")
    refused(large, "attachments over 8388608 bytes in all (the limit a trace may have)")
    refused(late, "an attachment outside its place (right after the manifest)")
    refused(unnamed, "an attachment name that is empty or over 1024 characters")
    # A flipped byte in an attachment's content: its CRC no longer holds.
    raw = bytearray(Path(trace).read_bytes())
    at = raw.index(b"main reactor Counting")
    raw[at] ^= 0x20
    bad = tmp_path / "crc.mcap"
    bad.write_bytes(bytes(raw))
    with pytest.raises(TraceError) as e:
        read_trace(str(bad))
    assert e.value.problem.startswith("an attachment fails its CRC check (corrupt data)")


def test_attachment_names_are_printed_safely(
    program: str, trace: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def hostile(layout: object) -> None:
        item = _attachment_items(layout)[0]
        assert item.attachment is not None
        item.attachment = dataclasses.replace(item.attachment, name="\x1b]8;;file:///etc\x07[b]x")

    forged = _edited(trace, tmp_path / "hostile.mcap", hostile)
    assert main(["info", forged, "--source", program]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out
    assert "attachment" in out and "[b]x" in out
    assert main(["verify", forged, "--source", program]) == 1
    out = capsys.readouterr().out
    assert "\x1b" not in out and "is not the program's file" in out


def test_recover_keeps_the_attachments(program: str, trace: str, tmp_path: Path) -> None:
    raw = Path(trace).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) * 3 // 4])
    out = tmp_path / "recovered.mcap"
    t = recover(str(cut), str(out))
    assert [tuple(a) for a in t.attachments] == _texts(program)
    assert main(["verify", str(out), "--source", program]) == 0
