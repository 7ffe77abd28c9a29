"""The one protocol every LLM backend speaks.

A backend takes a :class:`ChatRequest` and returns a :class:`Reply` carrying the text, each
token with its arrival offset, the latency and, instead of raising, any error, and for a
server that reports them (Ollama), the server's own account of the generation
(:class:`ServerStats`). Replies are plain data with a JSON form (:meth:`Reply.to_json`),
because they cross the journal boundary: a live run records them and a replay serves them
back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable


@dataclass(frozen=True, slots=True)
class ChatRequest:
    """What the coach asks: a system and a user message, and generation options.

    ``values`` carries the runtime values the user message was rendered from, so a model
    backend (the policy) can answer without parsing text.
    """

    model: str
    system: str
    user: str
    temperature: float = 0.0
    num_predict: int = 30
    seed: int = 0
    values: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The request as JSON-compatible data (its digest identifies the question)."""
        return {
            "model": self.model,
            "system": self.system,
            "user": self.user,
            "temperature": self.temperature,
            "num_predict": self.num_predict,
            "seed": self.seed,
            "values": dict(self.values),
        }


@dataclass(frozen=True, slots=True)
class Token:
    """One streamed token and when it arrived, ns after the request was sent."""

    text: str
    offset_ns: int


#: Ollama's generation report, in the order its final record lists them: counts are tokens,
#: durations are ns on the server's clock.
STAT_FIELDS = (
    "total_duration",
    "load_duration",
    "prompt_eval_count",
    "prompt_eval_duration",
    "eval_count",
    "eval_duration",
)


@dataclass(frozen=True, slots=True)
class ServerStats:
    """What a server said about one generation, in Ollama's names (its final ``done`` record).

    ``done_reason`` is why generation stopped: ``stop`` (end of text), ``length`` (cut at
    ``num_predict``), ``load``/``unload`` (no generation). ``load_duration`` is the time the
    server spent getting the model ready (a cold start shows here); ``total_duration`` is
    the server's whole handling time. These are the server's measurements, kept beside the
    call's latency (the client's, journaled as the call's duration), never instead of it.
    A field the server left out (Ollama omits zeros) is None.
    """

    done_reason: str | None = None
    total_duration: int | None = None
    load_duration: int | None = None
    prompt_eval_count: int | None = None
    prompt_eval_duration: int | None = None
    eval_count: int | None = None
    eval_duration: int | None = None

    @property
    def truncated(self) -> bool:
        """True if the reply was cut at ``num_predict``."""
        return self.done_reason == "length"

    def to_json(self) -> dict[str, Any]:
        """The fields the server reported (None ones left out), as recorded in a trace."""
        data: dict[str, Any] = {}
        if self.done_reason is not None:
            data["done_reason"] = self.done_reason
        for name in STAT_FIELDS:
            value = getattr(self, name)
            if value is not None:
                data[name] = value
        return data

    @classmethod
    def from_json(cls, data: Any) -> ServerStats:
        """Rebuild from :meth:`to_json` output; raises ValueError if malformed."""
        if not isinstance(data, dict):
            raise ValueError("server stats must be an object")
        unknown = set(data) - {"done_reason", *STAT_FIELDS}
        if unknown:
            raise ValueError(f"unknown server stat {sorted(unknown)[0]!r}")
        reason = data.get("done_reason")
        if reason is not None and not isinstance(reason, str):
            raise ValueError("done_reason must be a string")
        values: dict[str, int | None] = {}
        for name in STAT_FIELDS:
            value = data.get(name)
            if value is not None and (
                not isinstance(value, int) or isinstance(value, bool) or value < 0
            ):
                raise ValueError(f"{name} must be a non-negative integer")
            values[name] = value
        return cls(reason, **values)


@dataclass(frozen=True, slots=True)
class Reply:
    """A backend's answer. ``error`` is set (and ``text`` may be partial) if the call failed.

    ``server`` is the server's report of the generation, when it sent one.
    """

    text: str
    tokens: tuple[Token, ...] = ()
    latency_ns: int = 0
    error: str | None = None
    server: ServerStats | None = None

    @property
    def ok(self) -> bool:
        """True if the call completed without error."""
        return self.error is None

    def to_json(self) -> dict[str, Any]:
        """JSON-compatible form, as recorded in a trace (``server`` only when reported)."""
        data: dict[str, Any] = {
            "text": self.text,
            "tokens": [[t.text, t.offset_ns] for t in self.tokens],
            "latency_ns": self.latency_ns,
            "error": self.error,
        }
        if self.server is not None:
            data["server"] = self.server.to_json()
        return data

    @classmethod
    def from_json(cls, data: Any) -> Reply:
        """Rebuild a reply from :meth:`to_json` output; raises ValueError if malformed."""
        if not isinstance(data, dict):
            raise ValueError("reply must be an object")
        text = data.get("text")
        latency = data.get("latency_ns")
        error = data.get("error")
        tokens = data.get("tokens", [])
        if not isinstance(text, str) or not isinstance(latency, int) or isinstance(latency, bool):
            raise ValueError("reply needs a string text and an integer latency_ns")
        if error is not None and not isinstance(error, str):
            raise ValueError("reply error must be a string or null")
        if not isinstance(tokens, list):
            raise ValueError("reply tokens must be a list")
        parsed = []
        for tok in tokens:
            if (
                not isinstance(tok, list)
                or len(tok) != 2
                or not isinstance(tok[0], str)
                or not isinstance(tok[1], int)
            ):
                raise ValueError("each token must be [text, offset_ns]")
            parsed.append(Token(tok[0], tok[1]))
        server = data.get("server")
        stats = None if server is None else ServerStats.from_json(server)
        return cls(text, tuple(parsed), latency, error, stats)


@runtime_checkable
class Backend(Protocol):
    """An LLM backend. ``complete`` never raises for a failed call: it returns an error."""

    #: Short backend kind: ``ollama``, ``embedded`` or ``policy``.
    kind: str

    def describe(self) -> dict[str, Any]:
        """Identity and options, for the trace manifest (model, host, options, version)."""
        ...

    def complete(self, request: ChatRequest) -> Reply:
        """Answer one request."""
        ...

    def close(self) -> None:
        """Release resources (model memory, HTTP sessions)."""
        ...
