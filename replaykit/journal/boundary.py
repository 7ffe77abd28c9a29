"""The journal boundary: every nondeterministic observation, keyed and recorded.

:class:`JournalBoundary` plugs into the executor's boundary hook. For each crossing it
computes the key (tag, reaction, index), asks its :class:`Source` for the answer, and hands
the resulting entry to a sink (the recorder). Three sources share one interface:

- :class:`LiveSource` performs the call and reads the real or simulated clock;
- :class:`ReplaySource` answers from a journal and reports any divergence precisely;
- :class:`ModelSource` asks a model (scripted values, a fuzzing strategy, a what-if edit).
"""

from __future__ import annotations

import random as _random
from collections.abc import Callable, Iterable
from typing import Any

from ..errors import ReplayKitError
from ..reactor import Boundary, PhysicalAction, Tag
from ..reactor.tag import format_time
from .canonical import digest, roundtrip
from .entries import CallEntry, ClockEntry, Entry, PhysicalEntry, RandomEntry

Key = tuple[int, int, str, int]
Sink = Callable[[Entry], None]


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
        self, key: Key, name: str, request: Any, request_digest: str,
        perform: Callable[[], tuple[Any, int]],
    ) -> tuple[Any, int, str]:
        """Answer a call: (reply, duration_ns, origin)."""
        raise NotImplementedError

    def random(self, key: Key, name: str) -> float:
        """A random draw for ``key``."""
        raise NotImplementedError

    def physical_entries(self) -> Iterable[PhysicalEntry]:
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
        self, key: Key, name: str, request: Any, request_digest: str,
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
        self, key: Key, name: str, request: Any, request_digest: str,
        perform: Callable[[], tuple[Any, int]],
    ) -> tuple[Any, int, str]:
        reply, duration = self._answer(key, name, request)
        return reply, int(duration), f"model:{self.name}"


class ReplaySource(Source):
    """Serves a recorded journal; any mismatch is a :class:`JournalDivergence`."""

    name = "replay"

    def __init__(self, entries: Iterable[Entry]) -> None:
        self._by_key: dict[Key, Entry] = {}
        self._physical: list[PhysicalEntry] = []
        for e in entries:
            if isinstance(e, PhysicalEntry):
                self._physical.append(e)
            else:
                self._by_key[e.key] = e
        self._used: set[Key] = set()

    def _take(self, key: Key, what: str) -> Entry:
        entry = self._by_key.get(key)
        if entry is None:
            raise JournalDivergence(
                f"extra {what}: the journal has no entry {describe_key(key)}",
                Tag(key[0], key[1]), key[2], "nothing", what,
            )
        self._used.add(key)
        return entry

    def clock(self, key: Key, reason: str) -> int:
        entry = self._take(key, f"clock read ({reason})")
        if not isinstance(entry, ClockEntry) or entry.reason != reason:
            raise JournalDivergence(
                "different question", Tag(key[0], key[1]), key[2],
                _describe(entry), f"clock read ({reason})",
            )
        return entry.value

    def call(
        self, key: Key, name: str, request: Any, request_digest: str,
        perform: Callable[[], tuple[Any, int]],
    ) -> tuple[Any, int, str]:
        entry = self._take(key, f"call {name}")
        if not isinstance(entry, CallEntry) or entry.name != name:
            raise JournalDivergence(
                "different question", Tag(key[0], key[1]), key[2],
                _describe(entry), f"call {name}",
            )
        if entry.request_digest != request_digest:
            raise JournalDivergence(
                f"call {name} with a different request", Tag(key[0], key[1]), key[2],
                f"digest {entry.request_digest[:12]}", f"digest {request_digest[:12]}",
            )
        return entry.reply, entry.duration_ns, entry.source

    def random(self, key: Key, name: str) -> float:
        entry = self._take(key, f"random draw {name}")
        if not isinstance(entry, RandomEntry) or entry.name != name:
            raise JournalDivergence(
                "different question", Tag(key[0], key[1]), key[2],
                _describe(entry), f"random draw {name}",
            )
        return entry.value

    def physical_entries(self) -> Iterable[PhysicalEntry]:
        return list(self._physical)

    @property
    def accepts_physical(self) -> bool:
        return False

    def unconsumed(self, until: Tag | None = None) -> list[Entry]:
        """Entries the run never asked for (up to ``until`` if given)."""
        left = [e for k, e in self._by_key.items() if k not in self._used]
        if until is not None:
            left = [e for e in left if (e.time, e.microstep) <= until]
        return sorted(left, key=lambda e: (e.time, e.microstep, e.reaction, e.index))  # type: ignore[union-attr]

    def finish(self) -> None:
        env_tag = self.boundary.env.tag
        left = self.unconsumed(env_tag)
        if left:
            first = left[0]
            raise JournalDivergence(
                f"{len(left)} journal entries left unconsumed; first",
                Tag(first.time, first.microstep), getattr(first, "reaction", ""),
                _describe(first), "no such question",
            )


