"""replaykit: record-and-replay verification for reactor-model cyber-physical systems.

A run of a reactor program is a pure function of the program, its configuration and the
journal of nondeterministic inputs it observed. replaykit records that journal from live
runs into MCAP traces, replays it on a deterministic executor with Lingua Franca
semantics, and proves that a replay's outputs are bit-identical.

The names below are the public API (``docs/api.md`` teaches them around a small program):

- **writing a program**: :class:`Reactor` and the elements it declares (:class:`Input`,
  :class:`Output`, :class:`Timer`, :class:`LogicalAction`, :class:`PhysicalAction`,
  :class:`Mode`), tags and LF's time units;
- **running it**: :class:`Environment` with a :class:`Clock` and an :class:`Observer`;
- **naming it in traces**: :class:`ProgramSpec`, declared in the ``replaykit.programs``
  entry-point group (or :func:`register`-ed in process);
- **recording and proving**: :func:`record`, :func:`replay`, :func:`verify`, :func:`diff`,
  :func:`explain`, :func:`tamper`, :func:`read_trace`;
- **the journal's sources**: live, replay, model, and :class:`Script` (a journal written
  down in advance, e.g. imported from another runtime's log).

Each name is loaded on first use, so ``import replaykit`` stays cheap (the command line
and the pytest plugin import it at start-up).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# The subpackage ``replaykit.replay`` and the function ``replay`` share a name. Import the
# subpackage now, while it is empty of code, and free the attribute: from then on
# ``replaykit.replay`` is the function (loaded on first use), and importing the
# subpackage's modules never rebinds it.
from . import replay as _replay_subpackage  # noqa: F401

del replay  # noqa: F821

__version__ = "0.1.0"

__all__ = [
    "FOREVER",
    "HOUR",
    "MINUTE",
    "MSEC",
    "NSEC",
    "SEC",
    "USEC",
    "Built",
    "Clock",
    "Environment",
    "Input",
    "JournalBoundary",
    "JournalDivergence",
    "LiveSource",
    "LogicalAction",
    "Mode",
    "ModelSource",
    "Observer",
    "Observers",
    "Output",
    "PhysicalAction",
    "Port",
    "ProgramError",
    "ProgramSpec",
    "Reaction",
    "ReactionError",
    "Reactor",
    "RealClock",
    "ReplayKitError",
    "ReplaySource",
    "RunResult",
    "Script",
    "ScriptMismatch",
    "ScriptedSource",
    "SimulatedClock",
    "Source",
    "Tag",
    "Timer",
    "Trace",
    "TraceError",
    "ValidationError",
    "VerifyReport",
    "__version__",
    "diff",
    "explain",
    "format_time",
    "msec",
    "nsec",
    "parse_time",
    "read_trace",
    "record",
    "register",
    "replay",
    "sec",
    "tamper",
    "usec",
    "verify",
]

#: The module each public name is loaded from, on first use.
_HOMES: dict[str, tuple[str, ...]] = {
    "replaykit.reactor": (
        "FOREVER", "HOUR", "MINUTE", "MSEC", "NSEC", "SEC", "USEC", "Tag", "format_time",
        "msec", "nsec", "parse_time", "sec", "usec", "Reactor", "Input", "Output", "Port",
        "Timer", "LogicalAction", "PhysicalAction", "Mode", "Reaction", "Environment",
        "Clock", "RealClock", "SimulatedClock", "Observer", "Observers", "ReactionError",
    ),
    "replaykit.errors": ("ReplayKitError", "ValidationError"),
    "replaykit.programs": ("ProgramSpec", "Built", "register", "ProgramError"),
    "replaykit.trace.recording": ("record", "RunResult"),
    "replaykit.replay.session": ("replay",),
    "replaykit.replay.verify": ("verify", "VerifyReport"),
    "replaykit.replay.diff": ("diff",),
    "replaykit.replay.explain": ("explain",),
    "replaykit.trace.rewrite": ("tamper",),
    "replaykit.trace.reader": ("read_trace", "Trace", "TraceError"),
    "replaykit.journal.boundary": (
        "JournalBoundary", "Source", "LiveSource", "ReplaySource", "ModelSource",
        "JournalDivergence",
    ),
    "replaykit.replay.script": ("Script", "ScriptedSource", "ScriptMismatch"),
}  # fmt: skip
_EXPORTS = {name: module for module, names in _HOMES.items() for name in names}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'replaykit' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:
    from .errors import ReplayKitError, ValidationError
    from .journal.boundary import (
        JournalBoundary,
        JournalDivergence,
        LiveSource,
        ModelSource,
        ReplaySource,
        Source,
    )
    from .programs import Built, ProgramError, ProgramSpec, register
    from .reactor import (
        FOREVER,
        HOUR,
        MINUTE,
        MSEC,
        NSEC,
        SEC,
        USEC,
        Clock,
        Environment,
        Input,
        LogicalAction,
        Mode,
        Observer,
        Observers,
        Output,
        PhysicalAction,
        Port,
        Reaction,
        ReactionError,
        Reactor,
        RealClock,
        SimulatedClock,
        Tag,
        Timer,
        format_time,
        msec,
        nsec,
        parse_time,
        sec,
        usec,
    )
    from .replay.diff import diff
    from .replay.explain import explain
    from .replay.script import Script, ScriptedSource, ScriptMismatch
    from .replay.session import replay
    from .replay.verify import VerifyReport, verify
    from .trace.reader import Trace, TraceError, read_trace
    from .trace.recording import RunResult, record
    from .trace.rewrite import tamper
