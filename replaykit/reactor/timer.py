"""Timers: present at start + offset, then every period."""

from __future__ import annotations

import heapq
from typing import TYPE_CHECKING, Any, ClassVar, Final

from .event import push
from .tag import Tag
from .trigger import Trigger

if TYPE_CHECKING:
    from .reactor import Reactor
    from .scheduler import Environment

# Final: the compiled build keeps these in C statics, not module-dict lookups.
_heappush: Final = heapq.heappush
_new_tag: Final = tuple.__new__
_TAG: Final = Tag


class Timer(Trigger):
    """A timer with an ``offset`` and a ``period`` in nanoseconds (period 0: fires once)."""

    __slots__ = ("offset", "period")
    kind: ClassVar[str] = "timer"

    def __init__(self, name: str, container: Reactor, offset: int = 0, period: int = 0) -> None:
        if offset < 0 or period < 0:
            raise ValueError(f"timer {name}: offset and period must be >= 0")
        super().__init__(name, container)
        self.offset = offset
        self.period = period

    def _fire(self, env: Environment, value: Any) -> None:
        if not self.is_present:
            self.is_present = True
            env._touched.append(self)
        # Environment._enqueue, inlined, with Port.set's one-reaction shortcut (see there).
        r = self._wake1
        if r is not None:
            if not r._queued:
                r._queued = True
                _heappush(env._queue, r._index)
        else:
            queue = env._queue
            for r in self._downstream:
                if not r._queued and (not r._modes or r._active()):
                    r._queued = True
                    _heappush(queue, r._index)
        if self.period:
            push(env, _new_tag(_TAG, (env.tag[0] + self.period, 0)), self, None)


class TimerGroup:
    """Timers in no mode that share an offset and a period, travelling as one queue event.

    A thousand such timers would otherwise be a thousand heap pops and pushes per tag. The
    grouping is invisible: timers outside modes are never suspended or restarted, and the
    order in which timers fire within a tag cannot be observed (a timer only marks itself
    present and queues reactions, which then run by index whatever the order of queueing).
    """

    __slots__ = ("_modes", "offset", "period", "timers")

    def __init__(self, timers: list[Timer]) -> None:
        # By the index of the first reaction each wakes, so queueing them appends in order
        # to the heap of reaction indices (each push then compares once).
        self.timers = sorted(timers, key=lambda t: t._downstream[0]._index if t._downstream else -1)
        self.offset = timers[0].offset
        self.period = timers[0].period
        # What the event loop checks on every event: a group belongs to no mode.
        self._modes: tuple[()] = ()

    def _fire(self, env: Environment, value: Any) -> None:
        touched = env._touched
        queue = env._queue
        for t in self.timers:
            # Timer._fire, inlined, without the periodic push (the group does that once).
            if not t.is_present:
                t.is_present = True
                touched.append(t)
            r = t._wake1
            if r is not None:
                if not r._queued:
                    r._queued = True
                    _heappush(queue, r._index)
            else:
                for r in t._downstream:
                    if not r._queued and (not r._modes or r._active()):
                        r._queued = True
                        _heappush(queue, r._index)
        if self.period:
            push(env, _new_tag(_TAG, (env.tag[0] + self.period, 0)), self, None)

    def __repr__(self) -> str:
        return f"<timer group of {len(self.timers)}, first {self.timers[0].fqn}>"


def start_events(timers: list[Timer]) -> list[Timer | TimerGroup]:
    """What a run queues at its start for ``timers``: a group for each (offset, period)
    shared by several timers in no mode, every other timer on its own, in first-seen order.
    """
    shared: dict[tuple[int, int], list[Timer]] = {}
    for t in timers:
        if not t._modes:
            shared.setdefault((t.offset, t.period), []).append(t)
    out: list[Timer | TimerGroup] = []
    for t in timers:
        members = shared.get((t.offset, t.period)) if not t._modes else None
        if members is None or len(members) == 1:
            out.append(t)
        elif members[0] is t:
            out.append(TimerGroup(members))
    return out
