"""The LLM fault matrix: every way the Ollama server can fail, through a real coach run.

Each test records a short stop-sign run live, with the official-client
:class:`~replaykit.llm.OllamaBackend` talking HTTP to an :class:`~replaykit.llm.OllamaServer`
that injects one fault into every ``/api/chat``. The server's healthy parts are a policy
backend (the scenario's rules, read from the prompt's user message), so a run takes well
under a second even when every call stalls until the client's 0.3 s timeout.

For every LLM call in the trace the test checks that

- the journal's reply carries the error, with the failure kind's prefix;
- the coach fell back at that tag: LLMInference wrote the scenario's fallback answer for the
  distance and speed it asked about, or wrote nothing because the fallback would repeat the
  answer it gave last (and ``latency`` is the recorded latency);

and that ``verify`` replays the run bit-identically (under the determinism guard).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

import pytest

from replaykit.coach import PROGRAM_ID, load_scenario
from replaykit.coach.fallback import fallback_policy
from replaykit.coach.parsing import parse_reply
from replaykit.coach.policy import policy_rule
from replaykit.coach.registration import config
from replaykit.coach.scenario import Scenario
from replaykit.llm import (
    ChatRequest,
    FailureKind,
    LatencyModel,
    OllamaBackend,
    PolicyBackend,
    failure_kind,
)
from replaykit.reactor import msec
from replaykit.replay.verify import verify
from replaykit.testing.ollama_server import Fault, OllamaServer
from replaykit.trace.reader import Trace, read_trace
from replaykit.trace.recording import record

#: The stop sign, approached slowly (6 m/s: the fallback warns while 99 m or more are
#: left), with a six-tick driver and a short settle: six car states, six LLM questions.
SHORT = """\
extends = "stop_sign"

[plant]
initial_velocity = 6.0

[timing]
settle = "200 ms"

[drivers.short]
ticks = 6
script = "3x3 1x3"
"""

#: The model tag of the scenario's default model: what the coach asks the server for.
MODEL_TAG = "llama3:8b"
TIMEOUT_S = 0.3
LONG_TIMEOUT_S = 10.0
#: The server's LONG fault streams ``"blah "`` pieces: 50,000 characters = 10,000 tokens.
LONG_CHARS = 50_000
MAX_REPLY_CHARS = 16_384

LLM = "main.coach.llm.infer"
CONTROL, INSTRUCTION, LATENCY = (
    f"main.coach.llm.{p}" for p in ("control", "instruction", "latency")
)

#: fault -> (failure kind, exact prefix of the recorded error)
FAULTS: dict[Fault, tuple[FailureKind, str]] = {
    Fault.REFUSE: (FailureKind.CONNECT, "connect: ConnectError: "),
    Fault.RESET: (FailureKind.RESET, "reset: ReadError: "),
    Fault.STALL: (FailureKind.TIMEOUT, "timeout: ReadTimeout: "),
    Fault.STALL_MID: (FailureKind.TIMEOUT, "timeout: ReadTimeout: "),
    Fault.HTTP_500: (FailureKind.HTTP, "http: 500 injected fault: internal server error"),
    Fault.EMPTY: (FailureKind.EMPTY, "empty: the server replied with no text"),
    Fault.GARBAGE: (FailureKind.MALFORMED, "malformed: not JSON: "),
    Fault.NON_UTF8: (FailureKind.MALFORMED, "malformed: invalid UTF-8 in response"),
    Fault.LONG: (FailureKind.OVERLONG, f"overlong: reply exceeded {MAX_REPLY_CHARS} characters"),
    Fault.NOT_FOUND: (
        FailureKind.NOT_FOUND,
        f'not-found: model "{MODEL_TAG}" not found, try pulling it first',
    ),
}

_VALUES = re.compile(r"distance_to_stop=(?P<rd>[-\d.]+)m speed=(?P<v>[-\d.]+)m/s")


def test_every_fault_is_in_the_matrix() -> None:
    assert set(FAULTS) == set(Fault) - {Fault.NONE}


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    path = tmp_path_factory.mktemp("scenario") / "stop_sign_short.toml"
    path.write_text(SHORT)
    return load_scenario(path)


def _server_rule(scenario: Scenario) -> Any:
    """The scenario's rules for a request that came over HTTP (only the text is sent)."""
    rule = policy_rule(scenario)

    def answer(request: ChatRequest) -> str:
        m = _VALUES.search(request.user)
        assert m is not None, request.user
        values = {"rd": float(m["rd"]), "v": float(m["v"])}
        return rule(dataclasses.replace(request, values=values))

    return answer


@dataclasses.dataclass
class Run:
    """A recorded faulty run: its trace and how many chat requests the server received."""

    path: str
    trace: Trace
    requests: int
    final_digest: str


def _record(scenario: Scenario, fault: Fault, path: Path) -> Run:
    policy = PolicyBackend(_server_rule(scenario), LatencyModel.fixed(5), seed=0)
    server = OllamaServer(
        policy, models=[MODEL_TAG], fault=fault, stall_s=5.0, long_chars=LONG_CHARS
    )
    with server as url:
        # Streaming 16 k characters takes about 0.3 s on a loaded machine: the long reply
        # gets a budget it cannot run out of, so what stops it is the size cap.
        timeout = LONG_TIMEOUT_S if fault is Fault.LONG else TIMEOUT_S
        backend = OllamaBackend(host=url, timeout=timeout, max_reply_chars=MAX_REPLY_CHARS)
        try:
            result = record(
                PROGRAM_ID,
                config(scenario, "short"),
                str(path),
                live=backend,
                simulated=True,
                backend=backend.describe(),
            )
        finally:
            backend.close()
    return Run(str(path), read_trace(str(path)), len(server.requests), result.summary.final_digest)


