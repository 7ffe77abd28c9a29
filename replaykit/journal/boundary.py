"""The journal boundary: every nondeterministic observation, keyed and recorded.

:class:`JournalBoundary` plugs into the executor's boundary hook. For each crossing it
computes the key (tag, reaction, index), asks its :class:`Source` for the answer, and hands
the resulting entry to a sink (the recorder). Three sources share one interface:

- :class:`LiveSource` performs the call and reads the real or simulated clock;
- :class:`ReplaySource` answers from a journal and reports any divergence precisely;
- :class:`ModelSource` asks a model (scripted values, a fuzzing strategy, a what-if edit).
"""

from __future__ import annotations

import hashlib
import random as _random
from collections.abc import Callable, Iterable
from typing import Any

from ..errors import ReplayKitError
from ..reactor import Boundary, PhysicalAction, Tag
from ..reactor.tag import format_time
from .canonical import encode, roundtrip, string
from .entries import Entry
from .records import call_entry, clock_entry, physical_entry, random_entry

Key = tuple[int, int, str, int]
#: Receives each journal entry as (topic, logical time, canonical bytes).
Sink = Callable[[str, int, bytes], None]
#: A journal entry as plain data (the JSON of one of the models in ``entries``).
Plain = dict[str, Any]


class JournalDivergence(ReplayKitError):
    """A replayed program asked something different, more or less than was recorded."""

    exit_code = 1

    def __init__(self, what: str, tag: Tag | None, reaction: str, expected: Any, actual: Any):
        self.what = what
        self.tag = tag
        self.reaction = reaction
        self.expected = expected
        self.actual = actual
        where = f" at tag {tag}" if tag is not None else ""
        who = f" in {reaction}" if reaction else ""
        super().__init__(f"{what}{where}{who}: expected {expected}, got {actual}")


def _diverge(what: str, key: Key, expected: Any, actual: Any) -> JournalDivergence:
    """A divergence at journal key ``key``: its tag and its reaction."""
    return JournalDivergence(what, Tag(key[0], key[1]), key[2], expected, actual)


def describe_key(key: Key) -> str:
    """Human form of a journal key."""
    return f"({format_time(key[0])}, {key[1]}) {key[2] or '<outside reactions>'} #{key[3]}"


class Source:
    """Answers the boundary's questions. Subclasses decide how."""

    name = "source"

    def bind(self, boundary: JournalBoundary) -> None:
        """Attach to the boundary (and through it the environment)."""
        self.boundary = boundary

    def clock(self, key: Key, reason: str) -> int:
        """Physical time for the read at ``key``."""
        raise NotImplementedError

    def call(
        self,
        key: Key,
        name: str,
        request: Any,
        request_digest: str,
        perform: Callable[[], tuple[Any, int]],
    ) -> tuple[Any, int, str]:
        """Answer a call: (reply, duration_ns, origin)."""
        raise NotImplementedError

    def random(self, key: Key, name: str) -> float:
        """A random draw for ``key``."""
        raise NotImplementedError

    def physical_entries(self) -> Iterable[Plain]:
        """Physical actions to inject before the run (replay); none for live sources."""
        return ()

    @property
    def accepts_physical(self) -> bool:
        """Whether physical actions scheduled during the run are real (live) or replayed."""
        return True

    def finish(self) -> None:
        """The run ended."""


class LiveSource(Source):
    """The real world: the environment's clock, the real call, a seeded generator."""

    name = "live"

    def __init__(self, seed: int | None = None) -> None:
        self._rng = _random.Random(seed)

    def clock(self, key: Key, reason: str) -> int:
        return self.boundary.env.clock.now()

    def call(
        self,
        key: Key,
        name: str,
        request: Any,
        request_digest: str,
        perform: Callable[[], tuple[Any, int]],
    ) -> tuple[Any, int, str]:
        reply, duration = perform()
        return reply, int(duration), "live"

    def random(self, key: Key, name: str) -> float:
        return self._rng.random()


class ModelSource(LiveSource):
    """Answers calls with a model instead of performing them (fuzzing, what-if, tests).

    ``answer(key, name, request)`` returns ``(reply, duration_ns)``; the clock is the
    environment's (use a simulated clock, so modelled durations become lag).
    """

    def __init__(
        self,
        answer: Callable[[Key, str, Any], tuple[Any, int]],
        name: str = "model",
        seed: int | None = None,
    ) -> None:
        super().__init__(seed)
        self._answer = answer
        self.name = name

    def call(
        self,
        key: Key,
        name: str,
        request: Any,
        request_digest: str,
        perform: Callable[[], tuple[Any, int]],
    ) -> tuple[Any, int, str]:
        reply, duration = self._answer(key, name, request)
        return reply, int(duration), f"model:{self.name}"


