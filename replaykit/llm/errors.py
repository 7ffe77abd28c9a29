"""How the LLM layer reports trouble.

Two kinds of trouble, kept apart on purpose:

* A backend that cannot exist (a missing optional dependency or model file, an unknown
  backend kind) is a programming or installation error. It raises a
  :class:`~replaykit.errors.ReplayKitError` subclass at construction, with a message that
  says what to install.
* A call that fails (refused connection, timeout, HTTP error, garbage, a reset stream) is
  an *input* to the program: it is returned as ``Reply(error=...)`` and recorded in the
  journal like any other reply. Its ``error`` is one line, ``"<kind>: <detail>"``, where
  ``kind`` is a :class:`FailureKind`; :func:`failure_kind` recovers the kind from a reply.
"""

from __future__ import annotations

from enum import StrEnum

from ..errors import ReplayKitError

#: Longest detail kept in a reply's error line; longer details are cut with an ellipsis.
MAX_DETAIL_CHARS = 200


class FailureKind(StrEnum):
    """Why a call failed; the prefix of a failed reply's ``error``."""

    CONNECT = "connect"  #: nothing listens at the host (connection refused, DNS)
    TIMEOUT = "timeout"  #: the server did not answer (or finish) in time
    HTTP = "http"  #: an HTTP error status other than 404
    NOT_FOUND = "not-found"  #: the server does not know the model (HTTP 404)
    SERVER = "server"  #: the server reported an error inside a 200 stream
    MALFORMED = "malformed"  #: the body is not the Ollama JSON (garbage, bad UTF-8)
    RESET = "reset"  #: the connection broke before the reply was complete
    EMPTY = "empty"  #: the reply completed with no text
    OVERLONG = "overlong"  #: the reply exceeded the backend's size limit
    BACKEND = "backend"  #: an in-process model failed (e.g. prompt longer than context)


def failure(kind: FailureKind, detail: object) -> str:
    """The one-line error text for a failed reply: ``"<kind>: <detail>"``."""
    line = " ".join(str(detail).split())
    if len(line) > MAX_DETAIL_CHARS:
        line = line[: MAX_DETAIL_CHARS - 3] + "..."
    return f"{kind.value}: {line}" if line else kind.value


def failure_kind(error: str | None) -> FailureKind | None:
    """The kind of a reply's ``error`` line, or None for a successful reply or unknown text."""
    if error is None:
        return None
    head = error.split(":", 1)[0]
    try:
        return FailureKind(head)
    except ValueError:
        return None


class BackendUnavailableError(ReplayKitError):
    """A backend cannot be built: an optional dependency or its model file is missing."""

    def __init__(self, backend: str, missing: str, install: str) -> None:
        self.backend = backend
        self.missing = missing
        self.install = install
        super().__init__(f"{backend} backend unavailable: {missing}; install with: {install}")


class UnknownBackendError(ReplayKitError):
    """``make_backend`` was asked for a kind (or a latency model) it does not know."""

    def __init__(self, what: str, name: str, known: list[str]) -> None:
        self.what = what
        self.name = name
        self.known = known
        super().__init__(f"unknown {what} {name!r}; expected one of: {', '.join(known)}")


class BackendConfigError(ReplayKitError):
    """A backend was configured inconsistently (e.g. a policy without a rule)."""

    def __init__(self, backend: str, problem: str) -> None:
        self.backend = backend
        self.problem = problem
        super().__init__(f"{backend} backend misconfigured: {problem}")