def _llm_calls(trace: Trace) -> list[Any]:
    return [e for e in trace.entries if e.kind == "call" and e.name == "llm"]


def _llm_writes(trace: Trace) -> dict[tuple[int, int], dict[str, Any]]:
    """LLMInference's outputs, by tag."""
    out: dict[tuple[int, int], dict[str, Any]] = {}
    for p in trace.ports:
        if p.record.reaction == LLM:
            out.setdefault((p.record.time, p.record.microstep), {})[p.record.port] = p.record.value
    return out


def _latest(trace: Trace, port: str, tag: tuple[int, int]) -> Any:
    """The value ``port`` holds at ``tag`` (inputs keep their last value, as in LF)."""
    value = None
    for p in trace.ports:
        if (p.record.time, p.record.microstep) > tag:
            break
        if p.record.port == port:
            value = p.record.value
    return value


def _check_fallbacks(trace: Trace, scenario: Scenario) -> list[tuple[str, str]]:
    """Assert LLMInference answered with the fallback at every tag it ran; return what it
    said, in order."""
    calls = {(c.time, c.microstep): c for c in _llm_calls(trace)}
    writes = _llm_writes(trace)
    said: list[tuple[str, str]] = []
    last = ("", "")  # LLMInference.last_fallback before the first answer
    for tag in sorted(set(calls) | set(writes)):
        rd = _latest(trace, "main.environment.displacement", tag)
        v = _latest(trace, "main.car.velocity", tag)
        expected = fallback_policy(scenario.fallback, rd, v)
        w = writes.get(tag, {})
        call = calls.get(tag)
        if call is not None:
            assert call.request["values"] == {"rd": rd, "v": v}
            assert w[LATENCY] == call.reply["latency_ns"] == call.duration_ns
        answer = (w.get(CONTROL), w.get(INSTRUCTION))
        if answer == (None, None):
            assert call is not None, f"{tag}: nothing ran here"
            assert expected == last, f"{tag}: silent, yet the fallback {expected} is new"
        else:
            assert answer == expected, f"{tag}: {answer} is not the fallback {expected}"
            assert answer != last, f"{tag}: the fallback repeated itself"
            last = expected
            said.append(answer)
    return said


@pytest.mark.parametrize("fault", list(FAULTS), ids=[f.value for f in FAULTS])
def test_fault_is_recorded_handled_and_replayed(
    fault: Fault, scenario: Scenario, tmp_path: Path
) -> None:
    run = _record(scenario, fault, tmp_path / f"{fault.value}.mcap")
    kind, prefix = FAULTS[fault]
    calls = _llm_calls(run.trace)
    assert calls, "the coach never asked the LLM"
    for call in calls:
        error = call.reply["error"]
        assert error is not None and error.startswith(prefix), error
        assert failure_kind(error) is kind
        assert call.source == "live"
    # No retries: one HTTP request per recorded call (none reach a closed port).
    assert run.requests == (0 if fault is Fault.REFUSE else len(calls))

    first = calls[0].reply
    full = "WARNING|Stop sign ahead."  # what a healthy server would have said first
    if fault in (Fault.RESET, Fault.STALL_MID):
        # cut mid-stream: the part that arrived is kept, and is not the whole reply
        assert first["text"] and full.startswith(first["text"]) and first["text"] != full
    elif fault is Fault.LONG:
        assert len(first["text"]) == MAX_REPLY_CHARS
        assert first["text"] == ("blah " * (MAX_REPLY_CHARS // 5 + 1))[:MAX_REPLY_CHARS]
    elif fault is Fault.NON_UTF8:
        assert first["text"] == "caf"
    else:
        assert first["text"] == ""
    if fault in (Fault.STALL, Fault.STALL_MID):
        assert all(c.duration_ns >= TIMEOUT_S * 1e9 for c in calls)

    said = _check_fallbacks(run.trace, scenario)
    # The first fallback warns (99.4 m left at 6.2 m/s); the sign soon falls under 99 m.
    assert said[0] == ("WARNING", "Stop sign ahead.")
    assert said[-1] == ("NONE", "")

    report = verify(run.path)
    assert report.identical, report.to_json()
    assert report.final_digest == run.final_digest


def test_healthy_server_is_answered_not_fallen_back(scenario: Scenario, tmp_path: Path) -> None:
    """The control: without a fault every call succeeds and its reply is what is said."""
    run = _record(scenario, Fault.NONE, tmp_path / "none.mcap")
    calls = _llm_calls(run.trace)
    assert len(calls) == run.requests == 6
    writes = _llm_writes(run.trace)
    for call in calls:
        assert call.reply["error"] is None
        token, message = parse_reply(call.reply["text"], scenario.parsing)
        w = writes[(call.time, call.microstep)]
        assert (w[CONTROL], w[INSTRUCTION]) == (token, message)
    assert calls[0].reply["text"] == "WARNING|Stop sign ahead."
    assert calls[0].time == msec(500)  # the first car state: after the driver's 500 ms
    assert verify(run.path).identical
