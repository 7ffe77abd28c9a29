"""Tampering: one changed input or output, and verify names the tag and the cause."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from replaykit.cli.main import main
from replaykit.replay.verify import verify
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult
from tests.support.mcaptools import metadata, raw_messages, rewrite


def _tamper(src: RunResult, tmp_path: Path, topic: str, pick: Any, edit: Any) -> tuple[str, dict]:
    """Edit the first message on ``topic`` for which ``pick`` holds; return path and it."""
    dst = str(tmp_path / "tampered.mcap")
    hit: dict[str, Any] = {}

    def transform(t: str, msg: dict[str, Any]) -> dict[str, Any] | None:
        if t == topic and not hit and pick(msg):
            hit.update(msg)
            return edit(msg)
        return msg

    assert rewrite(src.path, dst, transform) == 1
    return dst, hit


def test_changed_reply(oracle_trace: RunResult, tmp_path: Path) -> None:
    # An on-time call whose advice flips from hold to brake.
    def pick(m: dict[str, Any]) -> bool:
        return m["reply"]["advice"] == "hold" and m["duration_ns"] < 100_000_000

    path, hit = _tamper(
        oracle_trace,
        tmp_path,
        "/journal/call",
        pick,
        lambda m: {**m, "reply": {**m["reply"], "advice": "brake"}},
    )
    rep = verify(path)
    assert not rep.identical
    d = rep.divergence
    assert d is not None and d.kind == "output"
    assert d.tag == (hit["time"], hit["microstep"])
    assert d.port == "main.controller.command"
    assert (d.expected, d.actual) == ("hold", "brake")
    assert any(e["kind"] == "call" and e["reply"]["advice"] == "brake" for e in d.inputs)


def test_changed_clock_reading_is_not_the_simulated_clock(
    oracle_trace: RunResult, tmp_path: Path
) -> None:
    # On the simulated clock every reading follows from the tag times and the recorded
    # call durations: a reading made on time (lag 0) where the calls made it late is named.
    trace = read_trace(oracle_trace.path)
    first = trace.deadlines[0]
    reason = "deadline" if first.where == "start" else "check_deadline"
    path, hit = _tamper(
        oracle_trace,
        tmp_path,
        "/journal/clock",
        lambda m: (
            m["reason"] == reason and (m["time"], m["microstep"]) == (first.time, first.microstep)
        ),
        lambda m: {**m, "value": m["time"], "lag_ns": 0},
    )
    d = verify(path).divergence
    assert d is not None and d.kind == "journal"
    assert d.tag == (hit["time"], hit["microstep"]) == (first.time, first.microstep)
    assert d.reaction == "main.controller.decide"
    assert d.message.startswith(
        f"clock read ({reason}) is not the simulated clock's reading at tag "
    )
    assert d.expected == (
        f"{hit['value']} ns (the simulated clock after the recorded call durations)"
    )
    assert d.actual == f"{hit['time']} ns in the journal"


def test_changed_output_value(oracle_trace: RunResult, tmp_path: Path) -> None:
    path, hit = _tamper(
        oracle_trace,
        tmp_path,
        "/port/main.sensor.reading",
        lambda m: m["value"] == 7,
        lambda m: {**m, "value": 8},
    )
    d = verify(path).divergence
    assert d is not None and d.kind == "output"
    assert d.tag == (hit["time"], hit["microstep"]) == (600_000_000, 0)
    assert (d.port, d.reaction) == ("main.sensor.reading", "main.sensor.on_tick")
    assert (d.expected, d.actual) == (8, 7)


def test_dropped_input(oracle_trace: RunResult, tmp_path: Path) -> None:
    path, _hit = _tamper(
        oracle_trace,
        tmp_path,
        "/journal/call",
        lambda m: m["time"] == 1_000_000_000,
        lambda m: None,
    )
    d = verify(path).divergence
    assert d is not None and d.kind == "journal"
    assert d.tag == (1_000_000_000, 0)
    assert "extra call oracle" in d.message
    assert d.reaction == "main.controller.decide"


def test_cli_exit_1_and_report(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = _tamper(
        oracle_trace,
        tmp_path,
        "/port/main.sensor.reading",
        lambda m: m["value"] == 7,
        lambda m: {**m, "value": 8},
    )
    assert main(["verify", path]) == 1
    out = capsys.readouterr().out
    assert "diverges at tag (600 ms, 0)" in out
    assert "main.sensor.reading" in out
    assert main(["verify", "--json", path]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["identical"] is False
    assert data["divergence"]["tag"] == [600_000_000, 0]
    assert data["divergence"]["expected"] == 8


def test_verify_identical_exit_0(
    oracle_trace: RunResult, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["verify", oracle_trace.path]) == 0
    assert "identical" in capsys.readouterr().out


# ------------------------------------------------------------------ replay tamper


def test_replay_tamper_changes_one_output_and_copies_the_rest(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "t.mcap")
    args = ["tamper", oracle_trace.path, "-o", out, "--topic", "/port/main.sensor.reading"]
    assert main([*args, "--at", "600ms", "--value", "8", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["was"]["value"] == 7 and report["output"] == out
    before = [(t, m.log_time, m.data) for t, m, _ in raw_messages(oracle_trace.path)]
    after = [(t, m.log_time, m.data) for t, m, _ in raw_messages(out)]
    changed = [k for k, (a, b) in enumerate(zip(before, after)) if a != b]
    assert len(before) == len(after) and len(changed) == 1
    assert json.loads(after[changed[0]][2])["value"] == 8
    assert metadata(out) == metadata(oracle_trace.path)
    d = verify(out).divergence
    assert d is not None and (d.tag, d.expected, d.actual) == ((600_000_000, 0), 8, 7)


def test_replay_tamper_replaces_a_call_reply_and_an_llm_reply_text(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "t.mcap")
    at = next(e.time for e in read_trace(oracle_trace.path).entries if e.kind == "call")
    value = '{"advice": "brake", "confidence": 1.0}'
    assert main(["tamper", oracle_trace.path, "-o", out, "--topic", "/journal/call",
                 "--at", str(at), "--value", value]) == 0  # fmt: skip
    call = next(e for e in read_trace(out).entries if e.kind == "call")
    assert call.reply == {"advice": "brake", "confidence": 1.0}
    # An oracle reply has no text to replace: that is unusable input, and nothing is written.
    other = str(tmp_path / "u.mcap")
    assert main(["tamper", oracle_trace.path, "-o", other, "--topic", "/journal/call",
                 "--at", str(at), "--reply", "ACTUATE|now"]) == 2  # fmt: skip
    assert "has no reply text" in capsys.readouterr().err
    assert not Path(other).exists()


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (["--topic", "/port/main.sensor.reading", "--at", "650ms", "--value", "1"],
         "no message #0 on /port/main.sensor.reading at 650 ms"),
        (["--topic", "/port/main.sensor.reading", "--at", "600ms", "--index", "1",
          "--value", "1"], "no message #1"),
        (["--topic", "/port/main.sensor.reading", "--at", "soon", "--value", "1"], "--at: "),
        (["--topic", "/port/main.sensor.reading", "--at", "600ms", "--value", "{x"],
         "--value is not JSON"),
    ],
)  # fmt: skip
def test_replay_tamper_refuses_what_does_not_apply(
    oracle_trace: RunResult,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    args: list[str],
    problem: str,
) -> None:
    out = tmp_path / "t.mcap"
    assert main(["tamper", oracle_trace.path, "-o", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and problem in err[0], err
    assert not out.exists() and list(tmp_path.glob(".tamper-*")) == []


def test_replay_tamper_refuses_a_bad_trace_and_its_own_input(
    oracle_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    common = ["--topic", "/port/main.sensor.reading", "--at", "600ms", "--value", "1"]
    assert main(["tamper", str(junk), "-o", str(tmp_path / "x.mcap"), *common]) == 2
    assert "junk.mcap" in capsys.readouterr().err
    before = Path(oracle_trace.path).read_bytes()
    assert main(["tamper", oracle_trace.path, "-o", oracle_trace.path, *common]) == 2
    assert "is the input trace" in capsys.readouterr().err
    assert Path(oracle_trace.path).read_bytes() == before
