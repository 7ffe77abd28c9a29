"""Tampering with a recorded driver action: verify names the tag and the driver's output."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from replaykit.replay.verify import verify
from replaykit.trace.recording import RunResult
from tests.support.mcaptools import rewrite

AT = 1_000_000_000  # the beginner accelerates (code 3) at 1 s


def test_changed_driver_action(stop_trace: RunResult, tmp_path: Path) -> None:
    out = str(tmp_path / "driver.mcap")

    def edit(topic: str, msg: dict[str, Any]) -> dict[str, Any]:
        if topic == "/journal/call" and msg["name"] == "driver" and msg["time"] == AT:
            assert msg["reply"] == [3]
            return {**msg, "reply": [6]}  # emergency braking instead
        return msg

    assert rewrite(stop_trace.path, out, edit) == 1
    d = verify(out).divergence
    assert d is not None and d.kind == "output"
    assert d.tag == (AT, 0)
    assert d.reaction == "main.driver.drive"
    assert d.message == "replay wrote main.driver.brake where the trace has main.driver.accelerator"
    assert any(
        e["kind"] == "call" and e["name"] == "driver" and e["reply"] == [6] for e in d.inputs
    )
