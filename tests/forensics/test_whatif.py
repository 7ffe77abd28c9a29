"""replay whatif: no edits reproduce the trace; one latency edit changes exactly what follows."""

from __future__ import annotations

from pathlib import Path

import pytest

from replaykit.cli.main import main
from replaykit.replay.explain import explain
from replaykit.replay.session import RunResult
from replaykit.replay.verify import verify
from replaykit.replay.whatif import EditError, whatif
from replaykit.trace.reader import read_trace


def test_no_edits_is_bit_for_bit(stop_trace: RunResult, tmp_path: Path) -> None:
    out = str(tmp_path / "same.mcap")
    w = whatif(read_trace(stop_trace.path), [], out)
    assert w.diff.same_outputs and w.diff.first_input is None
    assert read_trace(out).final_digest == stop_trace.summary.final_digest
    assert w.filled == [] and w.changes == {}
    assert verify(out).identical


def test_one_latency_edit_turns_a_miss_on_time(stop_trace: RunResult, tmp_path: Path) -> None:
    trace = read_trace(stop_trace.path)
    ex = explain(trace)
    # A miss caught mid-reaction: the call, started with some lag, was too slow. Give it a
    # latency that fits in what was left of the deadline.
    miss = next(
        m
        for m in ex.misses
        if m.where == "check" and m.call is not None and (m.call.start_lag_ns or 0) < 200_000_000
    )
    assert miss.call is not None
    t = miss.tag[0]
    room_ms = (250_000_000 - (miss.call.start_lag_ns or 0)) // 1_000_000 - 10
    out = str(tmp_path / "fast.mcap")
    w = whatif(trace, [f"latency@{t}ns={room_ms}ms"], out)
    new = read_trace(out)
    assert (t, 0) not in [(d.time, d.microstep) for d in new.deadlines]
    # Everything before the edited tag is identical; the first difference is at it.
    assert w.diff.first_output == (t, 0)
    assert w.first_change == (t, 0)
    before = {
        (p.record.time, p.record.microstep, p.record.port): p.data
        for p in trace.ports
        if p.record.time < t
    }
    after = {
        (p.record.time, p.record.microstep, p.record.port): p.data
        for p in new.ports
        if p.record.time < t
    }
    assert before == after
    assert w.after["deadline_misses"] < w.before["deadline_misses"]
    m = new.manifest
    assert m.edits is not None and {"edit": f"latency@{t}ns={room_ms}ms"} in m.edits
    assert m.origin == {"trace": "stop.mcap", "final_digest": stop_trace.summary.final_digest}
    assert verify(out).identical


def test_filled_answers_are_named_and_recorded(stop_trace: RunResult, tmp_path: Path) -> None:
    trace = read_trace(stop_trace.path)
    out = str(tmp_path / "scaled.mcap")
    w = whatif(trace, ["latency-scale=0.5"], out)
    assert w.filled, "faster replies reach states the trace never asked about"
    assert w.fill_model.startswith("policy")
    m = read_trace(out).manifest
    assert m.edits is not None
    assert sum("filled" in e for e in m.edits) == len(w.filled)
    calls = [e for e in read_trace(out).entries if e.kind == "call" and e.name == "llm"]
    assert {c.source for c in calls} <= {"edit", "model:" + w.fill_model}


def test_bad_edits_are_one_line_errors(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    trace = read_trace(stop_trace.path)
    with pytest.raises(EditError, match=r"no llm call at 0\.55s"):
        whatif(trace, ["latency@0.55s=1ms"], str(tmp_path / "x.mcap"))
    assert (
        main(["whatif", stop_trace.path, "--set", "bogus=1", "-o", str(tmp_path / "y.mcap")]) == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key 'bogus'" in err[0]


def test_deadline_edit(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "d.mcap")
    assert main(["whatif", stop_trace.path, "--set", "deadline=2s", "-o", out]) == 0
    text = capsys.readouterr().out
    assert "deadline_misses" in text
    assert read_trace(out).manifest.config["deadline_ns"] == 2_000_000_000
    assert verify(out).identical
