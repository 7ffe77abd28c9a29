"""The public journal builder: a Script's calls, clock readings and physical actions."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

from replaykit import programs
from replaykit.programs import Built, ProgramSpec
from replaykit.reactor import Observer, Port, Reaction, Reactor, Tag, msec
from replaykit.replay.script import Script, ScriptMismatch
from replaykit.replay.verify import verify
from replaykit.trace.reader import read_trace

PANEL = "tests.unit.panel"


class Panel(Reactor):
    """Three ticks; each asks ``ask`` under a 50 ms deadline and reports the clock it read.
    A physical ``press`` is echoed on ``pressed``."""

    def __init__(self) -> None:
        super().__init__("main")
        self.n = 0
        self.tick = self.timer("tick", 0, msec(100))
        self.press = self.physical_action("press")
        self.out = self.output("out")
        self.pressed = self.output("pressed")
        self.reaction(
            self.on_tick,
            triggers=[self.tick],
            effects=[self.out],
            deadline=msec(50),
            handler=self.late,
        )
        self.reaction(self.on_press, triggers=[self.press], effects=[self.pressed])

    def on_tick(self) -> None:
        reply = self.call("ask", {"n": self.n}, lambda: ({"performed": self.n}, msec(1)))
        self.out.set({"n": self.n, "reply": reply, "read": self.physical_time()})
        self.n += 1
        if self.n == 3:
            self.request_stop()

    def late(self) -> None:
        self.out.set("late")
        self.n += 1
        if self.n == 3:
            self.request_stop()

    def on_press(self) -> None:
        self.pressed.set(self.press.value)


def _build(config: Mapping[str, Any], live: Any) -> Built:
    return Built(Panel(), timeout=msec(1000))


programs.register(ProgramSpec(PANEL, _build, (__name__,)))


class Outputs(Observer):
    def __init__(self) -> None:
        self.values: list[tuple[int, str, Any]] = []

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        self.values.append((tag.time, port.name, value))


def _run(script: Script) -> tuple[list[tuple[int, str, Any]], Any]:
    out = Outputs()
    _, source = script.run(PANEL, {}, observer=out)
    return out.values, source


def test_calls_by_tag_then_in_order_then_otherwise() -> None:
    script = (
        Script()
        .call("ask", "at 100", msec(5), at=msec(100))
        .call("ask", "first")
        .otherwise("ask", "rest", msec(2))
    )
    values, source = _run(script)
    outs = [v["reply"] for _, name, v in values if name == "out"]
    assert outs == ["first", "at 100", "rest"]
    assert [(k[0], name, req) for k, name, req in source.asked] == [
        (0, "ask", {"n": 0}),
        (msec(100), "ask", {"n": 1}),
        (msec(200), "ask", {"n": 2}),
    ]


def test_perform_lets_the_program_answer_and_an_unanswered_call_is_a_mismatch() -> None:
    values, _ = _run(Script().perform("ask"))
    assert [v["reply"] for _, _, v in values] == [
        {"performed": 0},
        {"performed": 1},
        {"performed": 2},
    ]
    with pytest.raises(ScriptMismatch, match="no answer for call ask") as e:
        _run(Script().call("ask", "only one"))
    assert (e.value.tag, e.value.call, e.value.exit_code) == (Tag(msec(100), 0), "ask", 1)


def test_readings_are_served_and_the_rest_inferred_from_the_durations() -> None:
    script = (
        Script()
        .otherwise("ask", "x", msec(7))
        .clock(msec(100), msec(120), reason="deadline")  # 20 ms late: within the deadline
        .clock(msec(200), msec(260))  # 60 ms late: the handler runs instead of the body
    )
    values, source = _run(script)
    reads = [v if v == "late" else v["read"] for _, name, v in values if name == "out"]
    # Tag 0: the deadline check read 0 (inferred), the call took 7 ms, the body read 7 ms.
    # Tag 100 ms: the deadline check read 120 ms (scripted); the body read 127 ms.
    assert reads == [msec(7), msec(127), "late"]
    assert [(k[0], k[3]) for k in source.inferred] == [(0, 0), (0, 2), (msec(100), 2)]


def test_a_scripted_input_the_run_never_asks_for_is_a_mismatch() -> None:
    for script, what in (
        (Script().otherwise("ask", "x").call("ask", "y", at=msec(150)), "call ask"),
        (Script().otherwise("ask", "x").clock(msec(300), msec(301)), "clock reading"),
        (Script().otherwise("ask", "x").clock(msec(100), 1, reason="check_deadline"), "clock"),
    ):
        with pytest.raises(ScriptMismatch, match="never asked for 1 scripted inputs") as e:
            _run(script)
        assert what in str(e.value.expected)


def test_a_physical_action_is_delivered_recorded_and_proven(tmp_path: Path) -> None:
    script = (
        Script(name="panel")
        .otherwise("ask", "x", msec(1))
        .physical("main.press", msec(150), {"button": "A"})
    )
    path = str(tmp_path / "panel.mcap")
    result, source = script.record(PANEL, {}, path)
    trace = read_trace(path)
    physical = [e for e in trace.entries if e.kind == "physical"]
    assert [(e.action, e.time, e.value) for e in physical] == [
        ("main.press", msec(150), {"button": "A"})
    ]
    pressed = [
        (p.record.time, p.record.value) for p in trace.ports if p.record.port == "main.pressed"
    ]
    assert pressed == [(msec(150), {"button": "A"})]
    calls = [e for e in trace.entries if e.kind == "call"]
    assert {e.source for e in calls} == {"model:panel"} and len(calls) == 3
    # No reading is scripted: the readings are the simulated clock's, and the manifest says so.
    assert trace.manifest.clock == "simulated" and len(source.inferred) == 6
    assert result.summary.final_digest == trace.final_digest
    assert verify(path).identical


def test_a_script_with_readings_records_a_real_clock(tmp_path: Path) -> None:
    path = str(tmp_path / "real.mcap")
    Script().otherwise("ask", "x").clock(0, msec(3)).record(PANEL, {}, path)
    trace = read_trace(path)
    assert trace.manifest.clock == "real"
    assert next(e.value for e in trace.entries if e.kind == "clock") == msec(3)
    assert verify(path).identical


def test_a_script_is_reusable_and_each_run_gets_a_fresh_source() -> None:
    script = Script().call("ask", "a", at=0).otherwise("ask", "b")
    first, _ = _run(script)
    second, _ = _run(script)
    assert first == second


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda s: s.clock(0, -1), "non-negative int"),
        (lambda s: s.clock(0, 1.5), "non-negative int"),
        (lambda s: s.call("ask", "x", -3), "non-negative int"),
        (lambda s: s.call("ask", "x", at=1.5), "a Tag or a time in ns"),
    ],
)
def test_bad_script_entries_are_refused(build: Any, message: str) -> None:
    with pytest.raises((ValueError, TypeError), match=message):
        build(Script())
