"""The Ollama backend: a model served by Ollama, through the official ``ollama`` client.

Each call sends the system and user messages with ``temperature``, ``num_predict`` and
``seed`` and (by default) streams the reply, recording when each chunk arrived, in ns after
the request was sent; the latency is the time to the end of the stream. The server's own
report from its final record (``done_reason``, ``eval_count``, ``eval_duration``,
``prompt_eval_count``, ``prompt_eval_duration``, ``load_duration``, ``total_duration``)
is kept in the reply as :class:`~replaykit.llm.protocol.ServerStats`, so a reply cut at
``num_predict`` (``done_reason: "length"``) or a cold start (a long ``load_duration``) is
in the journal.

Before a run, :meth:`OllamaBackend.warm` loads the model (an empty chat, as Ollama's docs
prescribe) so the first call is not a cold start, and asks the server for its version and
the model's digest, which :meth:`OllamaBackend.describe` then puts in the manifest.

A failed call never raises. Refused connections, timeouts, HTTP errors, garbage or
non-UTF-8 bodies, streams cut before their ``done`` record, empty and over-long replies all
come back as ``Reply(text=<what arrived>, error="<kind>: <detail>")`` (see
:mod:`replaykit.llm.errors`), because a failed call is an input the program must handle and
the journal must record.
"""

from __future__ import annotations

import json
import os
import time
import urllib.parse
from importlib import metadata
from typing import Any

import httpx
import ollama

from .errors import FailureKind, failure
from .protocol import STAT_FIELDS, ChatRequest, Reply, ServerStats, Token

#: Where Ollama listens unless told otherwise (an argument or ``OLLAMA_HOST``).
DEFAULT_HOST = "http://127.0.0.1:11434"

#: Default seconds for the client's connect/read timeouts and the whole-call budget.
DEFAULT_TIMEOUT_S = 30.0

#: Default cap on reply size; a reply of num_predict=30 tokens is a few hundred characters.
DEFAULT_MAX_REPLY_CHARS = 16_384

# httpx decodes a stream with errors="replace"; a replacement character in the content is
# how invalid UTF-8 from the server shows up.
_REPLACEMENT = "\ufffd"


def client_version() -> str:
    """The installed ``ollama`` client's version."""
    try:
        return metadata.version("ollama")
    except metadata.PackageNotFoundError:
        return "unknown"


def classify(exc: BaseException) -> str:
    """The one-line reply error for an exception raised while talking to Ollama."""
    if isinstance(exc, ollama.ResponseError):
        if exc.status_code == 404:
            return failure(FailureKind.NOT_FOUND, exc.error)
        if exc.status_code == -1:  # an {"error": ...} record inside a 200 stream
            return failure(FailureKind.SERVER, exc.error)
        return failure(FailureKind.HTTP, f"{exc.status_code} {exc.error}")
    if isinstance(exc, httpx.TimeoutException):
        return failure(FailureKind.TIMEOUT, f"{type(exc).__name__}: {exc}")
    # The client turns httpx.ConnectError into a bare ConnectionError, but only when not
    # streaming; the OS errors are for a transport that lets them through unwrapped.
    if (
        isinstance(exc, (httpx.ConnectError, ConnectionRefusedError))
        or type(exc) is ConnectionError
    ):
        return failure(FailureKind.CONNECT, f"{type(exc).__name__}: {exc}")
    if isinstance(exc, (httpx.RemoteProtocolError, httpx.ReadError, httpx.WriteError, OSError)):
        return failure(FailureKind.RESET, f"{type(exc).__name__}: {exc}")
    if isinstance(exc, UnicodeDecodeError):
        return failure(FailureKind.MALFORMED, f"invalid UTF-8 in response: {exc.reason}")
    if isinstance(exc, json.JSONDecodeError):
        return failure(FailureKind.MALFORMED, f"not JSON: {exc.msg}")
    if isinstance(exc, (ValueError, TypeError, AttributeError, KeyError)):
        # pydantic's ValidationError is a ValueError: JSON, but not a chat response
        return failure(FailureKind.MALFORMED, f"{type(exc).__name__}: {exc}")
    if isinstance(exc, httpx.DecodingError):
        return failure(FailureKind.MALFORMED, f"{type(exc).__name__}: {exc}")
    if isinstance(exc, httpx.HTTPError):  # bad scheme, proxy trouble: the server is unreached
        return failure(FailureKind.CONNECT, f"{type(exc).__name__}: {exc}")
    return failure(FailureKind.BACKEND, f"{type(exc).__name__}: {exc}")


