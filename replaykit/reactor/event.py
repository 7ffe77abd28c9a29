"""Events: what makes a trigger present at a future tag, and the one way into the queue.

An event is the list ``[time, microstep, seq, trigger, value]`` on the environment's heap.
Lists compare element-wise, and ``seq`` (a counter) is unique, so two events at one tag pop
in the order they were queued and a trigger is never compared. It is a list, not a tuple,
so that an action's ``replace`` policy can change a queued value in place (``event[VALUE]``).
Every event enters the queue through :func:`push`.
"""

from __future__ import annotations

from heapq import heappush
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .scheduler import Environment

Event = list[Any]

#: Positions in an event.
TIME, MICROSTEP, SEQ, TRIGGER, VALUE = range(5)


def push(env: Environment, time: int, microstep: int, trigger: Any, value: Any) -> Event:
    """Queue an event for ``trigger`` at tag ``(time, microstep)``; return it."""
    event = [time, microstep, next(env._seq), trigger, value]
    heappush(env._events, event)
    return event
