"""A small Ollama-compatible HTTP server, for tests and offline demos.

It speaks the part of the Ollama HTTP API the official client uses for chat:

* ``POST /api/chat``: streaming (NDJSON, one record per token, then a ``done`` record with
  ``done_reason``, ``eval_count`` and the durations) and non-streaming (one JSON body);
* ``GET /api/tags``, ``GET /api/version`` and ``GET /`` ("Ollama is running").

Answers come from a :class:`~replaykit.llm.protocol.Backend`, by default the embedded
llama.cpp model; a backend with a ``stream(request)`` generator (the embedded one) is
streamed live, token by token; any other backend's reply is streamed paced by its recorded
token offsets.

For tests it injects faults (:class:`Fault`): a refused connection, a stall past the
client's timeout (before or in the middle of the reply), HTTP 500, a garbage body, a reset
in mid-stream, an empty reply, non-UTF-8 bytes, model-not-found and a very long reply.

It binds 127.0.0.1 on an ephemeral port and is a context manager that returns its base URL.
:meth:`OllamaServer.close` stops accepting, wakes stalled handlers, shuts open connections
down and joins every handler thread, so tests leave no threads behind.
"""

from __future__ import annotations

import hashlib
import json
import socket
import struct
import sys
import threading
import time
from collections.abc import Generator, Iterator, Sequence
from datetime import UTC, datetime
from enum import StrEnum
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from types import TracebackType
from typing import Any

from .protocol import Backend, ChatRequest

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


def _now_rfc3339() -> str:
    return datetime.now(UTC).isoformat().replace("+00:00", "Z")


