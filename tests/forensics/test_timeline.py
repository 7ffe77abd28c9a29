"""replay timeline shows the tags around a moment."""

from __future__ import annotations

import pytest

from replaykit.cli.main import main
from replaykit.replay.timeline import timeline
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult


def test_window_and_segments(stop_trace: RunResult) -> None:
    trace = read_trace(stop_trace.path)
    views = timeline(trace, 2_400_000_000, window=2)
    assert [v.tag for v in views] == [
        (t, 0) for t in (2_200_000_000, 2_300_000_000, 2_400_000_000, 2_500_000_000, 2_600_000_000)
    ]
    for v in views:
        ran = [r for r, _, _ in v.steps]
        assert ran[0] == "main.car.update"
        kinds = {k for r, k, _ in v.steps if r == "main.coach.llm.infer"}
        if any(m["where"] == "start" for m in v.misses):
            assert kinds == {"handler"}
        if any(m["where"] == "check" for m in v.misses):
            assert kinds == {"body", "handler", "resumed"}
        consumed = {(e["kind"], e.get("name"), e.get("reason")) for e in v.inputs}
        assert ("call", "driver", None) in consumed


def test_cli(stop_trace: RunResult, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["timeline", stop_trace.path, "--around", "2.4s", "--window", "1"]) == 0
    out = capsys.readouterr().out
    assert "(2.4 s, 0)" in out and "(2.3 s, 0)" in out and "(2.5 s, 0)" in out
    assert "main.coach.llm.infer" in out
