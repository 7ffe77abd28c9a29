"""The Ollama backend and the Ollama-compatible server, driven by the official client."""

from __future__ import annotations

import threading
from collections.abc import Callable
from importlib import metadata
from typing import Any

import httpx
import ollama
import pytest

from replaykit.llm import (
    BackendUnavailableError,
    ChatRequest,
    EmbeddedBackend,
    FailureKind,
    LatencyModel,
    OllamaBackend,
    PolicyBackend,
    Reply,
    failure_kind,
)
from replaykit.llm.ollama import DEFAULT_HOST, classify, client_version
from replaykit.testing.ollama_server import OllamaServer

MODEL = "smollm2:135m"


def _policy(text: str = "WARNING|Slow down to 8 m/s.") -> PolicyBackend:
    return PolicyBackend(lambda _req: text, LatencyModel.fixed(20), seed=0)


@pytest.mark.embedded
@pytest.mark.parametrize("stream", [True, False], ids=["stream", "whole"])
def test_ollama_through_server_matches_embedded(
    embedded_server: str,
    reference_reply: Reply,
    make_request: Callable[..., ChatRequest],
    stream: bool,
) -> None:
    backend = OllamaBackend(host=embedded_server, stream=stream)
    try:
        reply = backend.complete(make_request())
    finally:
        backend.close()
    assert reply.ok, reply.error
    assert reply.text == reference_reply.text
    if stream:
        assert [t.text for t in reply.tokens] == [t.text for t in reference_reply.tokens]
        offsets = [t.offset_ns for t in reply.tokens]
        assert offsets == sorted(offsets) and offsets[-1] <= reply.latency_ns
    else:
        assert len(reply.tokens) == 1 and reply.tokens[0].offset_ns <= reply.latency_ns


def test_request_carries_messages_and_options(make_request: Callable[..., ChatRequest]) -> None:
    server = OllamaServer(_policy(), models=[MODEL])
    with server as url:
        reply = OllamaBackend(host=url).complete(make_request(temperature=0.0, seed=7))
    assert reply.ok
    body = server.requests[-1]
    assert body["model"] == MODEL and body["stream"] is True
    assert [m["role"] for m in body["messages"]] == ["system", "user"]
    assert body["messages"][1]["content"] == "distance_to_stop=20.00m speed=9.50m/s"
    assert body["options"] == {"temperature": 0.0, "num_predict": 30, "seed": 7}


def test_policy_backed_server_streams_word_tokens(make_request: Callable[..., ChatRequest]) -> None:
    with OllamaServer(_policy(), models=[MODEL]) as url:
        reply = OllamaBackend(host=url).complete(make_request())
    assert reply.text == "WARNING|Slow down to 8 m/s."
    assert [t.text for t in reply.tokens] == ["WARNING|", "Slow", " down", " to", " 8", " m/s."]


def test_tags_and_version_with_the_official_client() -> None:
    with OllamaServer(_policy(), models=[MODEL, "llama3.2:1b"], version="9.9.9") as url:
        client = ollama.Client(host=url)
        names = [m.model for m in client.list().models]
        # ollama 0.6.5 has no version() call: /api/version is a plain GET
        raw = httpx.get(url + "/api/version").json()
        backend = OllamaBackend(host=url)
        assert backend.list_models() == names
        assert backend.version() == "9.9.9"
        root = httpx.get(url + "/")
        client.close()
        backend.close()
    assert names == [MODEL, "llama3.2:1b"]
    assert raw == {"version": "9.9.9"}
    assert root.text == "Ollama is running"
    assert not hasattr(ollama.Client, "version")


def test_unknown_model_is_not_found(make_request: Callable[..., ChatRequest]) -> None:
    with OllamaServer(_policy(), models=[MODEL]) as url:
        reply = OllamaBackend(host=url).complete(make_request(model="llama3:70b"))
    assert reply.error == 'not-found: model "llama3:70b" not found, try pulling it first'


def test_backend_model_overrides_request_model(make_request: Callable[..., ChatRequest]) -> None:
    server = OllamaServer(_policy(), models=["pinned"])
    with server as url:
        reply = OllamaBackend(model="pinned", host=url).complete(make_request())
    assert reply.ok and server.requests[-1]["model"] == "pinned"


def test_generation_failure_inside_the_stream_is_a_server_error(
    make_request: Callable[..., ChatRequest],
) -> None:
    def broken(_req: ChatRequest) -> str:
        raise RuntimeError("boom")

    failing = PolicyBackend(broken, LatencyModel.fixed(1), seed=0)
    with OllamaServer(failing, models=[MODEL]) as url:
        streamed = OllamaBackend(host=url).complete(make_request())
        whole = OllamaBackend(host=url, stream=False).complete(make_request())
    assert streamed.error == "server: RuntimeError: backend: rule raised RuntimeError: boom"
    assert whole.error == "http: 500 RuntimeError: backend: rule raised RuntimeError: boom"