def request_from_chat(body: dict[str, Any]) -> ChatRequest:
    """The :class:`ChatRequest` an ``/api/chat`` body asks for; ValueError if unusable."""
    model = body.get("model")
    messages = body.get("messages")
    if not isinstance(model, str) or not model:
        raise ValueError("model is required")
    if not isinstance(messages, list) or not all(isinstance(m, dict) for m in messages):
        raise ValueError("messages must be a list of objects")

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

    def do_GET(self) -> None:
        owner = self.server.owner
        if self.path == "/api/version":
            self._send_json(200, {"version": owner.version})
        elif self.path == "/api/tags":
            self._send_json(200, {"models": owner.tags()})
        elif self.path in ("/", ""):
            body = b"Ollama is running"
            self.send_response(200)
            self.send_header("Content-Type", "text/plain; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)
        else:
            self._send_json(404, {"error": "404 page not found"})

    def do_POST(self) -> None:
        if self.path != "/api/chat":
            self._send_json(404, {"error": "404 page not found"})
            return
        try:
            length = int(self.headers.get("Content-Length") or 0)
            body = json.loads(self.rfile.read(length) or b"null")
            if not isinstance(body, dict):
                raise ValueError("request body must be a JSON object")
            request = request_from_chat(body)
        except (ValueError, TypeError) as exc:
            self._send_json(400, {"error": str(exc)})
            return
        owner = self.server.owner
        owner._log(body)
        stream = body.get("stream", True) is not False
        try:
            self._chat(owner, request, stream)
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True  # the client went away (e.g. it cut a long reply)

    def _chat(self, owner: OllamaServer, request: ChatRequest, stream: bool) -> None:
        fault = owner.fault
        if fault is Fault.STALL:
            self._stall()
            return
        if fault is Fault.HTTP_500:
            self._send_json(500, {"error": "injected fault: internal server error"})
            return
        if fault is Fault.NOT_FOUND or not owner.serves(request.model):
            self._send_json(
                404, {"error": f'model "{request.model}" not found, try pulling it first'}
            )
            return
        if fault is Fault.GARBAGE:
            body = b"<html>this is not an ollama server</html>\n"
            self.send_response(200)
            self.send_header(
                "Content-Type", "application/x-ndjson" if stream else "application/json"
            )
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)
            return
        if stream:
            self._chat_stream(owner, request, fault)
        else:
            self._chat_whole(owner, request, fault)

    def _chat_stream(self, owner: OllamaServer, request: ChatRequest, fault: Fault) -> None:
        start = time.perf_counter_ns()
        self._start_chunked()
        count = 0
        pieces = owner.pieces(request, fault)
        try:
            while True:
                try:
                    piece = next(pieces)
                except StopIteration:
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
            reason = "length" if count >= request.num_predict and fault is Fault.NONE else "stop"
            self._chunk(owner.record(request.model, "", done=reason, count=count, start=start))
            self._end_chunked()

    def _chat_whole(self, owner: OllamaServer, request: ChatRequest, fault: Fault) -> None:
        start = time.perf_counter_ns()
        try:
            pieces = list(owner.pieces(request, fault))
        except Exception as exc:
            self._send_json(500, {"error": f"{type(exc).__name__}: {exc}"})
            return
        reason = "length" if len(pieces) >= request.num_predict else "stop"
        body = owner.record(
            request.model, "".join(pieces), done=reason, count=len(pieces), start=start
        )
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
    ``requests`` keeps every ``/api/chat`` body received, for assertions.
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
            from .embedded import EmbeddedBackend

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
        return any(model in (m, f"{m}:latest") or f"{model}:latest" == m for m in self.models)

    # --- what the handlers send -------------------------------------------------------

    def tags(self) -> list[dict[str, Any]]:
        """The ``/api/tags`` entries."""
        path = getattr(self.backend, "model_path", None)
        size = path.stat().st_size if path is not None and hasattr(path, "stat") else 0
        return [
            {
                "name": name,
                "model": name,
                "modified_at": "2024-11-01T00:00:00Z",
                "size": size,
                "digest": hashlib.sha256(name.encode()).hexdigest(),
                "details": {
                    "parent_model": "",
                    "format": "gguf",
                    "family": self.backend.kind,
                    "families": [self.backend.kind],
                    "parameter_size": "",
                    "quantization_level": "",
                },
            }
            for name in self.models
        ]

    def pieces(self, request: ChatRequest, fault: Fault) -> Generator[str, None, None]:
        """The reply's text pieces, in order and in time; raises if the backend fails."""
        if fault is Fault.EMPTY:
            return
        if fault is Fault.NON_UTF8:
            yield "caf"
            yield "\udcff\udcfe"  # surrogate escapes: encoded back to raw bytes 0xff 0xfe
            return
        if fault is Fault.LONG:
            word = "blah "
            for _ in range(self.long_chars // len(word)):
                yield word
            return
        stream = getattr(self.backend, "stream", None)
        if callable(stream):
            pieces: Iterator[str] = stream(request)
            try:
                yield from pieces
            finally:
                close = getattr(pieces, "close", None)
                if callable(close):
                    close()  # release the model lock if the client went away
            return
        start = time.perf_counter_ns()
        reply = self.backend.complete(request)
        if reply.error is not None:
            raise RuntimeError(reply.error)
        tokens = reply.tokens or ()
        if not tokens and reply.text:
            yield reply.text
        for token in tokens:
            wait_ns = start + token.offset_ns - time.perf_counter_ns()
            if wait_ns > 0 and self._stop.wait(wait_ns / 1e9):
                return
            yield token.text

    def record(
        self, model: str, content: str, *, done: str | None = None, count: int = 0, start: int = 0
    ) -> bytes:
        """One chat record as JSON bytes (NDJSON line); ``done`` is the done_reason."""
        data: dict[str, Any] = {
            "model": model,
            "created_at": _now_rfc3339(),
            "message": {"role": "assistant", "content": content},
            "done": done is not None,
        }
        if done is not None:
            total = time.perf_counter_ns() - start
            data.update(
                done_reason=done,
                total_duration=total,
                load_duration=0,
                prompt_eval_count=0,
                prompt_eval_duration=0,
                eval_count=count,
                eval_duration=total,
            )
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
