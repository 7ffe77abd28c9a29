"""Scripted runs: a journal written down in advance, recorded into a real trace.

A :class:`Script` lists what the outside world did in a run that happened elsewhere (a log
of another runtime, a hand-written scenario, a test): the reply and duration of each
external call, the physical-clock readings, the physical actions. :meth:`Script.record`
runs the program against it and writes an ordinary trace, which ``replay verify`` then
proves like any live recording: the script only answers the boundary's questions, the
program computes everything else.

- **Calls** are matched by name, and either by tag (``at=``: the k-th call of that name at
  that tag) or in order (the k-th call of that name not scripted by tag). ``otherwise``
  answers the calls of a name that nothing else answers; ``perform`` lets the program answer
  them itself, as in a live run (e.g. a scripted driver whose actions the program knows).
- **Clock readings** are matched by tag and, optionally, reason (``deadline``,
  ``check_deadline``, ``read``). A reading the script does not give is *inferred*: the last
  reading plus the durations of the calls since, but never earlier than the tag's logical
  time (the runtime waits for physical time to reach a tag). :attr:`ScriptedSource.inferred`
  lists them, so an importer can say how many readings it had to infer.
- **Physical actions** are delivered at the tags the script gives.

A tagged answer or a clock reading that the run never asked for, and a call the script
cannot answer, are a :class:`ScriptMismatch` (exit code 1): the script and the program
disagree about the run. Answers in order are a supply: a run may leave some unused.
"""

from __future__ import annotations

import random as _random
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any

from ..journal.boundary import (
    JournalBoundary,
    JournalDivergence,
    Key,
    Plain,
    Source,
)
from ..journal.canonical import roundtrip
from ..reactor import Environment, Observer, SimulatedClock, Tag
from ..trace.recording import RunResult, record

#: A tag, or a logical time in ns (microstep 0).
At = Tag | int


class ScriptMismatch(JournalDivergence):
    """The script and the program disagree: an unanswerable call, or an unused entry.

    ``call`` names the call the script could not answer (None for an unused entry).
    """

    def __init__(
        self,
        message: str,
        tag: Tag | None,
        reaction: str,
        expected: Any,
        actual: Any,
        call: str | None = None,
    ) -> None:
        super().__init__(message, tag, reaction, expected, actual)
        self.call = call


def _tag(at: At) -> Tag:
    if isinstance(at, Tag):
        return at
    if isinstance(at, bool) or not isinstance(at, int):
        raise TypeError(f"at must be a Tag or a time in ns, not {type(at).__name__}")
    return Tag(at, 0)


@dataclass
class _Answer:
    reply: Any
    duration: int
    used: bool = False


@dataclass
class _Reading:
    value: int
    reason: str | None
    used: bool = False


def _fresh(table: Mapping[Any, list[Any]]) -> dict[Any, list[Any]]:
    """A copy of a table of answers or readings, none used yet: a source's own state."""
    return {k: [replace(x, used=False) for x in v] for k, v in table.items()}


class Script:
    """The inputs of one run, written down: a journal builder.

    ``name`` labels the scripted answers in the trace (a call's ``source`` is
    ``model:<name>``); ``seed`` seeds the random draws.
    """

    def __init__(self, name: str = "script", seed: int = 0) -> None:
        self.name = name
        self.seed = seed
        self._tagged: dict[tuple[Tag, str], list[_Answer]] = {}
        self._ordered: dict[str, list[_Answer]] = {}
        self._otherwise: dict[str, tuple[Any, int]] = {}
        self._performed: set[str] = set()
        self._readings: dict[Tag, list[_Reading]] = {}
        self._physical: list[Plain] = []

    # ------------------------------------------------------------- building

    def call(self, name: str, reply: Any, duration_ns: int = 0, *, at: At | None = None) -> Script:
        """Answer a call named ``name`` with ``reply``, taking ``duration_ns``.

        With ``at``, the next call of that name at that tag; without, the next call of that
        name that no tagged answer covers.
        """
        answer = _Answer(roundtrip(reply)[0], _duration(duration_ns))
        if at is None:
            self._ordered.setdefault(name, []).append(answer)
        else:
            self._tagged.setdefault((_tag(at), name), []).append(answer)
        return self

    def otherwise(self, name: str, reply: Any, duration_ns: int = 0) -> Script:
        """Answer every call named ``name`` that nothing else in the script answers."""
        self._otherwise[name] = (roundtrip(reply)[0], _duration(duration_ns))
        return self

    def perform(self, *names: str) -> Script:
        """Let the program answer calls of these names itself (its ``perform``), as live."""
        self._performed.update(names)
        return self

    def clock(self, at: At, value_ns: int, *, reason: str | None = None) -> Script:
        """The next physical-clock reading at tag ``at`` (of ``reason``, if given) reads
        ``value_ns`` (ns since the start of execution)."""
        if isinstance(value_ns, bool) or not isinstance(value_ns, int) or value_ns < 0:
            raise ValueError(f"a clock reading is a non-negative int of ns, got {value_ns!r}")
        self._readings.setdefault(_tag(at), []).append(_Reading(value_ns, reason))
        return self

    def physical(self, action: str, at: At, value: Any = None) -> Script:
        """The physical action named ``action`` (its fully qualified name) occurs, and is
        assigned tag ``at``."""
        tag = _tag(at)
        self._physical.append(
            {
                "kind": "physical",
                "action": action,
                "time": tag.time,
                "microstep": tag.microstep,
                "value": roundtrip(value)[0],
            }
        )
        return self

    @property
    def has_readings(self) -> bool:
        """Whether the script gives any clock reading (else every reading is inferred)."""
        return bool(self._readings)

    # ------------------------------------------------------------- running

    def source(self) -> ScriptedSource:
        """A fresh journal source answering from this script (one per run)."""
        return ScriptedSource(self)

    def run(
        self, program_id: str, config: Mapping[str, Any], *, observer: Observer | None = None
    ) -> tuple[Environment, ScriptedSource]:
        """Run ``program_id`` with ``config`` against this script without recording it.

        Returns the finished environment (``env.main`` is the program) and the source.
        """
        from .. import programs

        built = programs.get(program_id).build(config, None)
        source = self.source()
        env = Environment(
            built.main,
            timeout=built.timeout,
            keepalive=built.keepalive,
            clock=SimulatedClock(),
            boundary=JournalBoundary(source),
            observer=observer,
        )
        env.run()
        return env, source

    def record(
        self,
        program_id: str,
        config: Mapping[str, Any],
        path: str,
        *,
        observer: Observer | None = None,
        origin: Mapping[str, Any] | None = None,
        command: str = "",
    ) -> tuple[RunResult, ScriptedSource]:
        """Run ``program_id`` with ``config`` against this script; write the trace to ``path``.

        Returns the run's :class:`~replaykit.trace.recording.RunResult` and the source (its
        :attr:`~ScriptedSource.inferred` readings). The manifest's clock is ``real`` when the
        script gives clock readings (they are some physical clock's), else ``simulated``.
        """
        source = self.source()
        result = record(
            program_id,
            config,
            path,
            live=None,
            source=source,
            simulated=True,
            manifest_clock="real" if self.has_readings else "simulated",
            backend={"kind": "script", "name": self.name},
            observer=observer,
            origin=origin,
            command=command,
        )
        return result, source