def _describe(entry: Entry) -> str:
    if isinstance(entry, ClockEntry):
        return f"clock read ({entry.reason}) = {entry.value}"
    if isinstance(entry, CallEntry):
        return f"call {entry.name}"
    if isinstance(entry, RandomEntry):
        return f"random draw {entry.name}"
    return f"physical action {entry.action}"


class JournalBoundary(Boundary):
    """The executor's boundary, keyed and journaled. ``sink`` receives every entry."""

    def __init__(self, source: Source, sink: Sink | None = None) -> None:
        super().__init__()
        self.source = source
        self.sink = sink
        self._prefix: tuple[int, int, str] | None = None
        self._count = 0
        source.bind(self)

    @property
    def accepts_physical(self) -> bool:  # type: ignore[override]
        return self.source.accepts_physical

    def bind(self, env: Any) -> None:
        super().bind(env)
        for p in self.source.physical_entries():
            env.inject(env_trigger(env, p.action), Tag(p.time, p.microstep), p.value)

    def _key(self) -> Key:
        env = self.env
        r = env._current
        prefix = (env.tag.time, env.tag.microstep, r.fqn if r is not None else "")
        if prefix != self._prefix:
            self._prefix = prefix
            self._count = 0
        index = self._count
        self._count += 1
        return (*prefix, index)

    def read_clock(self, reason: str) -> int:
        if reason == "physical_action":
            # Physical actions are journaled by the tag they are assigned, not this read.
            return self.env.clock.now()
        key = self._key()
        value = self.source.clock(key, reason)
        if self.sink is not None:
            self.sink(ClockEntry(
                time=key[0], microstep=key[1], reaction=key[2], index=key[3],
                reason=reason, value=value,
            ))
        return value

    def call(self, name: str, request: Any, perform: Callable[[], tuple[Any, int]]) -> Any:
        key = self._key()
        request = roundtrip(request)
        request_digest = digest(request)
        reply, duration, origin = self.source.call(key, name, request, request_digest, perform)
        reply = roundtrip(reply)
        if self.sink is not None:
            self.sink(CallEntry(
                time=key[0], microstep=key[1], reaction=key[2], index=key[3], name=name,
                request_digest=request_digest, request=request, reply=reply,
                duration_ns=duration, source=origin,
            ))
        self.env.clock.advance(duration)
        return reply

    def random(self, name: str) -> float:
        key = self._key()
        value = self.source.random(key, name)
        if self.sink is not None:
            self.sink(RandomEntry(
                time=key[0], microstep=key[1], reaction=key[2], index=key[3], name=name,
                value=value,
            ))
        return value

    def physical_action(self, action: PhysicalAction, tag: Tag, value: Any) -> None:
        if self.sink is not None:
            self.sink(PhysicalEntry(
                time=tag.time, microstep=tag.microstep, action=action.fqn, value=roundtrip(value),
            ))

    def finish(self) -> None:
        self.source.finish()


def env_trigger(env: Any, fqn: str) -> PhysicalAction:
    """Find the physical action named ``fqn`` in the environment's program."""
    for t in env._assembly.triggers:
        if t.fqn == fqn and isinstance(t, PhysicalAction):
            return t
    raise JournalDivergence("physical action not in program", None, "", fqn, "no such action")
