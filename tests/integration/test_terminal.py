"""Terminal safety: nothing a trace says is rich markup, an escape sequence or a control code.

A program whose LLM answers with markup, escape sequences and C0/C1 controls is recorded
(a verified trace whose outputs carry that text); every command that prints a trace's text
runs on it and on a forged copy, and the output keeps the text literally, minus the control
characters. Lone surrogates in metadata are refused in one line.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest
from mcap.records import Metadata

from replaykit.cli.main import main
from replaykit.journal.boundary import ModelSource
from replaykit.programs import Built, ProgramSpec, register
from replaykit.reactor import Reactor, msec
from replaykit.trace.recording import RunResult, record
from tools.campaigns import retrace

NASTY = (
    "[/] [bold]b[/bold] [link=file:///etc/passwd]click[/link] :smile: "
    "\x1b[31mred\x1b[0m \x1b]8;;file:///etc/passwd\x07osc\x1b]8;;\x07 \x9b2J "
    "\x07bell\x08\x00nul\r\nnext \u202eevil\u202c"
)
CONTROLS = ("\x1b", "\x07", "\x08", "\x00", "\x9b", "\u202e", "\r")


class _Echo(Reactor):
    """Asks an advisor every 100 ms under a 50 ms deadline and says what it answered."""

    def __init__(self) -> None:
        super().__init__("main")
        self.n = 0
        self.said = self.output("said")
        self.late = self.output("late")
        self.tick = self.timer("tick", 0, msec(100))
        self.reaction(
            self.ask,
            triggers=[self.tick],
            effects=[self.said, self.late],
            deadline=msec(50),
            handler=self.fallback,
        )

    def ask(self) -> None:
        self.n += 1
        reply = self.call("advisor", {"n": self.n}, lambda: ({"text": ""}, 0))
        self.check_deadline()
        self.said.set(reply["text"])
        if self.n >= 6:
            self.request_stop()

    def fallback(self) -> None:
        self.late.set(NASTY)


def _build(config: Mapping[str, Any], live: Any) -> Built:
    return Built(_Echo(), timeout=None)


register(ProgramSpec("tests.integration.echo", _build, modules=(__name__,)))


@pytest.fixture
def nasty(tmp_path: Path) -> RunResult:
    def answer(key: Any, name: str, request: Any) -> tuple[Any, int]:
        return {"text": NASTY}, msec(80) if request["n"] % 2 else msec(10)

    return record(
        "tests.integration.echo",
        {"label": NASTY},
        str(tmp_path / "nasty.mcap"),
        source=ModelSource(answer),
        backend={"kind": NASTY},
    )


def _forged(src: str, dst: Path) -> str:
    layout = retrace.load(src)
    topics = layout.topics()
    for item in layout.items:
        for k, r in enumerate(item.records):
            if topics.get(getattr(r, "channel_id", -1)) == "/journal/call":
                body = json.loads(r.data)
                body["reply"]["text"] = NASTY + "!"
                data = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
                item.records[k] = type(r)(
                    channel_id=r.channel_id,
                    log_time=r.log_time,
                    data=data.encode(),
                    publish_time=r.publish_time,
                    sequence=r.sequence,
                )
                retrace.write(layout, str(dst))
                return str(dst)
    raise AssertionError("no call")


def test_no_command_renders_a_traces_text(
    nasty: RunResult,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("COLUMNS", "400")  # no wrapping: the text is checked whole
    forged = _forged(nasty.path, tmp_path / "forged.mcap")
    runs = [
        (["verify", nasty.path], 0),
        (["verify", forged], 1),
        (["info", nasty.path], 0),
        (["info", forged], 0),
        (["diff", nasty.path, forged], 0),  # same outputs recorded; the inputs differ
        (["explain", nasty.path], 0),
        (["explain", nasty.path, "--tag", "100ms"], 0),
        (["explain", forged], 1),
        (["timeline", nasty.path, "--around", "100ms", "--window", "1"], 0),
        (["recover", nasty.path, "-o", str(tmp_path / "r.mcap")], 0),
    ]
    for argv, code in runs:
        assert main(argv) == code, argv
        out = capsys.readouterr()
        for stream in (out.out, out.err):
            for c in CONTROLS:
                assert c not in stream, (argv, repr(c))
        assert len([ln for ln in out.err.splitlines() if ln.strip()]) <= 2, argv
    # The markup survives as text: shown literally, not interpreted (nor dropped).
    assert main(["explain", nasty.path]) == 0
    shown = capsys.readouterr().out
    assert "said='[/] [bold]b[/bold] [link=file:///etc..." in shown
    assert main(["info", nasty.path]) == 0
    shown = capsys.readouterr().out
    assert "[/] [bold]b[/bold] [link=file:///etc/passwd]click[/link] :smile: red" in shown
    assert "evil" in shown


@pytest.mark.parametrize("where", ["manifest", "summary"])
def test_lone_surrogates_in_metadata_are_refused(
    nasty: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str
) -> None:
    layout = retrace.load(nasty.path)
    for item in layout.items:
        md = item.metadata
        if md is not None and md.name == f"replaykit.{where}":
            text = md.metadata[where]
            key = '"command":"' if where == "manifest" else '"stopped_by":"'
            assert key in text
            text = text.replace(key, key + "\\ud800", 1)
            item.metadata = Metadata(name=md.name, metadata={where: text})
    dst = str(tmp_path / "surrogate.mcap")
    retrace.write(layout, dst)
    for argv in (["info", dst], ["recover", dst, "-o", str(tmp_path / "r.mcap")], ["verify", dst]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err == (
            f"replay: error: {dst}: {where} holds a lone surrogate (\\ud800-\\udfff): not text"
        )
