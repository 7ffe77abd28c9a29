"""replay explain agrees with an independent recomputation from the raw trace records."""

from __future__ import annotations

import json
from typing import Any

from replaykit.replay.explain import explain
from replaykit.replay.session import RunResult
from replaykit.trace.reader import read_trace
from tests.support.mcaptools import raw_messages

LLM = "main.coach.llm.infer"


def _raw(path: str) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for topic, msg, _ in raw_messages(path):
        out.setdefault(topic, []).append(json.loads(msg.data))
    return out


def test_misses_and_lags_match_raw_clock_readings(stop_trace: RunResult) -> None:
    raw = _raw(stop_trace.path)
    ex = explain(read_trace(stop_trace.path))
    reads = {
        (c["time"], c["reason"]): c["value"] for c in raw["/journal/clock"] if c["reaction"] == LLM
    }
    events = raw["/events/deadline"]
    assert len(ex.misses) == len(events) == stop_trace.summary.deadline_misses
    for miss, ev in zip(ex.misses, events, strict=True):
        reason = "deadline" if ev["where"] == "start" else "check_deadline"
        assert miss.tag == (ev["time"], ev["microstep"])
        assert miss.lag_ns == reads[(ev["time"], reason)] - ev["time"] == ev["lag_ns"]
        assert miss.where == ev["where"]
        assert miss.deadline_ns == 250_000_000


def test_every_cascade_names_its_originating_call(stop_trace: RunResult) -> None:
    raw = _raw(stop_trace.path)
    # Independent recomputation: an LLM execution ends at its mid-reaction clock reading (or,
    # if the handler ran instead of the body, at its start reading); the next execution
    # started late because of it if that end is after its tag; follow the chain back.
    start = {
        c["time"]: c["value"]
        for c in raw["/journal/clock"]
        if c["reaction"] == LLM and c["reason"] == "deadline"
    }
    check = {
        c["time"]: c["value"]
        for c in raw["/journal/clock"]
        if c["reaction"] == LLM and c["reason"] == "check_deadline"
    }
    origin: dict[int, int] = {}
    prev: tuple[int, int] | None = None
    for t in sorted(start):
        end = check.get(t, start[t])
        if prev is not None and prev[1] > t:
            origin[t] = origin.get(prev[0], prev[0])
        prev = (t, end)
    ex = explain(read_trace(stop_trace.path))
    start_misses = [m for m in ex.misses if m.where == "start"]
    assert start_misses, "the 8B latency model at a 250 ms deadline must cascade"
    for m in start_misses:
        assert m.origin is not None, m.tag
        assert m.origin.tag[0] == origin[m.tag[0]]
        assert m.tag in m.cascade
        from replaykit.reactor import Tag

        assert f"cascade from the call at {Tag(*m.origin.tag)}" in m.cause
    s = ex.summary()
    longest = max(len([t for t, o in origin.items() if o == k]) for k in set(origin.values()))
    assert s["longest_cascade"] == longest


def test_slack_and_percentiles(stop_trace: RunResult) -> None:
    raw = _raw(stop_trace.path)
    calls = [c for c in raw["/journal/call"] if c["name"] == "llm"]
    lat = sorted(c["duration_ns"] for c in calls)
    ex = explain(read_trace(stop_trace.path))
    s = ex.summary()
    assert s["calls"] == len(calls)
    assert s["latency_ns"]["min"] == lat[0] and s["latency_ns"]["max"] == lat[-1]
    assert s["latency_ns"]["p50"] == lat[round(0.5 * (len(lat) - 1))]
    checks = {
        c["time"]: c["lag_ns"]
        for c in raw["/journal/clock"]
        if c["reaction"] == LLM and c["reason"] == "check_deadline"
    }
    assert s["min_slack_ns"] == 250_000_000 - max(checks.values())
    for call in ex.calls:
        assert call.slack_ns == 250_000_000 - checks[call.tag[0]]


def test_handler_outputs_and_on_time_body(stop_trace: RunResult) -> None:
    ex = explain(read_trace(stop_trace.path))
    checked = [m for m in ex.misses if m.where == "check"]
    assert checked
    for m in checked:
        ports = [p for p, _ in m.body_outputs]
        assert ports == [
            "main.coach.llm.latency",
            "main.coach.llm.control",
            "main.coach.llm.instruction",
        ], m.tag
        assert m.call is not None and m.call.name == "llm"
        assert m.cause.startswith("call llm took ")
    assert all("main.coach.planner" in m.modes for m in ex.misses)