def base_url(host: str) -> str:
    """The base URL the official client derives from a host as ``OLLAMA_HOST`` gives it.

    The client's rule (``ollama._client._parse_host``, private, so restated here): no scheme
    means http on port 11434; an explicit http or https scheme defaults to 80 or 443; a
    path is kept.
    """
    scheme, _, hostport = host.partition("://")
    port = 11434
    if not hostport:
        scheme, hostport = "http", host
    elif scheme == "http":
        port = 80
    elif scheme == "https":
        port = 443
    split = urllib.parse.urlsplit(f"{scheme}://{hostport}")
    name = split.hostname or "127.0.0.1"
    if ":" in name:  # an IPv6 literal, which urlsplit returns without its brackets
        name = f"[{name}]"
    path = split.path.strip("/")
    return f"{scheme}://{name}:{split.port or port}" + (f"/{path}" if path else "")


def stats_of(response: Any) -> ServerStats:
    """The :class:`ServerStats` of the official client's final chat record."""

    def count(name: str) -> int | None:
        value = getattr(response, name, None)
        return value if isinstance(value, int) and not isinstance(value, bool) else None

    reason = getattr(response, "done_reason", None)
    return ServerStats(
        reason if isinstance(reason, str) else None, **{name: count(name) for name in STAT_FIELDS}
    )


class _Budget(Exception):
    """Internal: the reply broke a limit of this backend (total time, size, encoding)."""

    def __init__(self, error: str) -> None:
        super().__init__(error)
        self.error = error


