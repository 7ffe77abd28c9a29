"""Live recording and replay of an allow-listed program.

:func:`record` runs a program live (or against a model source) through the journal
boundary and writes everything to a trace. :func:`replay` rebuilds the program from a
trace's manifest and runs it again from the recorded inputs, never touching a backend.
"""

from __future__ import annotations

import datetime
import platform
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

from .. import __version__, programs
from ..errors import ReplayKitError
from ..journal.boundary import JournalBoundary, LiveSource, ReplaySource, Sink, Source
from ..journal.entries import Manifest, Program, Summary
from ..reactor import Environment, Observer, Observers, RealClock, SimulatedClock, Tag
from ..trace.format import FORMAT_VERSION
from ..trace.reader import Trace, TraceError
from ..trace.recorder import Recorder
from .guard import guarded

T = TypeVar("T")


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
    **manifest_extra: Any,
) -> RunResult:
    """Run ``program_id`` with ``config`` and record it to ``path``.

    ``live`` is handed to the program's builder (its backend). ``source`` answers the
    boundary (default: live). ``simulated`` picks the simulated clock (virtual time, the
    CLI's ``--fast``) over the real one (waits for physical time, LF's default).
    ``guard`` runs the reactions under the determinism guard (``replay run --guard``).
    ``manifest_clock`` overrides what the manifest says produced the clock readings (a
    scripted source's readings come from some physical clock though the run is simulated).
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
    recorder = Recorder(path, manifest, log_ports=spec.log_ports, attachments=spec.attachments())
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


#: What a program's builder raises on a config of the wrong shape (``int("x")``, a list
#: where a table belongs, ``int(float("inf"))``): the trace is unusable, not the replay wrong.
_CONFIG_ERRORS = (ValueError, TypeError, KeyError, IndexError, AttributeError, ArithmeticError)


def on_trace_data(fn: Callable[[], T], path: str, what: str) -> T:
    """``fn()``, with any rejection of the trace's data turned into a :class:`TraceError`.

    Every builder, fill model or outcome a command constructs from a trace's manifest goes
    through here, so a config the program rejects is unusable input (exit 2), never a bug.
    """
    try:
        return fn()
    except ReplayKitError as e:  # e.g. a scenario table that fails validation
        raise TraceError(path, f"{what}: {e}") from None
    except _CONFIG_ERRORS as e:
        text = str(e).splitlines()[0][:120] if str(e) else ""
        raise TraceError(
            path, f"{what}: {type(e).__name__}" + (f": {text}" if text else "")
        ) from None


def build_from_trace(
    spec: programs.ProgramSpec, config: Mapping[str, Any], path: str, what: str = "manifest"
) -> programs.Built:
    """Build a replay's program (no backend); a config it rejects is a :class:`TraceError`."""
    return on_trace_data(
        lambda: spec.build(config, None), path, f"{what} config does not build program {spec.id}"
    )


def replay_environment(
    trace: Trace,
    *,
    observer: Observer | None = None,
    source: Source | None = None,
    config: Mapping[str, Any] | None = None,
    sink: Sink | None = None,
) -> tuple[Environment, programs.ProgramSpec]:
    """The program of ``trace`` rebuilt from its manifest, ready to replay (not yet run).

    ``source`` answers the boundary (default: the trace's journal, held to its rules);
    ``sink`` receives every journal entry the replay consumes, as a recorder would.
    """
    m = trace.manifest
    spec = programs.get(m.program.id)
    built = build_from_trace(spec, config if config is not None else m.config, trace.path)
    boundary = JournalBoundary(source or ReplaySource(trace.entries, clock=m.clock), sink=sink)
    env = Environment(
        built.main,
        timeout=built.timeout,
        keepalive=built.keepalive,
        fast=False,
        clock=SimulatedClock(),
        boundary=boundary,
        observer=observer,
    )
    return env, spec


def replay_end(trace: Trace) -> Tag | None:
    """Where a replay of ``trace`` stops: at its natural end if the recording ended
    normally, else after the trace's last complete tag (without shutdown)."""
    complete = trace.summary is not None and trace.summary.complete
    return None if complete else trace.end_tag


def replay(
    trace: Trace,
    *,
    observer: Observer | None = None,
    source: Source | None = None,
    config: Mapping[str, Any] | None = None,
    until: Tag | None = None,
    guard: bool = True,
    sink: Sink | None = None,
) -> Environment:
    """Re-run the program of ``trace`` from its journal (or from ``source``).

    It runs to where the recording ended (:func:`replay_end`), or to ``until``. With
    ``guard`` (the default) a reaction that reads the world outside the journal boundary
    raises :class:`~replaykit.replay.guard.DeterminismLeak`.
    """
    env, spec = replay_environment(
        trace, observer=observer, source=source, config=config, sink=sink
    )
    with guarded(env, guard, spec.modules):
        env.run(until=replay_end(trace) if until is None else until)
    return env
