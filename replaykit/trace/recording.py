"""Recording: run an allow-listed program live and write everything it observed to a trace.

:func:`record` builds a program from its spec and config, runs it (live, or against a model
or scripted source) through the journal boundary, and writes the manifest, the journal and
the outputs to an MCAP trace. :func:`make_manifest` is the manifest of any new trace (a
recording, a what-if, a shrunk case). Replaying a trace is :mod:`replaykit.replay.session`.
"""

from __future__ import annotations

import datetime
import platform
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from .. import __version__, programs
from ..journal.boundary import JournalBoundary, LiveSource, Source
from ..journal.entries import Manifest, Program, Summary
from ..journal.guard import guarded
from ..reactor import Environment, Observer, Observers, RealClock, SimulatedClock
from .format import FORMAT_VERSION
from .recorder import Recorder, Signer


def versions() -> dict[str, str]:
    """Versions recorded in every manifest."""
    import mcap
    import pydantic

    return {
        "replaykit": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "mcap": getattr(mcap, "__version__", "?"),
        "pydantic": pydantic.VERSION,
    }


@dataclass
class RunResult:
    """What a recorded run produced."""

    path: str
    summary: Summary
    env: Environment
    manifest: Manifest


def make_manifest(
    program_id: str,
    config: Mapping[str, Any],
    *,
    backend: Mapping[str, Any] | None = None,
    simulated: bool = True,
    fast: bool = True,
    timeout: int | None = None,
    keepalive: bool = False,
    command: str = "",
    fuzz: Mapping[str, Any] | None = None,
    edits: list[dict[str, Any]] | None = None,
    origin: Mapping[str, Any] | None = None,
) -> Manifest:
    """A manifest for a new trace of ``program_id``."""
    spec = programs.get(program_id)
    return Manifest(
        format_version=FORMAT_VERSION,
        program=Program(id=program_id, source_digest=spec.source_digest()),
        config=dict(config),
        backend=dict(backend or {}),
        clock="simulated" if simulated else "real",
        fast=fast,
        timeout_ns=timeout,
        keepalive=keepalive,
        versions=versions(),
        wall_clock_start=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        command=command or " ".join(["replay", *sys.argv[1:]]),
        fuzz=dict(fuzz) if fuzz is not None else None,
        edits=edits,
        origin=dict(origin) if origin is not None else None,
    )


def record(
    program_id: str,
    config: Mapping[str, Any],
    path: str,
    *,
    live: Any = True,
    source: Source | None = None,
    simulated: bool = True,
    backend: Mapping[str, Any] | None = None,
    observer: Observer | None = None,
    seed: int | None = None,
    guard: bool = False,
    manifest_clock: Literal["real", "simulated"] | None = None,
    sign: Signer | None = None,
    **manifest_extra: Any,
) -> RunResult:
    """Run ``program_id`` with ``config`` and record it to ``path``.

    ``live`` is handed to the program's builder as its ``backend``. ``source`` answers the
    boundary (default: live). ``simulated`` picks the simulated clock (virtual time, the
    CLI's ``--fast``) over the real one (waits for physical time, LF's default).
    ``guard`` runs the reactions under the determinism guard (``replay run --guard``).
    ``manifest_clock`` overrides what the manifest says produced the clock readings (a
    scripted source's readings come from some physical clock though the run is simulated).
    ``sign`` signs every flush checkpoint (``SigningKey.sign`` of
    :mod:`replaykit.trace.signing`, ``replay run --sign``).
    """
    spec = programs.get(program_id)
    built = spec.build(config, live)
    manifest = make_manifest(
        program_id,
        config,
        backend=backend,
        simulated=simulated if manifest_clock is None else manifest_clock == "simulated",
        fast=False,
        timeout=built.timeout,
        keepalive=built.keepalive,
        **manifest_extra,
    )
    recorder = Recorder(
        path, manifest, log_ports=spec.log_ports, attachments=spec.attachments(), sign=sign
    )
    boundary = JournalBoundary(source or LiveSource(seed), sink=recorder.entry)
    obs: Observer = recorder if observer is None else Observers(recorder, observer)
    clock = SimulatedClock() if simulated else RealClock()
    env = Environment(
        built.main,
        timeout=built.timeout,
        keepalive=built.keepalive,
        clock=clock,
        boundary=boundary,
        observer=obs,
    )
    try:
        with guarded(env, guard, spec.modules):
            env.run()
    finally:
        summary = recorder.finish()
    assert summary is not None
    return RunResult(path, summary, env, manifest)
