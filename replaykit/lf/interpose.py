"""Interposition: the world an LF program's Python code reads, routed through the journal.

Reaction bodies and preambles are ordinary Python. The program's module gets its own
``__builtins__`` whose ``__import__`` hands it stand-ins for ``time``, ``random``, ``os``,
``sys`` and ``ollama``, and whose ``open``, ``input`` and ``print`` are journaled or
quietened. Inside a reaction (on the thread that runs the program) each observation
crosses the executor's boundary, so a live run records it and a replay serves it back:

- ``time.time/perf_counter/monotonic`` (and ``_ns``) read physical time through the
  boundary; ``time.sleep`` lets the executor's clock pass the time (a simulated clock
  advances, a real one sleeps);
- ``random`` draws each number through the boundary, unless the program seeded the
  generator with a value (then it is deterministic and draws locally, as Python would);
  ``os.urandom`` is a journaled call;
- ``open(path)`` for reading is a journaled call carrying the file's contents (live, the
  path goes through ``--map-path``); writing opens the file live and a sink in replay;
- ``input()`` is a journaled call;
- ``ollama.chat``/``ollama.generate`` (and ``ollama.Client``) are journaled calls answered
  live by the backend chosen with ``--llm``.

Only the program's own code sees these stand-ins; libraries it imports see the real
modules, and the determinism guard names any read they make inside a reaction. Outside a
reaction (while the program is built, or on a thread of its own) the real functions run.
"""

from __future__ import annotations

import builtins
import io
import os
import random as _random
import sys
import time as _time
import types
from collections.abc import Callable, Iterator
from typing import Any, Protocol

from .runtime import Context

#: Boundary call names (what a trace's journal shows).
OPEN_CALL = "open"
INPUT_CALL = "input"
URANDOM_CALL = "os.urandom"
CHAT_CALL = "ollama.chat"
GENERATE_CALL = "ollama.generate"


class Served(Protocol):
    """What a live run provides: files (with ``--map-path``) and an LLM backend."""

    #: Where the program's ``print`` goes (None: standard output).
    stdout: Any

    def map_path(self, path: str) -> str:
        """The path to read for ``path`` as the program wrote it."""
        ...

    def llm(self, api: str, request: dict[str, Any]) -> tuple[dict[str, Any], int]:
        """Answer an ``ollama`` request: (reply as ``Reply.to_json()``, latency ns)."""
        ...


class _Proxy(types.ModuleType):
    """A module that answers what it defines and forwards everything else to ``real``."""

    def __init__(self, real: types.ModuleType) -> None:
        super().__init__(real.__name__, real.__doc__)
        self.__dict__["_real"] = real

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["_real"], name)


# ------------------------------------------------------------------------ time


def time_module(ctx: Context) -> types.ModuleType:
    """``time`` whose clock reads and sleeps go through the program's run."""
    m = _Proxy(_time)
    read = ctx.physical_elapsed

    def perf_counter() -> float:
        return read("time.perf_counter") / 1e9

    def perf_counter_ns() -> int:
        return read("time.perf_counter")

    def monotonic() -> float:
        return read("time.monotonic") / 1e9

    def monotonic_ns() -> int:
        return read("time.monotonic")

    def time() -> float:
        return (ctx.start_ns() + read("time.time")) / 1e9

    def time_ns() -> int:
        return ctx.start_ns() + read("time.time")

    for f in (perf_counter, perf_counter_ns, monotonic, monotonic_ns, time, time_ns):
        setattr(m, f.__name__, f)
    m.sleep = ctx.sleep  # type: ignore[attr-defined]
    return m


# ---------------------------------------------------------------------- random


