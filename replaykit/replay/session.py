"""Replay of an allow-listed program from its trace.

:func:`replay` rebuilds the program from a trace's manifest and runs it again from the
recorded inputs, never touching a backend. Recording is :mod:`replaykit.trace.recording`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from .. import programs
from ..errors import ReplayKitError
from ..journal.boundary import JournalBoundary, ReplaySource, Sink, Source
from ..journal.guard import guarded
from ..reactor import Environment, Observer, SimulatedClock, Tag
from ..trace.reader import Trace, TraceError

T = TypeVar("T")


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
    raises :class:`~replaykit.journal.guard.DeterminismLeak`.
    """
    env, spec = replay_environment(
        trace, observer=observer, source=source, config=config, sink=sink
    )
    with guarded(env, guard, spec.modules):
        env.run(until=replay_end(trace) if until is None else until)
    return env
