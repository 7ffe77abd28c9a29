"""The policy backend: a labelled model of an LLM, deterministic per seed."""

from __future__ import annotations

import time
from collections.abc import Callable

from replaykit.llm import (
    COLD_START_MS,
    LATENCY_MODELS,
    ChatRequest,
    FailureKind,
    LatencyModel,
    PolicyBackend,
    failure_kind,
)
from replaykit.llm.policy import split_tokens


def stop_rule(request: ChatRequest) -> str:
    rd, v = request.values["rd"], request.values["v"]
    return "ACTUATE|Brake: the stop sign is close." if rd <= 25 and v > 2.5 else "NONE|"


def _run(seed: int, make_request: Callable[..., ChatRequest], n: int = 20) -> list[object]:
    backend = PolicyBackend(stop_rule, LATENCY_MODELS["llama3-8b"], seed)
    return [backend.complete(make_request()).to_json() for _ in range(n)]


def test_deterministic_per_seed(make_request: Callable[..., ChatRequest]) -> None:
    assert _run(3, make_request) == _run(3, make_request)
    assert _run(3, make_request) != _run(4, make_request)


def test_reply_text_tokens_and_latency(make_request: Callable[..., ChatRequest]) -> None:
    backend = PolicyBackend(stop_rule, LATENCY_MODELS["llama3.2-1b"], seed=0)
    reply = backend.complete(make_request())
    assert reply.ok and reply.text == "ACTUATE|Brake: the stop sign is close."
    assert [t.text for t in reply.tokens] == split_tokens(reply.text)
    assert "".join(t.text for t in reply.tokens) == reply.text
    offsets = [t.offset_ns for t in reply.tokens]
    assert offsets == sorted(offsets) and offsets[-1] == reply.latency_ns
    assert 130_300_000 <= reply.latency_ns <= 185_400_000
    far = backend.complete(make_request(values={"rd": 80.0, "v": 10.0}))
    assert far.text == "NONE|" and [t.text for t in far.tokens] == ["NONE|"]


def test_labelled_as_a_model_not_an_llm() -> None:
    info = PolicyBackend(stop_rule, LatencyModel.fixed(10), seed=5).describe()
    assert info["kind"] == "policy"
    assert "not an LLM" in info["note"]
    assert info["rule"] == "stop_rule" and info["seed"] == 5
    assert info["latency"]["name"] == "fixed:10"


def test_cold_start_and_realtime(make_request: Callable[..., ChatRequest]) -> None:
    cold = PolicyBackend(stop_rule, LATENCY_MODELS["llama3-8b"], seed=0, cold_start=True)
    assert cold.complete(make_request()).latency_ns == round(COLD_START_MS * 1e6)
    warm = PolicyBackend(stop_rule, LATENCY_MODELS["llama3-8b"], seed=0)
    # the cold call does not consume a draw: later calls match a warm backend's sequence
    assert cold.complete(make_request()).latency_ns == warm.complete(make_request()).latency_ns
    live = PolicyBackend(stop_rule, LatencyModel.fixed(30), seed=0, realtime=True)
    start = time.perf_counter()
    live.complete(make_request())
    assert time.perf_counter() - start >= 0.03


def test_failing_rule_is_an_error_reply(make_request: Callable[..., ChatRequest]) -> None:
    def broken(_req: ChatRequest) -> str:
        raise KeyError("missing")

    reply = PolicyBackend(broken, LatencyModel.fixed(10), seed=0).complete(make_request())
    assert failure_kind(reply.error) is FailureKind.BACKEND
    assert reply.error == "backend: rule raised KeyError: 'missing'"
    assert reply.latency_ns == 10_000_000
