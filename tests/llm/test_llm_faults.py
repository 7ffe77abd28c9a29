"""Every fault of the test server becomes a Reply with an error, never an exception."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import pytest

from replaykit.llm import (
    ChatRequest,
    FailureKind,
    LatencyModel,
    OllamaBackend,
    PolicyBackend,
    failure_kind,
)
from replaykit.testing.ollama_server import Fault, OllamaServer

TEXT = "ACTUATE|Brake now, the stop sign is 20 m ahead."
TIMEOUT_S = 0.3
MAX_CHARS = 1000

# fault -> (error prefix when streaming, error prefix for a whole reply, partial text kept?)
EXPECTED: dict[Fault, tuple[str, str, bool]] = {
    Fault.REFUSE: ("connect: ConnectError: ", "connect: ConnectionError: ", False),
    Fault.STALL: ("timeout: ReadTimeout: ", "timeout: ReadTimeout: ", False),
    Fault.STALL_MID: ("timeout: ReadTimeout: ", "timeout: ReadTimeout: ", True),
    Fault.HTTP_500: ("http: 500 injected fault", "http: 500 injected fault", False),
    Fault.GARBAGE: ("malformed: not JSON: ", "malformed: not JSON: ", False),
    Fault.RESET: ("reset: ReadError: ", "reset: ReadError: ", True),
    Fault.EMPTY: ("empty: ", "empty: ", False),
    Fault.NON_UTF8: ("malformed: invalid UTF-8", "malformed: invalid UTF-8", False),
    Fault.NOT_FOUND: (
        'not-found: model "smollm2:135m" not found',
        'not-found: model "smollm2',
        False,
    ),
    Fault.LONG: (
        "overlong: reply exceeded 1000 characters",
        "overlong: reply exceeded 1000",
        False,
    ),
}


def test_every_fault_is_covered() -> None:
    assert set(EXPECTED) == set(Fault) - {Fault.NONE}


@pytest.fixture(scope="module")
def policy() -> PolicyBackend:
    return PolicyBackend(lambda _req: TEXT, LatencyModel.fixed(5), seed=0)


@pytest.mark.parametrize("stream", [True, False], ids=["stream", "whole"])
@pytest.mark.parametrize("fault", list(EXPECTED), ids=[f.value for f in EXPECTED])
def test_fault_becomes_an_error_reply(
    fault: Fault, stream: bool, policy: PolicyBackend, make_request: Callable[..., ChatRequest]
) -> None:
    before = set(threading.enumerate())
    server = OllamaServer(policy, fault=fault, stall_s=30.0)
    with server as url:
        backend = OllamaBackend(
            host=url, timeout=TIMEOUT_S, stream=stream, max_reply_chars=MAX_CHARS
        )
        reply = backend.complete(make_request())  # must not raise
        backend.close()
        closing = time.perf_counter()
    assert time.perf_counter() - closing < 2.0  # a stalled handler does not hold close()
    assert set(threading.enumerate()) <= before  # every thread it started is joined

    stream_prefix, whole_prefix, keeps_partial = EXPECTED[fault]
    prefix = stream_prefix if stream else whole_prefix
    assert reply.error is not None and reply.error.startswith(prefix), reply.error
    assert "\n" not in reply.error
    assert failure_kind(reply.error) is not None
    assert "".join(t.text for t in reply.tokens) == reply.text
    assert reply.latency_ns > 0
    if fault is Fault.LONG:
        assert len(reply.text) == MAX_CHARS
    elif stream and keeps_partial:
        assert reply.text and TEXT.startswith(reply.text) and reply.text != TEXT
    elif fault is Fault.NON_UTF8 and stream:
        assert reply.text == "caf"  # what arrived before the bad bytes
    else:
        assert reply.text == ""
    if fault in (Fault.STALL, Fault.STALL_MID):
        assert reply.latency_ns < 5 * TIMEOUT_S * 1e9


def test_trickling_server_hits_the_whole_call_budget(
    make_request: Callable[..., ChatRequest],
) -> None:
    # each token comes within the read timeout, but the whole reply takes too long
    slow = PolicyBackend(lambda _req: "WARNING|" + "slow " * 20, LatencyModel.fixed(2000), seed=0)
    with OllamaServer(slow) as url:
        reply = OllamaBackend(host=url, timeout=0.5).complete(make_request())
    assert reply.error == "timeout: reply not complete after 0.5 s"
    assert reply.text.startswith("WARNING|")
    assert failure_kind(reply.error) is FailureKind.TIMEOUT


def test_fault_can_change_while_running(
    policy: PolicyBackend, make_request: Callable[..., ChatRequest]
) -> None:
    server = OllamaServer(policy)
    with server as url:
        backend = OllamaBackend(host=url, timeout=TIMEOUT_S)
        assert backend.complete(make_request()).text == TEXT
        server.fault = Fault.HTTP_500
        assert failure_kind(backend.complete(make_request()).error) is FailureKind.HTTP
        server.fault = "none"
        assert backend.complete(make_request()).ok
        with pytest.raises(ValueError, match="refuse"):
            server.fault = Fault.REFUSE
        backend.close()
