"""Shared fixtures for the LLM backends: one embedded model per session, a coach request."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from replaykit.llm import BackendUnavailableError, ChatRequest, EmbeddedBackend, Reply
from replaykit.testing.ollama_server import OllamaServer

#: A stop-sign coach prompt in the shape of REFERENCE.md section 4.
COACH_SYSTEM = (
    "You are a driving coach for a car approaching a stop sign. Output exactly one line: "
    "TOKEN|Message. TOKEN is one of NONE, WARNING, ACTUATE. Message is one short sentence "
    "about stopping at the sign, with units. Rules: if distance_to_stop <= 25 m and "
    "speed > 2.5 m/s: ACTUATE. If 50 < distance_to_stop <= 60 m and (speed > 10 m/s or "
    "speed < 8 m/s): WARNING. If distance_to_stop >= 99 m and (speed > 12 m/s or "
    "speed < 8 m/s): WARNING. Otherwise output NONE|. Output nothing else."
)

#: The model name the test server offers.
MODEL = "smollm2:135m"


def _coach_request(**overrides: object) -> ChatRequest:
    """The coach's request at 20 m from the sign at 9.5 m/s (ACTUATE territory)."""
    fields: dict[str, object] = {
        "model": MODEL,
        "system": COACH_SYSTEM,
        "user": "distance_to_stop=20.00m speed=9.50m/s",
        "temperature": 0.0,
        "num_predict": 30,
        "seed": 0,
        "values": {"rd": 20.0, "v": 9.5},
    }
    fields.update(overrides)
    return ChatRequest(**fields)  # type: ignore[arg-type]


@pytest.fixture(scope="session")
def make_request() -> Callable[..., ChatRequest]:
    """Build the coach request, with fields overridden by keyword."""
    return _coach_request


@pytest.fixture(scope="session")
def embedded() -> Iterator[EmbeddedBackend]:
    """The SmolLM2 backend, loaded once for the whole session."""
    try:
        backend = EmbeddedBackend()
    except BackendUnavailableError as exc:
        pytest.skip(str(exc))
    backend.load()
    yield backend
    backend.close()


@pytest.fixture(scope="session")
def reference_reply(embedded: EmbeddedBackend) -> Reply:
    """The embedded model's answer to :func:`coach_request`, computed once."""
    return embedded.complete(_coach_request())


@pytest.fixture(scope="session")
def embedded_server(embedded: EmbeddedBackend) -> Iterator[str]:
    """An Ollama-compatible server backed by the session's embedded model; its base URL."""
    with OllamaServer(embedded, models=[MODEL]) as url:
        yield url