def test_bad_request_bodies_get_400() -> None:
    system_only = {"model": MODEL, "messages": [{"role": "system", "content": "hi"}]}
    with OllamaServer(_policy()) as url:
        not_json = httpx.post(url + "/api/chat", content=b"{nope")
        no_user = httpx.post(url + "/api/chat", json=system_only)
        no_model = httpx.post(url + "/api/chat", json={"messages": []})
        not_a_list = httpx.post(url + "/api/chat", json={"model": MODEL, "messages": {}})
        bad_keep = httpx.post(url + "/api/chat", json={"model": MODEL, "keep_alive": "soon"})
        unknown = httpx.post(url + "/api/generate", json={})
    assert not_json.status_code == 400 and "error" in not_json.json()
    assert no_user.json() == {"error": "a user message is required"}
    assert no_model.status_code == 400 and no_model.json() == {"error": "model is required"}
    assert not_a_list.json() == {"error": "messages must be a list of objects"}
    assert bad_keep.json() == {"error": 'time: invalid duration "soon"'}
    assert unknown.status_code == 404


def test_host_comes_from_argument_then_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OLLAMA_HOST", raising=False)
    assert OllamaBackend().host == DEFAULT_HOST == "http://127.0.0.1:11434"
    monkeypatch.setenv("OLLAMA_HOST", "http://127.0.0.1:5999")
    assert OllamaBackend().host == "http://127.0.0.1:5999"
    assert OllamaBackend(host="http://127.0.0.1:6000").host == "http://127.0.0.1:6000"


def test_describe() -> None:
    info = OllamaBackend(model="llama3.2:1b", host="http://127.0.0.1:1").describe()
    assert info["kind"] == "ollama"
    assert info["host"] == "http://127.0.0.1:1"
    assert info["model"] == "llama3.2:1b"
    assert info["client_version"] == client_version() == metadata.version("ollama")
    assert set(info["options"]) >= {"timeout_s", "stream", "max_reply_chars"}


def test_version_of_a_dead_server_is_none() -> None:
    with OllamaServer(_policy(), fault="refuse") as url:
        assert OllamaBackend(host=url).version() is None


def test_server_shuts_down_cleanly_with_open_connections(
    make_request: Callable[..., ChatRequest],
) -> None:
    before = set(threading.enumerate())
    server = OllamaServer(_policy(), models=[MODEL])
    url = server.start()
    backend = OllamaBackend(host=url)  # keeps its keep-alive connection open
    assert backend.complete(make_request()).ok
    server.close()
    assert set(threading.enumerate()) <= before  # every thread it started is joined
    backend.close()
    assert failure_kind(OllamaBackend(host=url, timeout=1).complete(make_request()).error) in (
        FailureKind.CONNECT,
        FailureKind.RESET,
    )


@pytest.mark.embedded
def test_server_owns_a_default_embedded_backend() -> None:
    try:
        server = OllamaServer()
    except BackendUnavailableError as exc:
        pytest.skip(str(exc))
    assert isinstance(server.backend, EmbeddedBackend)
    server.close()  # never started: closing is still fine


@pytest.mark.parametrize(
    ("exc", "expected"),
    [
        (ollama.ResponseError('{"error": "no such model"}', 404), "not-found: no such model"),
        (ollama.ResponseError("overloaded", 503), "http: 503 overloaded"),
        (ollama.ResponseError("oom"), "server: oom"),
        (httpx.ReadTimeout("timed out"), "timeout: ReadTimeout: timed out"),
        (httpx.ConnectError("refused"), "connect: ConnectError: refused"),
        (ConnectionError("Failed to connect"), "connect: ConnectionError: Failed to connect"),
        (ConnectionRefusedError(111, "refused"), "connect: ConnectionRefusedError: "),
        (ConnectionResetError(104, "reset"), "reset: ConnectionResetError: "),
        (httpx.RemoteProtocolError("incomplete chunked read"), "reset: RemoteProtocolError: "),
        (httpx.UnsupportedProtocol("no scheme"), "connect: UnsupportedProtocol: no scheme"),
        (httpx.DecodingError("bad gzip"), "malformed: DecodingError: bad gzip"),
        (
            UnicodeDecodeError("utf-8", b"\xff", 0, 1, "bad"),
            "malformed: invalid UTF-8 in response: bad",
        ),
        (TypeError("ChatResponse() argument after ** must be a mapping"), "malformed: TypeError: "),
        (RuntimeError("surprise"), "backend: RuntimeError: surprise"),
    ],
)
def test_classify(exc: BaseException, expected: str) -> None:
    assert classify(exc).startswith(expected)


def test_malformed_json_record_is_malformed(make_request: Callable[..., ChatRequest]) -> None:
    # valid JSON, but not a chat record: pydantic rejects it
    class Odd(OllamaServer):
        def record(self, model: str, content: str, **kw: Any) -> bytes:
            return b'{"message": 5, "done": true}\n'

    with Odd(_policy()) as url:
        reply = OllamaBackend(host=url).complete(make_request())
    assert reply.error is not None and reply.error.startswith("malformed: ValidationError: ")