class ReplaySource(Source):
    """Serves a recorded journal; any mismatch is a :class:`JournalDivergence`.

    ``entries`` are pydantic entries (from a trace) or their plain-data form. The journal
    is held to its rules: one entry per key, each call's ``request`` the one its
    ``request_digest`` names, and every entry consumed by the end of the run. ``clock``
    names how the recording read physical time, for one more rule: on the ``simulated``
    clock every reading must be what the simulated clock says after the recorded call
    durations (so a changed duration cannot hide); on the ``real`` clock readings never
    go backwards. ``None`` checks neither.
    """

    name = "replay"

    def __init__(self, entries: Iterable[Entry | Plain], clock: str | None = None) -> None:
        self._by_key: dict[Key, Plain] = {}
        self._physical: list[Plain] = []
        for e in entries:
            d = e if isinstance(e, dict) else e.model_dump()
            if d["kind"] == "physical":
                self._physical.append(d)
                continue
            key = (d["time"], d["microstep"], d["reaction"], d["index"])
            if key in self._by_key:
                raise _diverge(
                    f"the journal has two entries for {describe_key(key)}",
                    key,
                    _describe(self._by_key[key]),
                    _describe(d),
                )
            self._by_key[key] = d
        self._used: set[Key] = set()
        self._clock = clock
        self._last_reading = 0

    def _take(self, key: Key, kind: str, what: str, detail: str, label: str) -> Plain:
        entry = self._by_key.get(key)
        if entry is None:
            raise _diverge(
                f"extra {label}: the journal has no entry {describe_key(key)}",
                key,
                "nothing",
                label,
            )
        if entry["kind"] != kind or entry[what] != detail:
            raise _diverge(
                "different question",
                key,
                _describe(entry),
                label,
            )
        self._used.add(key)
        return entry

    def clock(self, key: Key, reason: str) -> int:
        entry = self._take(key, "clock", "reason", reason, f"clock read ({reason})")
        value: int = entry["value"]
        if self._clock == "simulated":
            now = self.boundary.env.clock.now()
            if value != now:
                raise _diverge(
                    f"clock read ({reason}) is not the simulated clock's reading",
                    key,
                    f"{now} ns (the simulated clock after the recorded call durations)",
                    f"{value} ns in the journal",
                )
        elif self._clock == "real" and value < self._last_reading:
            raise _diverge(
                f"clock read ({reason}) goes back in physical time",
                key,
                f"at least {self._last_reading} ns (the previous reading)",
                f"{value} ns",
            )
        self._last_reading = value
        return value

    def call(
        self,
        key: Key,
        name: str,
        request: Any,
        request_digest: str,
        perform: Callable[[], tuple[Any, int]],
    ) -> tuple[Any, int, str]:
        entry = self._take(key, "call", "name", name, f"call {name}")
        if entry["request_digest"] != request_digest:
            raise _diverge(
                f"call {name} with a different request",
                key,
                f"digest {entry['request_digest'][:12]}",
                f"digest {request_digest[:12]}",
            )
        # The program's request has this digest; the recorded one must be that request (a
        # request edited under its old digest is not), compared as data, not re-hashed.
        if entry["request"] != request or type(entry["request"]) is not type(request):
            recorded = hashlib.sha256(encode(entry["request"])).hexdigest()
            raise _diverge(
                f"call {name}: the recorded request is not the one its request_digest names",
                key,
                f"digest {request_digest[:12]}",
                f"digest {recorded[:12]} of the recorded request",
            )
        return entry["reply"], entry["duration_ns"], entry.get("source", "live")

    def random(self, key: Key, name: str) -> float:
        entry = self._take(key, "random", "name", name, f"random draw {name}")
        value: float = entry["value"]
        return value

    def physical_entries(self) -> Iterable[Plain]:
        return list(self._physical)

    @property
    def accepts_physical(self) -> bool:
        return False

    def unconsumed(self, until: Tag | None = None) -> list[Plain]:
        """Entries the run never asked for (up to ``until`` if given)."""
        left = [e for k, e in self._by_key.items() if k not in self._used]
        if until is not None:
            left = [e for e in left if (e["time"], e["microstep"]) <= until]
        return sorted(left, key=lambda e: (e["time"], e["microstep"], e["reaction"], e["index"]))

    def finish(self) -> None:
        # Every entry, after the last tag too: a journal holds what the run consumed.
        last = self.boundary.env.tag
        left = self.unconsumed() + [p for p in self._physical if (p["time"], p["microstep"]) > last]
        if left:
            first = min(left, key=lambda e: (e["time"], e["microstep"]))
            raise JournalDivergence(
                f"{len(left)} journal entries left unconsumed; first",
                Tag(first["time"], first["microstep"]),
                first.get("reaction", ""),
                _describe(first),
                "no such question",
            )


