"""replay explain agrees with an independent recomputation from the raw trace records."""

from __future__ import annotations

import json
from typing import Any

from replaykit.reactor import Tag
from replaykit.replay.explain import explain
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult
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


def test_every_miss_names_the_call_that_mattered(stop_trace: RunResult) -> None:
    raw = _raw(stop_trace.path)
    # Independent recomputation: an LLM execution starts at its start clock reading and ends
    # at its mid-reaction reading (or, if the handler ran instead of the body, at its start).
    # For each call, replay the whole schedule with that call taking no time (every other
    # delay as recorded): how much earlier does each later execution start?
    reads = {
        (c["time"], c["reason"]): c["value"] for c in raw["/journal/clock"] if c["reaction"] == LLM
    }
    latency = {c["time"]: c["duration_ns"] for c in raw["/journal/call"] if c["name"] == "llm"}
    tags = sorted(t for t, reason in reads if reason == "deadline")
    start = {t: reads[(t, "deadline")] for t in tags}
    end = {t: reads.get((t, "check_deadline"), start[t]) for t in tags}
    other = {t: max(0, start[t] - max(t, end[tags[k - 1]] if k else t)) for k, t in enumerate(tags)}

    def starts_without(call: int) -> dict[int, int]:
        out, prev_end = {}, None
        for t in tags:
            s = max(t, prev_end if prev_end is not None else t) + other[t]
            out[t] = s
            prev_end = s + (end[t] - start[t]) - (latency[t] if t == call else 0)
        return out

    gains = {c: starts_without(c) for c in latency}

    def mattered(t: int) -> int | None:
        shares = {c: start[t] - gains[c][t] for c in latency if c < t}
        best = max(shares.items(), key=lambda kv: (kv[1], kv[0]), default=(None, 0))
        return best[0] if best[1] > 0 else None

    ex = explain(read_trace(stop_trace.path))
    start_misses = [m for m in ex.misses if m.where == "start"]
    assert start_misses, "the 8B latency model at a 250 ms deadline must cascade"
    for m in start_misses:
        assert m.origin is not None, m.tag
        assert m.origin.tag[0] == mattered(m.tag[0])
        assert m.tag in m.cascade
        assert f"cascade mostly from the call at {Tag(*m.origin.tag)}" in m.cause
    cascade: dict[int, int] = {}
    for t in tags:
        c = mattered(t)
        if c is not None:
            cascade[c] = cascade.get(c, 0) + 1
    s = ex.summary()
    assert s["longest_cascade"] == max(cascade.values())
    assert s["longest_cascade_origin"][0] in {
        c for c, n in cascade.items() if n == max(cascade.values())
    }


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