class JournaledRandom(_random.Random):
    """``random.Random`` whose numbers cross the journal unless seeded with a value."""

    def __init__(self, ctx: Context, x: Any = None) -> None:
        self._ctx = ctx
        self._local: _random.Random | None = None
        super().__init__(x)

    def seed(self, a: Any = None, version: int = 2) -> None:
        self._local = None if a is None else _random.Random(a)

    def random(self) -> float:
        local = self._local
        if local is not None:
            return local.random()
        env = self._ctx.journaled()
        if env is None:
            return _random.random()
        return env.boundary.random("random")

    def getrandbits(self, k: int) -> int:
        local = self._local
        if local is not None:
            return local.getrandbits(k)
        bits = 0
        for _ in range((k + 31) // 32):
            bits = (bits << 32) | int(self.random() * 4294967296.0)
        return bits >> (((k + 31) // 32) * 32 - k)

    def getstate(self) -> Any:
        return self._local.getstate() if self._local is not None else None

    def setstate(self, state: Any) -> None:
        if state is None:
            self._local = None
        else:
            self._local = _random.Random()
            self._local.setstate(state)


def random_module(ctx: Context) -> types.ModuleType:
    """``random`` with one journaled generator behind its functions."""
    m = _Proxy(_random)
    inst = JournaledRandom(ctx)

    class Random(JournaledRandom):
        def __init__(self, x: Any = None) -> None:
            super().__init__(ctx, x)

    class SystemRandom(JournaledRandom):
        def __init__(self, x: Any = None) -> None:
            super().__init__(ctx, None)

        def seed(self, a: Any = None, version: int = 2) -> None:
            self._local = None

    m.Random = Random  # type: ignore[attr-defined]
    m.SystemRandom = SystemRandom  # type: ignore[attr-defined]
    for name in _random.__all__:
        public = callable(getattr(_random, name, None)) and name not in ("Random", "SystemRandom")
        if public and hasattr(inst, name):
            setattr(m, name, getattr(inst, name))
    return m


# -------------------------------------------------------------------- os, sys


def os_module(ctx: Context) -> types.ModuleType:
    """``os`` whose entropy is journaled."""
    m = _Proxy(os)

    def urandom(n: int) -> bytes:
        env = ctx.journaled()
        if env is None:
            return os.urandom(n)
        reply, _ = env.boundary.call(URANDOM_CALL, {"n": int(n)}, lambda: (os.urandom(n).hex(), 0))
        return bytes.fromhex(reply)

    m.urandom = urandom  # type: ignore[attr-defined]
    return m


class _Null(io.TextIOBase):
    """Where a replayed program's printing goes."""

    def write(self, s: str) -> int:
        return len(s)


def sys_module(ctx: Context) -> types.ModuleType:
    """``sys`` whose standard streams are quiet in replay."""
    m = _Proxy(sys)
    if ctx.quiet:
        m.stdout = m.stderr = _Null()  # type: ignore[attr-defined]
    return m


# ----------------------------------------------------------------- open, input


def _file_reply(path: str, mode: str, encoding: str | None) -> Any:
    """Read a whole file for a journaled ``open``: its text (or hex bytes), or the error."""
    try:
        if "b" in mode:
            with builtins.open(path, "rb") as f:
                return {"bytes": f.read().hex()}
        with builtins.open(path, encoding=encoding) as f:
            return {"text": f.read()}
    except OSError as e:
        return {"error": type(e).__name__, "errno": e.errno, "strerror": e.strerror}


def _errors() -> dict[str, type[OSError]]:
    return {
        c.__name__: c
        for c in (
            OSError,
            FileNotFoundError,
            PermissionError,
            IsADirectoryError,
            NotADirectoryError,
            FileExistsError,
        )
    }


def open_function(ctx: Context) -> Callable[..., Any]:
    """``open``: reading is journaled (whole file), writing is live only."""

    def open(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        env = ctx.journaled()
        if env is None or not isinstance(file, str | bytes | os.PathLike):
            return builtins.open(file, mode, *args, **kwargs)
        path = os.fsdecode(file)
        if any(c in mode for c in "wax+"):
            if ctx.live is None:
                return io.BytesIO() if "b" in mode else io.StringIO()
            return builtins.open(ctx.live.map_path(path), mode, *args, **kwargs)
        encoding = kwargs.get("encoding") or (args[1] if len(args) > 1 else None)
        live = ctx.live

        def perform() -> tuple[Any, int]:
            assert live is not None  # a replay never performs
            return _file_reply(live.map_path(path), mode, encoding), 0

        reply, _ = env.boundary.call(
            OPEN_CALL, {"path": path, "mode": mode, "encoding": encoding}, perform
        )
        if not isinstance(reply, dict):
            raise OSError(f"journal answer for open({path!r}) is not a file")
        if "error" in reply:
            cls = _errors().get(str(reply["error"]), OSError)
            raise cls(reply.get("errno"), reply.get("strerror"), path)
        if "bytes" in reply:
            return io.BytesIO(bytes.fromhex(reply["bytes"]))
        stream = io.StringIO(str(reply.get("text", "")))
        stream.name = path
        return stream

    return open


def input_function(ctx: Context) -> Callable[..., str]:
    """``input``: each line read is a journaled call."""

    def input(prompt: Any = "") -> str:
        env = ctx.journaled()
        if env is None:
            return builtins.input(prompt)

        def perform() -> tuple[Any, int]:
            try:
                return {"line": builtins.input(prompt)}, 0
            except EOFError:
                return {"eof": True}, 0

        reply, _ = env.boundary.call(INPUT_CALL, {"prompt": str(prompt)}, perform)
        if not isinstance(reply, dict) or reply.get("eof"):
            raise EOFError
        return str(reply.get("line", ""))

    return input


def print_function(ctx: Context) -> Callable[..., None]:
    """``print``: silent in replay (the live run showed it already)."""

    def print(*args: Any, **kwargs: Any) -> None:
        if ctx.quiet:
            return
        stream = getattr(ctx.live, "stdout", None)
        if stream is not None and kwargs.get("file") is None:
            kwargs["file"] = stream
        builtins.print(*args, **kwargs)

    return print


# ----------------------------------------------------------------------- ollama


class Response(dict[str, Any]):
    """An ``ollama`` response: subscriptable (``r["message"]["content"]``, ``r.get``) and
    with attributes (``r.message.content``), as the official client's models are."""

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None


class ResponseError(Exception):
    """What the ``ollama`` client raises for a failed call (here: a journaled error)."""

    def __init__(self, error: str, status_code: int = -1) -> None:
        super().__init__(error)
        self.error = error
        self.status_code = status_code


def _messages(messages: Any) -> list[dict[str, str]]:
    out = []
    for m in messages or ():
        get = m.get if isinstance(m, dict) else lambda k, d=None, m=m: getattr(m, k, d)
        out.append({"role": str(get("role", "user")), "content": str(get("content", "") or "")})
    return out


def ollama_module(ctx: Context) -> types.ModuleType:
    """``ollama`` whose ``chat`` and ``generate`` are journaled calls."""
    m = types.ModuleType("ollama", "replaykit's journaled stand-in for the ollama client")
    m.__dict__["_ctx"] = ctx

    def _ask(api: str, request: dict[str, Any]) -> dict[str, Any]:
        env = ctx.journaled()
        if env is None:
            raise RuntimeError(f"ollama.{api}() outside a reaction is not journaled")
        live = ctx.live

        def perform() -> tuple[Any, int]:
            assert live is not None  # a replay never performs
            return live.llm(api, request)

        reply, _ = env.boundary.call(
            CHAT_CALL if api == "chat" else GENERATE_CALL, request, perform
        )
        if not isinstance(reply, dict):
            raise ResponseError("journaled reply is not an object")
        if reply.get("error"):
            raise ResponseError(str(reply["error"]))
        return reply

    def _stats(model: str, reply: dict[str, Any]) -> dict[str, Any]:
        return {
            "model": model,
            "created_at": "",
            "done": True,
            "done_reason": "stop",
            "total_duration": int(reply.get("latency_ns", 0)),
            "eval_count": len(reply.get("tokens", ())),
        }

    def chat(
        model: str = "",
        messages: Any = None,
        *,
        stream: bool = False,
        format: Any = None,
        options: Any = None,
        keep_alive: Any = None,
        **kwargs: Any,
    ) -> Any:
        request = {
            "model": str(model),
            "messages": _messages(messages),
            "options": dict(options or {}),
            "format": format if isinstance(format, str | dict | type(None)) else str(format),
        }
        reply = _ask("chat", request)
        text = str(reply.get("text", ""))
        if stream:
            return _stream_chat(model, reply)
        return Response(
            message=Response(role="assistant", content=text), **_stats(str(model), reply)
        )

    def _stream_chat(model: str, reply: dict[str, Any]) -> Iterator[Response]:
        for piece, _offset in reply.get("tokens", ()):
            yield Response(
                model=model, message=Response(role="assistant", content=piece), done=False
            )
        yield Response(message=Response(role="assistant", content=""), **_stats(model, reply))

    def generate(
        model: str = "",
        prompt: str = "",
        *,
        system: str | None = None,
        stream: bool = False,
        options: Any = None,
        format: Any = None,
        **kwargs: Any,
    ) -> Any:
        request = {
            "model": str(model),
            "messages": ([{"role": "system", "content": str(system)}] if system else [])
            + [{"role": "user", "content": str(prompt)}],
            "options": dict(options or {}),
            "format": format if isinstance(format, str | dict | type(None)) else str(format),
        }
        reply = _ask("generate", request)
        text = str(reply.get("text", ""))
        if stream:
            pieces = [
                Response(model=model, response=p, done=False) for p, _ in reply.get("tokens", ())
            ]
            return iter([*pieces, Response(response="", **_stats(str(model), reply))])
        return Response(response=text, **_stats(str(model), reply))

    class Client:
        """``ollama.Client``: the same journaled calls (the host is the backend's)."""

        def __init__(self, host: str | None = None, **kwargs: Any) -> None:
            self.host = host

        def chat(self, *args: Any, **kwargs: Any) -> Any:
            return _chat(*args, **kwargs)

        def generate(self, *args: Any, **kwargs: Any) -> Any:
            return _generate(*args, **kwargs)

    _chat, _generate = chat, generate

    m.chat = chat  # type: ignore[attr-defined]
    m.generate = generate  # type: ignore[attr-defined]
    m.Client = Client  # type: ignore[attr-defined]
    m.ResponseError = ResponseError  # type: ignore[attr-defined]
    m.RequestError = ResponseError  # type: ignore[attr-defined]
    m.ChatResponse = Response  # type: ignore[attr-defined]
    m.GenerateResponse = Response  # type: ignore[attr-defined]
    return m


# ---------------------------------------------------------------------- builtins


def program_builtins(ctx: Context) -> dict[str, Any]:
    """The ``__builtins__`` of an LF program's module."""
    proxies: dict[str, types.ModuleType] = {}
    makers = {
        "time": time_module,
        "random": random_module,
        "os": os_module,
        "sys": sys_module,
        "ollama": ollama_module,
    }

    def proxy(name: str) -> types.ModuleType:
        m = proxies.get(name)
        if m is None:
            m = proxies[name] = makers[name](ctx)
        return m

    real_import = builtins.__import__

    def __import__(
        name: str,
        globals: Any = None,
        locals: Any = None,
        fromlist: Any = (),
        level: int = 0,
    ) -> Any:
        if level == 0:
            top, dot, _ = name.partition(".")
            if top in makers:
                if not dot:
                    return proxy(top)
                module = real_import(name, globals, locals, fromlist, level)
                return module if fromlist else proxy(top)
        return real_import(name, globals, locals, fromlist, level)

    b = dict(builtins.__dict__)
    b["__import__"] = __import__
    b["open"] = open_function(ctx)
    b["input"] = input_function(ctx)
    b["print"] = print_function(ctx)
    b["_lf_proxy"] = proxy
    return b
