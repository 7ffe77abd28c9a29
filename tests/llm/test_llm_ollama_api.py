"""The test server answers the official ``ollama`` client as Ollama does, over real HTTP.

The shapes are Ollama's (``server/routes.go`` and ``api/types.go`` of ollama/ollama): an
empty ``messages`` list loads the model (``done_reason: "load"``, or ``"unload"`` with
``keep_alive: 0``) and carries no metrics; ``/api/show``, ``/api/ps``, ``/api/tags`` and
``HEAD /`` (the CLI's heartbeat) answer what the client's models parse.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from datetime import UTC, datetime

import httpx
import ollama
import pytest

from replaykit.llm import ChatRequest, EmbeddedBackend, LatencyModel, OllamaBackend, PolicyBackend
from replaykit.replay.attribution import COLD_START_NS, server_notes
from replaykit.testing.ollama_server import SERVER_VERSION, OllamaServer, keep_alive_seconds

MODEL = "smollm2:135m"


def _policy(text: str = "WARNING|Slow down to 8 m/s.") -> PolicyBackend:
    return PolicyBackend(lambda _req: text, LatencyModel.fixed(20), seed=0)


def _description_digest(backend: PolicyBackend) -> str:
    return hashlib.sha256(
        json.dumps(backend.describe(), sort_keys=True, default=str).encode()
    ).hexdigest()


def test_empty_messages_load_and_unload_the_model() -> None:
    server = OllamaServer(_policy(), models=[MODEL])
    with server as url:
        client = ollama.Client(host=url)
        before = client.ps().models
        loaded = client.chat(model=MODEL, messages=[])
        during = client.ps().models
        unloaded = client.chat(model=MODEL, messages=[], keep_alive=0)
        after = client.ps().models
        with pytest.raises(ollama.ResponseError) as missing:
            client.chat(model="nope", messages=[])
        client.close()
    assert loaded.done is True and loaded.done_reason == "load"
    assert loaded.message.role == "assistant" and loaded.message.content == ""
    # Ollama's load answer has no metrics at all.
    assert [loaded.total_duration, loaded.load_duration, loaded.eval_count] == [None] * 3
    assert unloaded.done_reason == "unload"
    assert before == [] and after == []
    assert [m.model for m in during] == [MODEL]
    assert missing.value.status_code == 404
    # every body was logged, the load requests too
    assert [b.get("messages") for b in server.requests] == [[], [], []]


def test_load_request_streams_as_one_plain_record() -> None:
    with OllamaServer(_policy(), models=[MODEL]) as url:
        records = list(ollama.Client(host=url).chat(model=MODEL, messages=[], stream=True))
        raw = httpx.post(url + "/api/chat", json={"model": MODEL})  # messages absent: load too
    assert [r.done_reason for r in records] == ["load"]
    assert raw.headers["content-type"].startswith("application/json")
    assert set(raw.json()) == {"model", "created_at", "message", "done", "done_reason"}


def test_ps_lists_the_model_a_chat_used_with_its_digest(
    make_request: Callable[..., ChatRequest],
) -> None:
    backend = _policy()
    with OllamaServer(backend, models=[MODEL, "other:1b"]) as url:
        client = ollama.Client(host=url)
        assert client.ps().models == []
        assert OllamaBackend(host=url).complete(make_request()).ok
        running = client.ps().models
        tags = client.list().models
        client.close()
    assert [m.model for m in running] == [MODEL]
    digest = _description_digest(backend)
    assert running[0].digest == digest and {m.digest for m in tags} == {digest}
    expires = running[0].expires_at
    assert expires is not None and expires > datetime.now(UTC)


def test_keep_alive_forever_and_in_go_durations() -> None:
    assert keep_alive_seconds(None) == 300.0
    assert keep_alive_seconds(30) == 30.0
    assert keep_alive_seconds("1h30m") == 5400.0
    assert keep_alive_seconds("250ms") == 0.25
    assert keep_alive_seconds("0") == 0.0
    assert keep_alive_seconds(-1) is None and keep_alive_seconds("-1m") is None
    for bad in ("soon", "5 m", "m", True, [1]):
        with pytest.raises(ValueError):
            keep_alive_seconds(bad)  # type: ignore[arg-type]
    with OllamaServer(_policy(), models=[MODEL]) as url:
        client = ollama.Client(host=url)
        client.chat(model=MODEL, messages=[], keep_alive=-1)
        (entry,) = client.ps().models
        client.close()
    assert entry.expires_at is not None and entry.expires_at.year == 2318


def test_show_answers_the_official_client() -> None:
    backend = _policy()
    with OllamaServer(backend, models=[MODEL, "tiny"]) as url:
        client = ollama.Client(host=url)
        shown = client.show(MODEL)
        latest = client.show("tiny:latest")  # "tiny" and "tiny:latest" are one model
        with pytest.raises(ollama.ResponseError) as missing:
            client.show("llama3:70b")
        client.close()
    assert shown.details is not None and shown.details.format == "gguf"
    assert shown.capabilities == ["completion"]
    assert shown.modelinfo == {
        "general.architecture": "policy",
        "general.file_sha256": _description_digest(backend),
    }
    assert latest == shown
    assert missing.value.status_code == 404


def test_head_root_is_the_heartbeat() -> None:
    with OllamaServer(_policy()) as url:
        head = httpx.head(url + "/")
        get = httpx.get(url + "/")
        other = httpx.head(url + "/nothing")
    assert head.status_code == 200 and head.content == b""
    assert head.headers["content-length"] == str(len(get.content)) == "17"
    assert get.text == "Ollama is running"
    assert other.status_code == 404


def test_version_is_the_servers() -> None:
    with OllamaServer(_policy()) as url:
        assert OllamaBackend(host=url).version() == SERVER_VERSION


def test_policy_backed_server_reports_only_what_it_measured(
    make_request: Callable[..., ChatRequest],
) -> None:
    with OllamaServer(_policy(), models=[MODEL]) as url:
        reply = OllamaBackend(host=url).complete(make_request())
    stats = reply.server
    assert stats is not None and stats.done_reason == "stop"
    # six word pieces were sent; prompt evaluation and eval time are not this server's to know
    assert stats.eval_count == 6
    assert stats.prompt_eval_count is None and stats.prompt_eval_duration is None
    assert stats.eval_duration is None
    assert stats.total_duration is not None and stats.load_duration is not None
    assert 0 < stats.load_duration <= stats.total_duration


@pytest.mark.embedded
def test_embedded_server_reports_llama_cpp_timings(
    embedded_server: str, embedded: EmbeddedBackend, make_request: Callable[..., ChatRequest]
) -> None:
    backend = OllamaBackend(host=embedded_server)
    try:
        cut = backend.complete(make_request(num_predict=5))
        again = backend.complete(make_request(num_predict=5))
        whole = OllamaBackend(host=embedded_server, stream=False).complete(
            make_request(num_predict=5)
        )
        free = backend.complete(make_request(num_predict=200))
    finally:
        backend.close()
    for reply in (cut, again, whole, free):
        s = reply.server
        assert reply.ok and s is not None
        assert None not in (
            s.total_duration,
            s.load_duration,
            s.prompt_eval_count,
            s.prompt_eval_duration,
            s.eval_count,
            s.eval_duration,
            s.done_reason,
        )
        assert s.prompt_eval_duration + s.eval_duration + s.load_duration <= s.total_duration  # type: ignore[operator]
    # cut at num_predict: llama.cpp's finish reason and token count say so
    for reply in (cut, again, whole):
        assert reply.server is not None and reply.server.truncated
        assert (reply.server.done_reason, reply.server.eval_count) == ("length", 5)
    # the same prompt is the same number of tokens every time (the KV cache is reset)
    prompt = {r.server.prompt_eval_count for r in (cut, again, whole, free)}  # type: ignore[union-attr]
    assert len(prompt) == 1 and prompt.pop() > 20  # type: ignore[operator]
    # left to itself the model stops: fewer tokens than allowed, not cut
    assert free.server is not None and free.server.done_reason == "stop"
    assert free.server.eval_count is not None and free.server.eval_count < 200
    assert not free.server.truncated


@pytest.mark.embedded
def test_a_cold_start_shows_in_load_duration(make_request: Callable[..., ChatRequest]) -> None:
    cold = EmbeddedBackend()  # not loaded: the first chat loads it
    with OllamaServer(cold, models=[MODEL]) as url:
        backend = OllamaBackend(host=url)
        first = backend.complete(make_request(num_predict=2))
        second = backend.complete(make_request(num_predict=2))
        backend.close()
    cold.close()
    assert first.server is not None and second.server is not None
    assert first.server.load_duration is not None and second.server.load_duration is not None
    # loading a model file takes tens of milliseconds at least; finding it loaded does not
    assert first.server.load_duration > 20_000_000 > second.server.load_duration
    # and what explain says of such a call, when loading took that long
    if first.server.load_duration >= COLD_START_NS:
        (note,) = [n for n in server_notes(first.to_json()) if n.startswith("cold start")]
        assert note.endswith(" loading the model")
    assert not [n for n in server_notes(second.to_json()) if n.startswith("cold start")]
