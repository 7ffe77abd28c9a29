"""The allow-list of programs a trace may name.

A trace says which program it ran by id; replaykit rebuilds it only if that id is
registered here by code. Nothing in a trace is imported by name, so a crafted trace cannot
make replaykit load a module of its choosing.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ReplayKitError
from .reactor import Reactor


class UnknownProgram(ReplayKitError):
    """A trace names a program outside the allow-list."""

    def __init__(self, program: str, allowed: list[str]) -> None:
        super().__init__(
            f"trace names program {program!r}, which is not an installed scenario program "
            f"(allowed: {', '.join(allowed) or 'none'})"
        )


@dataclass(frozen=True)
class Built:
    """A program ready to run, with the run options it needs."""

    main: Reactor
    timeout: int | None = None
    keepalive: bool = False


#: ``build(config, live)``: ``live`` is the backend for a live run, None in replay.
Builder = Callable[[Mapping[str, Any], Any], Built]


@dataclass(frozen=True)
class ProgramSpec:
    """An allow-listed program: its id, its builder, the modules its source digest covers."""

    id: str
    build: Builder
    modules: tuple[str, ...]
    #: Ports whose string values are also written as ``foxglove.Log`` messages.
    log_ports: frozenset[str] = frozenset()
    #: The external call counterfactual edits address by default (e.g. ``llm``).
    primary_call: str = ""
    #: ``with_deadline(config, ns) -> config`` for a what-if or sweep on the deadline.
    with_deadline: Callable[[Mapping[str, Any], int], dict[str, Any]] | None = None
    #: ``fill(config) -> fill(name, request, recorded_duration) -> (reply, duration)``: the
    #: declared model that answers questions a recorded trace cannot.
    fill: (
        Callable[[Mapping[str, Any]], Callable[[str, Any, int | None], tuple[Any, int]]] | None
    ) = None
    #: How that model is named in outputs and manifests.
    fill_name: str = "declared model"
    #: A fresh observer with ``summary() -> dict``: the outcome a what-if compares.
    outcome: Callable[[], Any] | None = None
    #: ``verdict(summary) -> str``: the outcome class a sweep bisects on.
    verdict: Callable[[dict[str, Any]], str] | None = None

    def attachments(self) -> list[tuple[str, str, bytes]]:
        """Files a trace of this program carries for inspection: (name, media type, bytes)."""
        return []

    def source_digest(self) -> str:
        """SHA-256 over the source files of the program's modules."""
        h = hashlib.sha256()
        for name in self.modules:
            spec = importlib.util.find_spec(name)
            if spec is None or spec.origin is None:
                continue
            origin = Path(spec.origin)
            files = sorted(origin.parent.glob("*.py")) if origin.name == "__init__.py" else [origin]
            for f in files:
                h.update(f.name.encode())
                h.update(f.read_bytes())
        return h.hexdigest()


_REGISTRY: dict[str, ProgramSpec] = {}
# Modules that register built-in programs when imported; fixed in code, never from a trace.
_BUILTIN_MODULES = (
    "replaykit.examples.oracle",
    "replaykit.coach.registration",
    "replaykit.calibrate",
)


def register(spec: ProgramSpec) -> ProgramSpec:
    """Add a program to the allow-list (library users may register their own)."""
    _REGISTRY[spec.id] = spec
    return spec


def _load_builtins() -> None:
    for module in _BUILTIN_MODULES:
        try:
            importlib.import_module(module)
        except ImportError:
            pass


def get(program_id: str) -> ProgramSpec:
    """The allow-listed program ``program_id``, or :class:`UnknownProgram`."""
    if program_id not in _REGISTRY:
        _load_builtins()
    spec = _REGISTRY.get(program_id)
    if spec is None:
        if program_id.startswith("lf:"):
            # An LF program is allowed only as the file the user names (replaykit.lf).
            from .lf.registration import missing_source

            raise missing_source(program_id)
        raise UnknownProgram(program_id, sorted(_REGISTRY))
    return spec


def known() -> list[str]:
    """Ids of every allow-listed program."""
    _load_builtins()
    return sorted(_REGISTRY)