def _duration(duration_ns: int) -> int:
    if isinstance(duration_ns, bool) or not isinstance(duration_ns, int) or duration_ns < 0:
        raise ValueError(f"a duration is a non-negative int of ns, got {duration_ns!r}")
    return duration_ns


class ScriptedSource(Source):
    """Answers a run's questions from a :class:`Script`; see the module docstring."""

    name = "script"

    def __init__(self, script: Script) -> None:
        self.script = script
        self.name = script.name
        self._rng = _random.Random(script.seed)
        self._next: dict[str, int] = {}
        #: Keys of the clock readings the script did not give, inferred (see the module).
        self.inferred: list[Key] = []
        #: Every call the program made: (key, name, request).
        self.asked: list[tuple[Key, str, Any]] = []
        self._tagged: dict[tuple[Tag, str], list[_Answer]] = _fresh(script._tagged)
        self._ordered: dict[str, list[_Answer]] = _fresh(script._ordered)
        self._readings: dict[Tag, list[_Reading]] = _fresh(script._readings)

    @property
    def accepts_physical(self) -> bool:
        # The script is the world: physical actions come from it, not from the program.
        return False

    def physical_entries(self) -> Iterable[Plain]:
        return list(self.script._physical)

    def clock(self, key: Key, reason: str) -> int:
        for r in self._readings.get(Tag(key[0], key[1]), ()):
            if not r.used and r.reason in (None, reason):
                r.used = True
                clock = self.boundary.env.clock
                if isinstance(clock, SimulatedClock):
                    clock.set(r.value)  # later estimates start from this reading
                return r.value
        # The simulated clock: the last reading, plus the call durations (and declared
        # elapses) since, and never before the tag (the scheduler waits for it).
        now: int = self.boundary.env.clock.now()
        self.inferred.append(key)
        return now

    def call(
        self,
        key: Key,
        name: str,
        request: Any,
        request_digest: str,
        perform: Callable[[], tuple[Any, int]],
    ) -> tuple[Any, int, str]:
        self.asked.append((key, name, request))
        s = self.script
        origin = f"model:{s.name}"
        answer = next(
            (a for a in self._tagged.get((Tag(key[0], key[1]), name), ()) if not a.used), None
        )
        if answer is None:
            k = self._next.get(name, 0)
            ordered = self._ordered.get(name, [])
            if k < len(ordered):
                answer = ordered[k]
                self._next[name] = k + 1
        if answer is not None:
            answer.used = True
            reply, duration = answer.reply, answer.duration
        elif name in s._otherwise:
            reply, duration = s._otherwise[name]
        elif name in s._performed:
            reply, duration = perform()
            duration, origin = int(duration), "live"
        else:
            raise ScriptMismatch(
                f"the script has no answer for call {name}",
                Tag(key[0], key[1]),
                key[2],
                "a scripted answer",
                f"call {name}",
                call=name,
            )
        return reply, duration, origin

    def random(self, key: Key, name: str) -> float:
        return self._rng.random()

    def finish(self) -> None:
        left: list[tuple[Tag, str]] = []
        for (tag, name), answers in self._tagged.items():
            left += [(tag, f"an answer to call {name}") for a in answers if not a.used]
        for tag, readings in self._readings.items():
            left += [
                (tag, f"a clock reading ({r.reason or 'any'})") for r in readings if not r.used
            ]
        if left:
            tag, what = min(left)
            raise ScriptMismatch(
                f"the run never asked for {len(left)} scripted inputs; first",
                tag,
                "",
                what,
                "no such question",
            )