class OllamaBackend:
    """An Ollama server's model, called with the official client.

    ``model`` overrides ``request.model`` when given. ``timeout`` bounds each network wait
    (connect, each read) and also the whole call: a server that trickles tokens forever is a
    timeout too. ``max_reply_chars`` cuts a runaway reply. ``stream=False`` asks for one
    JSON body; the reply then has a single token at the latency.
    """

    kind = "ollama"

    def __init__(
        self,
        model: str | None = None,
        host: str | None = None,
        *,
        timeout: float = DEFAULT_TIMEOUT_S,
        stream: bool = True,
        max_reply_chars: int = DEFAULT_MAX_REPLY_CHARS,
        keep_alive: str | float | None = None,
    ) -> None:
        self.model = model
        self.host = host or os.environ.get("OLLAMA_HOST") or DEFAULT_HOST
        self.timeout = timeout
        self.stream = stream
        self.max_reply_chars = max_reply_chars
        self.keep_alive = keep_alive
        self._client = ollama.Client(host=self.host, timeout=timeout)
        #: What :meth:`warm` learnt of the server: version, model, digest, time, error.
        self.server: dict[str, Any] = {}

    @staticmethod
    def options(request: ChatRequest) -> dict[str, Any]:
        """The Ollama generation options for a request."""
        return {
            "temperature": request.temperature,
            "num_predict": request.num_predict,
            "seed": request.seed,
        }

    def describe(self) -> dict[str, Any]:
        """Identity for the manifest, with what :meth:`warm` learnt of the server
        (``server_version``, ``model_digest``, ...); no network call of its own."""
        return {
            "kind": self.kind,
            "host": self.host,
            "model": self.model,
            "options": {
                "timeout_s": self.timeout,
                "stream": self.stream,
                "max_reply_chars": self.max_reply_chars,
                "keep_alive": self.keep_alive,
            },
            "client_version": client_version(),
            **self.server,
        }

    def warm(self, model: str | None = None) -> None:
        """Before a run: load the model and learn the server's version and the model's digest.

        ``model`` is the name requests will use (this backend's own ``model`` wins). The
        load is an empty chat, which makes Ollama load the model and answer
        ``done_reason: "load"``; its time (``warm_ns``, the client's clock) is what the
        first call would otherwise have paid. The digest is the loaded model's, from
        ``/api/ps`` (else ``/api/tags``). Never raises: a server that cannot be reached or
        refuses is recorded as ``warm_error`` and the run goes on (each call's failure is
        then an input like any other).
        """
        name = self.model or model
        info: dict[str, Any] = {
            "server_version": None,
            "model_digest": None,
            "warm_model": name,
        }
        self.server = info
        info["server_version"] = self.version()
        if not name:
            info["warm_error"] = "no model named: nothing to load"
            return
        start = time.perf_counter_ns()
        try:
            loaded = self._client.chat(model=name, messages=[], keep_alive=self.keep_alive)
            info["warm_ns"] = time.perf_counter_ns() - start
            info["warm_done_reason"] = loaded.done_reason
            info["model_digest"] = self._digest(name)
        except Exception as exc:  # the run must not die for a failed warm-up: record it
            info["warm_error"] = classify(exc)

    def complete(self, request: ChatRequest) -> Reply:
        """Answer one request; never raises for a failed call."""
        tokens: list[Token] = []
        report: list[ServerStats] = []
        start = time.perf_counter_ns()
        error: str | None = None
        try:
            if self.stream:
                self._stream_into(request, start, tokens, report)
            else:
                self._call_into(request, start, tokens, report)
        except _Budget as exc:
            error = exc.error
        except Exception as exc:  # any failure of the call is data, not an exception
            error = classify(exc)
        latency = time.perf_counter_ns() - start
        text = "".join(t.text for t in tokens)
        if error is None and not text:
            error = failure(FailureKind.EMPTY, "the server replied with no text")
        return Reply(text, tuple(tokens), latency, error, report[0] if report else None)

    def _chat_args(self, request: ChatRequest) -> dict[str, Any]:
        return {
            "model": self.model or request.model,
            "messages": [
                {"role": "system", "content": request.system},
                {"role": "user", "content": request.user},
            ],
            "options": self.options(request),
            "keep_alive": self.keep_alive,
        }

    def _accept(self, piece: str, size: int, start: int, now: int, tokens: list[Token]) -> int:
        """Record a reply fragment that arrived at ``now``, enforcing this backend's limits.

        ``size`` is the reply length so far; returns the new length. Raises :class:`_Budget`
        (after keeping what fits) when the fragment breaks a limit.
        """
        if _REPLACEMENT in piece:
            raise _Budget(failure(FailureKind.MALFORMED, "invalid UTF-8 in response"))
        room = self.max_reply_chars - size
        kept = piece[: max(room, 0)]
        if kept:
            tokens.append(Token(kept, now - start))
        if len(piece) > room:
            raise _Budget(
                failure(FailureKind.OVERLONG, f"reply exceeded {self.max_reply_chars} characters")
            )
        if now - start > self.timeout * 1e9:
            raise _Budget(
                failure(FailureKind.TIMEOUT, f"reply not complete after {self.timeout:g} s")
            )
        return size + len(piece)

    def _stream_into(
        self, request: ChatRequest, start: int, tokens: list[Token], report: list[ServerStats]
    ) -> None:
        chunks = self._client.chat(**self._chat_args(request), stream=True)
        size = 0
        done = False
        try:
            for chunk in chunks:
                now = time.perf_counter_ns()
                if chunk.done:  # the final record carries the server's report
                    done = True
                    report.append(stats_of(chunk))
                size = self._accept(chunk.message.content or "", size, start, now, tokens)
        finally:
            close = getattr(chunks, "close", None)
            if callable(close):
                close()  # release the HTTP stream if we stopped early
        if not done:
            raise _Budget(failure(FailureKind.RESET, "stream ended before its done record"))

    def _call_into(
        self, request: ChatRequest, start: int, tokens: list[Token], report: list[ServerStats]
    ) -> None:
        response = self._client.chat(**self._chat_args(request), stream=False)
        now = time.perf_counter_ns()
        report.append(stats_of(response))
        self._accept(response.message.content or "", 0, start, now, tokens)

    def list_models(self) -> list[str]:
        """Names of the models the server has (raises on failure: this is a set-up helper)."""
        return [m.model or "" for m in self._client.list().models]

    def version(self) -> str | None:
        """The server's version from ``/api/version``, or None if it cannot be had.

        The official client (0.6) has no call for it, so this is one plain GET with httpx.
        """
        try:
            response = httpx.get(base_url(self.host) + "/api/version", timeout=self.timeout)
            response.raise_for_status()
            version = response.json().get("version")
        except Exception:
            return None
        return version if isinstance(version, str) else None

    def _digest(self, model: str) -> str | None:
        """The digest of ``model``: the loaded one's (``/api/ps``), else the stored one's."""

        wanted = {model, f"{model}:latest", model.removesuffix(":latest")}

        def find(entries: Any) -> str | None:
            for m in entries:
                if wanted & {m.model, m.name} and m.digest:
                    return str(m.digest)
            return None

        return find(self._client.ps().models) or find(self._client.list().models)

    def close(self) -> None:
        """Close the client's HTTP connections."""
        self._client.close()