def _describe(entry: Plain) -> str:
    kind = entry["kind"]
    if kind == "clock":
        return f"clock read ({entry['reason']}) = {entry['value']}"
    if kind == "call":
        return f"call {entry['name']}"
    if kind == "random":
        return f"random draw {entry['name']}"
    return f"physical action {entry['action']}"


class JournalBoundary(Boundary):
    """The executor's boundary, keyed and journaled. ``sink`` receives every entry."""

    #: The crossings counted so far at ``_prefix`` (tag and reaction), and that reaction's
    #: name as a JSON literal: :meth:`_key` sets both at each new prefix.
    _count: int
    _reaction_json: str

    def __init__(self, source: Source, sink: Sink | None = None) -> None:
        super().__init__()
        self.source = source
        self.sink = sink
        self._prefix: tuple[int, int, str] | None = None
        source.bind(self)

    @property
    def accepts_physical(self) -> bool:  # type: ignore[override]
        return self.source.accepts_physical

    def bind(self, env: Any) -> None:
        super().bind(env)
        for p in self.source.physical_entries():
            action, tag = env_trigger(env, p["action"]), Tag(p["time"], p["microstep"])
            # Journaled like a live one, so a run recorded from a source's actions keeps them.
            env.inject(action, tag, self.physical_action(action, tag, p["value"]))

    def _sink_physical(self, action: str, tag: Tag, value: bytes) -> None:
        assert self.sink is not None
        self.sink(
            "/journal/physical",
            tag.time,
            physical_entry(tag.time, tag.microstep, string(action), value),
        )

    def _key(self) -> Key:
        env = self.env
        r = env.current_reaction
        tag = env.tag
        name = r.fqn if r is not None else ""
        prefix = (tag.time, tag.microstep, name)
        if prefix != self._prefix:
            self._prefix = prefix
            self._reaction_json = string(name)
            self._count = 0
        index = self._count
        self._count += 1
        return (tag.time, tag.microstep, name, index)

    def read_clock(self, reason: str) -> int:
        if reason == "physical_action":
            # Physical actions are journaled by the tag they are assigned, not this read.
            return self.env.clock.now()
        key = self._key()
        value = self.source.clock(key, reason)
        if self.sink is not None:
            self.sink(
                "/journal/clock",
                key[0],
                clock_entry(key[0], key[1], self._reaction_json, key[3], string(reason), value),
            )
        return value

    def call(
        self, name: str, request: Any, perform: Callable[[], tuple[Any, int]]
    ) -> tuple[Any, int]:
        key = self._key()
        request, request_bytes = roundtrip(request)
        request_digest = hashlib.sha256(request_bytes).hexdigest()
        reply, duration, origin = self.source.call(key, name, request, request_digest, perform)
        reply, reply_bytes = roundtrip(reply)
        if self.sink is not None:
            self.sink(
                "/journal/call",
                key[0],
                call_entry(
                    key[0],
                    key[1],
                    self._reaction_json,
                    key[3],
                    string(name),
                    request_digest,
                    request_bytes,
                    reply_bytes,
                    duration,
                    string(origin),
                ),
            )
        self.env.clock.advance(duration)
        return reply, duration

    def random(self, name: str) -> float:
        key = self._key()
        value = float(self.source.random(key, name))
        if self.sink is not None:
            self.sink(
                "/journal/random",
                key[0],
                random_entry(key[0], key[1], self._reaction_json, key[3], string(name), value),
            )
        return value

    def physical_action(self, action: PhysicalAction, tag: Tag, value: Any) -> Any:
        plain, data = roundtrip(value)
        if self.sink is not None:
            self._sink_physical(action.fqn, tag, data)
        return plain

    def finish(self) -> None:
        self.source.finish()


def env_trigger(env: Any, fqn: str) -> PhysicalAction:
    """Find the physical action named ``fqn`` in the environment's program."""
    for t in env.triggers:
        if t.fqn == fqn and isinstance(t, PhysicalAction):
            return t
    raise JournalDivergence("physical action not in program", None, "", fqn, "no such action")
