"""A small Ollama-compatible HTTP server, for tests and offline demos.

It speaks the part of the Ollama HTTP API the official client (and Ollama's own CLI) uses,
with Ollama's shapes (``server/routes.go``, ``api/types.go``):

* ``POST /api/chat``: streaming (NDJSON, one record per token, then a ``done`` record with
  ``done_reason`` and the metrics) and non-streaming (one JSON body). An empty (or absent)
  ``messages`` list loads the model and answers ``done_reason: "load"`` (``"unload"`` with
  ``keep_alive: 0``), with no metrics, as Ollama does;
* ``POST /api/show`` (model details), ``GET /api/tags`` (models on disk), ``GET /api/ps``
  (models in memory), ``GET /api/version``, and ``GET``/``HEAD /`` ("Ollama is running";
  the CLI's heartbeat is ``HEAD /``).

Answers come from a :class:`~replaykit.llm.protocol.Backend`, by default the embedded
llama.cpp model. A backend with a ``stream(request)`` generator (the embedded one) is
streamed live, token by token, and its metrics are llama.cpp's own: prompt and generated
token counts and evaluation times from its performance counters, the finish reason, and
the time to a loaded model as ``load_duration`` (a cold start shows there). Any other
backend's reply is streamed paced by its recorded token offsets, and only what the server
measured is reported (total and load time, the number of pieces sent); metrics it cannot
know are left out, as Ollama leaves out zero ones. ``total_duration`` is always the time
from the request's arrival to the final record. Model digests are the SHA-256 of the
backend's model file (of its description, for a backend without one).

For tests it injects faults (:class:`Fault`) into ``/api/chat``: a refused connection, a
stall past the client's timeout (before or in the middle of the reply), HTTP 500, a garbage
body, a reset in mid-stream, an empty reply, non-UTF-8 bytes, model-not-found and a very
long reply. A load request (no messages) has no reply to damage: it gets only the faults
that replace the whole response (refuse, stall, HTTP 500, garbage, not found).

It binds 127.0.0.1 on an ephemeral port and is a context manager that returns its base URL.
:meth:`OllamaServer.close` stops accepting, wakes stalled handlers, shuts open connections
down and joins every handler thread, so tests leave no threads behind.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import socket
import struct
import sys
import threading
import time
from collections.abc import Generator, Sequence
from datetime import UTC, datetime, timedelta
from enum import StrEnum
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from types import TracebackType
from typing import Any

from ..llm.protocol import Backend, ChatRequest, ServerStats

#: The model name the server offers by default.
DEFAULT_MODEL = "smollm2:135m"

#: The version ``/api/version`` reports (marked so nobody mistakes it for real Ollama).
SERVER_VERSION = "0.6.5-replaykit"


class Fault(StrEnum):
    """A misbehaviour the server injects into ``/api/chat``."""

    NONE = "none"  #: behave
    REFUSE = "refuse"  #: nothing listens: the base URL is a closed port
    STALL = "stall"  #: read the request, then say nothing for ``stall_s``
    STALL_MID = "stall-mid"  #: send part of the reply, then say nothing for ``stall_s``
    HTTP_500 = "http-500"  #: answer 500 with an Ollama-style error body
    GARBAGE = "garbage"  #: answer 200 with a body that is not JSON
    RESET = "reset"  #: send part of the reply, then reset the connection (TCP RST)
    EMPTY = "empty"  #: a well-formed reply with no text
    NON_UTF8 = "non-utf8"  #: a reply whose content holds bytes that are not UTF-8
    NOT_FOUND = "not-found"  #: 404 model not found, whatever the model
    LONG = "long"  #: a reply of ``long_chars`` characters, ignoring num_predict


#: Faults a load request (no messages) can get: those that replace the whole response.
_LOAD_FAULTS = frozenset({Fault.STALL, Fault.HTTP_500, Fault.GARBAGE, Fault.NOT_FOUND})

#: How long a model stays loaded after a request unless ``keep_alive`` says otherwise.
DEFAULT_KEEP_ALIVE_S = 300.0

_DURATION = re.compile(r"(\d+(?:\.\d*)?)(ns|us|µs|ms|s|m|h)")
_UNIT_S = {"ns": 1e-9, "us": 1e-6, "µs": 1e-6, "ms": 1e-3, "s": 1.0, "m": 60.0, "h": 3600.0}


_ROOT_TEXT = b"Ollama is running"


def _rfc3339(when: datetime | None = None) -> str:
    return (when or datetime.now(UTC)).isoformat().replace("+00:00", "Z")


def keep_alive_seconds(value: Any) -> float | None:
    """Seconds a ``keep_alive`` asks for (None: forever, as a negative value means).

    Ollama takes a number of seconds or a Go duration string (``"5m"``, ``"1h30m"``);
    absent means five minutes. Raises ValueError for anything else.
    """
    if value is None:
        return DEFAULT_KEEP_ALIVE_S
    if isinstance(value, bool):
        raise ValueError(f"invalid keep_alive {value!r}")
    if isinstance(value, int | float):
        seconds = float(value)
    elif isinstance(value, str):
        text = value.strip()
        sign = -1.0 if text.startswith("-") else 1.0
        body = text.lstrip("+-")
        parts = _DURATION.findall(body)
        if body == "0":  # Go's time.ParseDuration takes a bare zero
            seconds = 0.0
        elif parts and "".join(n + u for n, u in parts) == body:
            seconds = sign * sum(float(n) * _UNIT_S[u] for n, u in parts)
        else:
            raise ValueError(f'time: invalid duration "{value}"')
    else:
        raise ValueError(f"invalid keep_alive {value!r}")
    return None if seconds < 0 else seconds


def request_from_chat(body: dict[str, Any]) -> ChatRequest:
    """The :class:`ChatRequest` an ``/api/chat`` body asks for; ValueError if unusable."""
    model = body.get("model")
    messages = body.get("messages")
    if not isinstance(model, str) or not model:
        raise ValueError("model is required")
    if not isinstance(messages, list) or not all(isinstance(m, dict) for m in messages):
        raise ValueError("messages must be a list of objects")
    if not messages:
        raise ValueError("no messages: that is a load request, not a chat")

    def joined(role: str) -> str:
        return "\n".join(str(m.get("content") or "") for m in messages if m.get("role") == role)

    user = joined("user")
    if not user:
        raise ValueError("a user message is required")
    options = body.get("options") or {}
    if not isinstance(options, dict):
        raise ValueError("options must be an object")
    num_predict = int(options.get("num_predict", 30))
    return ChatRequest(
        model=model,
        system=joined("system"),
        user=user,
        temperature=float(options.get("temperature", 0.0)),
        num_predict=num_predict if num_predict > 0 else 256,
        seed=int(options.get("seed", 0)),
    )


class _Handler(BaseHTTPRequestHandler):
    """One connection; the server object carries the configuration."""

    protocol_version = "HTTP/1.1"
    server_version = "replaykit-ollama"
    server: _HTTPServer
    timeout = 60  # an idle keep-alive connection does not hold a thread forever

    # --- plumbing -------------------------------------------------------------------

    def setup(self) -> None:
        super().setup()
        self.server.owner._track(self.connection, add=True)

    def finish(self) -> None:
        try:
            super().finish()
        finally:
            self.server.owner._track(self.connection, add=False)

    def log_message(self, format: str, *args: Any) -> None:
        """Silence the default stderr access log."""

    def _send_json(self, status: int, data: dict[str, Any]) -> None:
        body = json.dumps(data).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def _start_chunked(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "application/x-ndjson")
        self.send_header("Transfer-Encoding", "chunked")
        self.end_headers()

    def _chunk(self, data: bytes) -> None:
        self.wfile.write(f"{len(data):X}\r\n".encode() + data + b"\r\n")
        self.wfile.flush()

    def _end_chunked(self) -> None:
        self.wfile.write(b"0\r\n\r\n")
        self.wfile.flush()

    def _reset(self) -> None:
        """Abort the connection with a TCP RST (SO_LINGER 0), after a beat so the client
        has read what was sent."""
        self.server.owner._stop.wait(0.05)
        self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        self.connection.close()
        self.close_connection = True

    def _stall(self) -> None:
        self.server.owner._stop.wait(self.server.owner.stall_s)
        self.close_connection = True

    # --- routes ---------------------------------------------------------------------

    def do_HEAD(self) -> None:
        """``HEAD /`` is the Ollama CLI's heartbeat: 200 and the root's headers, no body."""
        if self.path in ("/", ""):
            self.send_response(200)
            self.send_header("Content-Type", "text/plain; charset=utf-8")
            self.send_header("Content-Length", str(len(_ROOT_TEXT)))
        else:
            self.send_response(404)
            self.send_header("Content-Length", "0")
        self.end_headers()

    def do_GET(self) -> None:
        owner = self.server.owner
        if self.path == "/api/version":
            self._send_json(200, {"version": owner.version})
        elif self.path == "/api/tags":
            self._send_json(200, {"models": owner.tags()})
        elif self.path == "/api/ps":
            self._send_json(200, {"models": owner.running()})
        elif self.path in ("/", ""):
            self.send_response(200)
            self.send_header("Content-Type", "text/plain; charset=utf-8")
            self.send_header("Content-Length", str(len(_ROOT_TEXT)))
            self.end_headers()
            self.wfile.write(_ROOT_TEXT)
        else:
            self._send_json(404, {"error": "404 page not found"})

    def _body(self) -> dict[str, Any] | None:
        """The request's JSON object, or None after answering 400."""
        try:
            length = int(self.headers.get("Content-Length") or 0)
            body = json.loads(self.rfile.read(length) or b"null")
        except ValueError as exc:
            self._send_json(400, {"error": str(exc)})
            return None
        if not isinstance(body, dict):
            self._send_json(400, {"error": "request body must be a JSON object"})
            return None
        return body

    def do_POST(self) -> None:
        if self.path not in ("/api/chat", "/api/show"):
            self._send_json(404, {"error": "404 page not found"})
            return
        body = self._body()
        if body is None:
            return
        owner = self.server.owner
        if self.path == "/api/show":
            self._show(owner, body)
            return
        arrived = time.perf_counter_ns()
        try:
            keep = keep_alive_seconds(body.get("keep_alive"))
            if body.get("messages") in (None, []):  # Ollama's load request
                model = body.get("model")
                if not isinstance(model, str) or not model:
                    raise ValueError("model is required")
                request = None
            else:
                request = request_from_chat(body)
                model = request.model
        except (ValueError, TypeError) as exc:
            self._send_json(400, {"error": str(exc)})
            return
        owner._log(body)
        stream = body.get("stream", True) is not False
        try:
            if request is None:
                self._load(owner, model, keep)
            else:
                self._chat(owner, request, stream, arrived, keep)
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True  # the client went away (e.g. it cut a long reply)

    def _show(self, owner: OllamaServer, body: dict[str, Any]) -> None:
        model = body.get("model") or body.get("name")
        if not isinstance(model, str) or not model:
            self._send_json(400, {"error": "model is required"})
        elif not owner.serves(model):
            self._send_json(404, {"error": f"model '{model}' not found"})
        else:
            self._send_json(200, owner.show(model))

    def _refused(self, owner: OllamaServer, model: str, fault: Fault) -> bool:
        """Answer the faults that replace a whole response; True if one did."""
        if fault is Fault.STALL:
            self._stall()
        elif fault is Fault.HTTP_500:
            self._send_json(500, {"error": "injected fault: internal server error"})
        elif fault is Fault.NOT_FOUND or not owner.serves(model):
            self._send_json(404, {"error": f'model "{model}" not found, try pulling it first'})
        else:
            return False
        return True

    def _garbage(self, stream: bool) -> None:
        body = b"<html>this is not an ollama server</html>\n"
        self.send_response(200)
        self.send_header("Content-Type", "application/x-ndjson" if stream else "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def _load(self, owner: OllamaServer, model: str, keep: float | None) -> None:
        """An empty ``messages`` list: load (or, with ``keep_alive`` 0, unload) the model."""
        fault = owner.fault if owner.fault in _LOAD_FAULTS else Fault.NONE
        if self._refused(owner, model, fault):
            return
        if fault is Fault.GARBAGE:
            self._garbage(stream=False)
            return
        if keep == 0:
            owner.unload(model)
            reason = "unload"
        else:
            owner.load(model, keep)
            reason = "load"
        # Ollama answers with plain JSON (no metrics), streaming or not.
        self._send_json(
            200,
            {
                "model": model,
                "created_at": _rfc3339(),
                "message": {"role": "assistant", "content": ""},
                "done": True,
                "done_reason": reason,
            },
        )

    def _chat(
        self,
        owner: OllamaServer,
        request: ChatRequest,
        stream: bool,
        arrived: int,
        keep: float | None,
    ) -> None:
        fault = owner.fault
        if self._refused(owner, request.model, fault):
            return
        if fault is Fault.GARBAGE:
            self._garbage(stream)
            return
        owner.touch(request.model, keep)
        if stream:
            self._chat_stream(owner, request, fault, arrived)
        else:
            self._chat_whole(owner, request, fault, arrived)

    def _chat_stream(
        self, owner: OllamaServer, request: ChatRequest, fault: Fault, arrived: int
    ) -> None:
        self._start_chunked()
        count = 0
        stats: ServerStats | None = None
        pieces = owner.pieces(request, fault, arrived)
        try:
            while True:
                try:
                    piece = next(pieces)
                except StopIteration as end:
                    stats = end.value
                    break
                except Exception as exc:  # Ollama reports a failed generation in the stream
                    error = {"error": f"{type(exc).__name__}: {exc}"}
                    self._chunk(json.dumps(error).encode() + b"\n")
                    self._end_chunked()
                    return
                if fault in (Fault.RESET, Fault.STALL_MID) and count >= 2:
                    break  # part of the reply is out: now misbehave
                self._chunk(owner.record(request.model, piece))
                count += 1
        finally:
            pieces.close()  # releases the model lock if we stopped early
        if fault is Fault.RESET:
            self._reset()
        elif fault is Fault.STALL_MID:
            self._stall()
        else:
            assert stats is not None
            self._chunk(owner.record(request.model, "", done=owner.finish(stats, arrived)))
            self._end_chunked()

    def _chat_whole(
        self, owner: OllamaServer, request: ChatRequest, fault: Fault, arrived: int
    ) -> None:
        pieces = owner.pieces(request, fault, arrived)
        text: list[str] = []
        try:
            while True:
                text.append(next(pieces))
        except StopIteration as end:
            stats: ServerStats = end.value
        except Exception as exc:
            self._send_json(500, {"error": f"{type(exc).__name__}: {exc}"})
            return
        body = owner.record(request.model, "".join(text), done=owner.finish(stats, arrived))
        self.send_response(200)
        self.send_header("Content-Type", "application/json; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if fault in (Fault.RESET, Fault.STALL_MID):
            self.wfile.write(body[: len(body) // 2])
            self.wfile.flush()
            if fault is Fault.RESET:
                self._reset()
            else:
                self._stall()
            return
        self.wfile.write(body)


class _HTTPServer(ThreadingHTTPServer):
    daemon_threads = False  # server_close() joins the handler threads
    block_on_close = True

    def __init__(self, owner: OllamaServer) -> None:
        self.owner = owner
        super().__init__(("127.0.0.1", 0), _Handler)

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A client that went away (or a connection shut at close) is not worth a traceback."""
        if isinstance(sys.exc_info()[1], OSError):
            return
        super().handle_error(request, client_address)


class OllamaServer:
    """An Ollama-compatible server on 127.0.0.1, backed by a replaykit backend.

    ``backend`` defaults to a fresh :class:`~replaykit.llm.embedded.EmbeddedBackend`
    (owned, so closed with the server); a backend passed in stays the caller's.
    ``models`` are the names ``/api/tags`` lists and ``/api/chat`` accepts (``name`` and
    ``name:latest`` are the same model). ``fault`` may be changed while the server runs,
    except to or from :attr:`Fault.REFUSE`, which decides whether anything listens.
    ``requests`` keeps every ``/api/chat`` body received (load requests too), for assertions.
    """

    def __init__(
        self,
        backend: Backend | None = None,
        *,
        models: Sequence[str] = (DEFAULT_MODEL,),
        fault: Fault | str = Fault.NONE,
        stall_s: float = 30.0,
        long_chars: int = 100_000,
        version: str = SERVER_VERSION,
    ) -> None:
        self._owns_backend = backend is None
        if backend is None:
            from ..llm.embedded import EmbeddedBackend

            backend = EmbeddedBackend()
        self.backend: Backend = backend
        self.models = tuple(models)
        self._fault = Fault(fault)
        self.stall_s = stall_s
        self.long_chars = long_chars
        self.version = version
        self.requests: list[dict[str, Any]] = []
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._connections: set[socket.socket] = set()
        #: served name -> monotonic time it unloads (None: never), for ``/api/ps``
        self._loaded: dict[str, float | None] = {}
        self._digest: str | None = None
        self._httpd: _HTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._url: str | None = None

    # --- configuration ----------------------------------------------------------------

    @property
    def fault(self) -> Fault:
        """The fault injected into ``/api/chat`` now."""
        return self._fault

    @fault.setter
    def fault(self, value: Fault | str) -> None:
        value = Fault(value)
        if self._url is not None and (value is Fault.REFUSE) != (self._fault is Fault.REFUSE):
            raise ValueError("switching to or from 'refuse' needs a new server")
        self._fault = value

    @property
    def url(self) -> str:
        """The base URL (``http://127.0.0.1:<port>``); the server must be started."""
        if self._url is None:
            raise RuntimeError("server not started")
        return self._url

    def serves(self, model: str) -> bool:
        """True if ``model`` is one of this server's models (``:latest`` optional)."""
        return self._name(model) in self.models

    # --- models ----------------------------------------------------------------------

    def _name(self, model: str) -> str:
        """The served name ``model`` refers to (``name`` and ``name:latest`` are one)."""
        for m in self.models:
            if model in (m, f"{m}:latest") or f"{model}:latest" == m:
                return m
        return model

    def digest(self) -> str:
        """SHA-256 of the backend's model file, or of its description if it has no file."""
        if self._digest is None:
            sha = getattr(self.backend, "model_sha256", None)
            if callable(sha):
                self._digest = str(sha())
            else:
                text = json.dumps(self.backend.describe(), sort_keys=True, default=str)
                self._digest = hashlib.sha256(text.encode()).hexdigest()
        return self._digest

    def _size(self) -> int:
        path = getattr(self.backend, "model_path", None)
        return path.stat().st_size if path is not None and hasattr(path, "stat") else 0

    def _details(self) -> dict[str, Any]:
        return {
            "parent_model": "",
            "format": "gguf",
            "family": self.backend.kind,
            "families": [self.backend.kind],
            "parameter_size": "",
            "quantization_level": "",
        }

    def tags(self) -> list[dict[str, Any]]:
        """The ``/api/tags`` entries: every model the server has."""
        return [
            {
                "name": name,
                "model": name,
                "modified_at": "2024-11-01T00:00:00Z",
                "size": self._size(),
                "digest": self.digest(),
                "details": self._details(),
            }
            for name in self.models
        ]

    def show(self, model: str) -> dict[str, Any]:
        """The ``/api/show`` body for a served model."""
        path = getattr(self.backend, "model_path", None)
        info = {"general.architecture": self.backend.kind, "general.file_sha256": self.digest()}
        return {
            "license": "",
            "modelfile": f"# served by replaykit's Ollama-compatible test server\nFROM {path}\n",
            "parameters": "",
            "template": "{{ .Prompt }}",
            "details": self._details(),
            "model_info": info,
            "capabilities": ["completion"],
            "modified_at": "2024-11-01T00:00:00Z",
        }

    def running(self) -> list[dict[str, Any]]:
        """The ``/api/ps`` entries: models in memory, the longest-lived first."""
        now = time.monotonic()
        with self._lock:
            for name, until in list(self._loaded.items()):
                if until is not None and until <= now:
                    del self._loaded[name]
            loaded = sorted(self._loaded.items(), key=lambda kv: -(kv[1] or float("inf")))
        forever = datetime(2318, 1, 1, tzinfo=UTC)  # what Ollama shows for keep_alive < 0
        out = []
        for name, until in loaded:
            expires = (
                forever if until is None else datetime.now(UTC) + timedelta(seconds=until - now)
            )
            out.append(
                {
                    "name": name,
                    "model": name,
                    "size": self._size(),
                    "digest": self.digest(),
                    "details": self._details(),
                    "expires_at": _rfc3339(expires),
                    "size_vram": 0,
                    "context_length": int(getattr(self.backend, "n_ctx", 0) or 0),
                }
            )
        return out

    def touch(self, model: str, keep: float | None) -> None:
        """A request used ``model``: it stays loaded ``keep`` seconds more (None: forever)."""
        with self._lock:
            self._loaded[self._name(model)] = None if keep is None else time.monotonic() + keep

    def load(self, model: str, keep: float | None) -> None:
        """Load the backend's model now (a cold start happens here, not in a chat)."""
        warm = getattr(self.backend, "warm", None)
        if callable(warm):
            warm(model)
        self.touch(model, keep)

    def unload(self, model: str) -> None:
        """Forget that ``model`` is loaded (the backend keeps its memory until closed)."""
        with self._lock:
            self._loaded.pop(self._name(model), None)

    # --- what the handlers send -------------------------------------------------------

    def pieces(
        self, request: ChatRequest, fault: Fault, arrived: int
    ) -> Generator[str, None, ServerStats]:
        """The reply's text pieces, in order and in time, then (as the generator's value) what
        is known of the generation; raises if the backend fails."""
        if fault is Fault.EMPTY:
            return ServerStats(done_reason="stop", eval_count=0)
        if fault is Fault.NON_UTF8:
            yield "caf"
            yield "\udcff\udcfe"  # surrogate escapes: encoded back to raw bytes 0xff 0xfe
            return ServerStats(done_reason="stop", eval_count=2)
        if fault is Fault.LONG:
            word = "blah "
            n = self.long_chars // len(word)
            for _ in range(n):
                yield word
            return ServerStats(done_reason="stop", eval_count=n)
        stream = getattr(self.backend, "stream", None)
        if callable(stream):
            generation: Generator[str, None, ServerStats] = stream(request)
            try:
                stats: ServerStats = yield from generation
            finally:
                generation.close()  # release the model lock if the client went away
            return stats
        start = time.perf_counter_ns()
        reply = self.backend.complete(request)
        if reply.error is not None:
            raise RuntimeError(reply.error)
        tokens = reply.tokens or ()
        sent = 0
        if not tokens and reply.text:
            yield reply.text
            sent = 1
        for token in tokens:
            wait_ns = start + token.offset_ns - time.perf_counter_ns()
            if wait_ns > 0 and self._stop.wait(wait_ns / 1e9):
                break
            yield token.text
            sent += 1
        # Only what this server knows: the time before the backend started, and the pieces.
        return ServerStats(done_reason="stop", load_duration=start - arrived, eval_count=sent)

    def finish(self, stats: ServerStats, arrived: int) -> ServerStats:
        """The final record's stats: the generation's, with the whole request's duration."""
        return dataclasses.replace(stats, total_duration=time.perf_counter_ns() - arrived)

    def record(self, model: str, content: str, *, done: ServerStats | None = None) -> bytes:
        """One chat record as JSON bytes (NDJSON line); ``done`` makes it the final one.

        Like Ollama, the final record leaves out metrics that are zero or unknown.
        """
        data: dict[str, Any] = {
            "model": model,
            "created_at": _rfc3339(),
            "message": {"role": "assistant", "content": content},
            "done": done is not None,
        }
        if done is not None:
            data.update({k: v for k, v in done.to_json().items() if v})
        # surrogateescape lets the NON_UTF8 fault put raw invalid bytes on the wire
        return json.dumps(data, ensure_ascii=False).encode("utf-8", "surrogateescape") + b"\n"

    # --- lifecycle --------------------------------------------------------------------

    def _log(self, body: dict[str, Any]) -> None:
        with self._lock:
            self.requests.append(body)

    def _track(self, conn: socket.socket, *, add: bool) -> None:
        with self._lock:
            if add:
                self._connections.add(conn)
            else:
                self._connections.discard(conn)

    def start(self) -> str:
        """Start serving (idempotent); returns the base URL."""
        if self._url is not None:
            return self._url
        self._stop.clear()
        if self._fault is Fault.REFUSE:
            # Take an ephemeral port and let it go: nothing listens there now.
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
                probe.bind(("127.0.0.1", 0))
                port = probe.getsockname()[1]
        else:
            self._httpd = _HTTPServer(self)
            port = self._httpd.server_address[1]
            self._thread = threading.Thread(
                target=self._httpd.serve_forever,
                kwargs={"poll_interval": 0.05},
                name=f"ollama-server-{port}",
                daemon=True,
            )
            self._thread.start()
        self._url = f"http://127.0.0.1:{port}"
        return self._url

    def close(self) -> None:
        """Stop serving and join every thread; closes the backend if the server made it."""
        self._stop.set()
        if self._httpd is not None:
            self._httpd.shutdown()
            with self._lock:
                connections = list(self._connections)
            for conn in connections:
                try:
                    conn.shutdown(socket.SHUT_RDWR)  # wake handlers blocked reading
                except OSError:
                    pass
            self._httpd.server_close()  # joins the handler threads
            self._httpd = None
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._url = None
        if self._owns_backend:
            self.backend.close()

    def __enter__(self) -> str:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
