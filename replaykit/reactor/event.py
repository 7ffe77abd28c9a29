"""Events: what makes a trigger present at a future tag, and the one way into the queue.

An event is the list ``[tag, seq, trigger, value]`` on the environment's heap. Lists compare
element-wise, and ``seq`` (a counter) is unique, so two events at one tag pop in the order
they were queued and a trigger is never compared. The event carries its :class:`Tag`, so
the scheduler processes the tag it pops without building it again (an action's schedule
has made it already). It is a list, not a tuple, so that an action's ``replace`` policy can
change a queued value in place (``event[VALUE]``). Every event enters the queue through
:func:`push`.
"""

from __future__ import annotations

import heapq
from typing import TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from .scheduler import Environment
    from .tag import Tag

Event = list[Any]

#: Positions in an event.
TAG, SEQ, TRIGGER, VALUE = range(4)

# Final: the compiled build keeps the function in a C static, not a module-dict lookup.
_heappush: Final = heapq.heappush


def push(env: Environment, tag: Tag, trigger: Any, value: Any) -> Event:
    """Queue an event for ``trigger`` at ``tag`` (a :class:`Tag`); return it."""
    seq = env._seq
    env._seq = seq + 1
    event = [tag, seq, trigger, value]
    _heappush(env._events, event)
    return event
