"""Timers: present at start + offset, then every period."""

from __future__ import annotations

from heapq import heappush
from typing import TYPE_CHECKING, Any

from .trigger import Trigger

if TYPE_CHECKING:
    from .reactor import Reactor
    from .scheduler import Environment


class Timer(Trigger):
    """A timer with an ``offset`` and a ``period`` in nanoseconds (period 0: fires once)."""

    __slots__ = ("offset", "period")
    kind = "timer"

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
                heappush(env._queue, r._index)
        else:
            queue = env._queue
            for r in self._downstream:
                if not r._queued and (not r._modes or r._active()):
                    r._queued = True
                    heappush(queue, r._index)
        if self.period:
            # A plain [time, microstep, seq, trigger, value] event: no Tag, no method call.
            heappush(env._events, [env.tag[0] + self.period, 0, next(env._seq), self, None])
