"""Input and output ports.

Writing a port checks that the running reaction declared it as an effect, stores the value,
and propagates it at once to every port connected without delay (resolved at assembly), so
downstream reactions at the same tag see it. Delayed connections are scheduled when the tag
ends, so that of several writes at one tag the last one wins, as in LF.

Values travel by reference, as in LF's Python target: every reader of a port sees the object
that was set, so a reader must not change it. A ``mutable`` input (:class:`MutableInput`)
instead gives each invocation of its reactor's reactions a private deep copy to change.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar, Final

from ..errors import PhaseError, UndeclaredEffectError
from .native import mypyc_attr
from .trigger import Trigger

if TYPE_CHECKING:
    from .connection import Connection
    from .scheduler import Environment

# Final: the compiled build keeps it in a C static, not a module-dict lookup.
_heappush: Final = heapq.heappush


@mypyc_attr(allow_interpreted_subclasses=True)
class Port(Trigger):
    """A port; see :class:`Input` and :class:`Output`.

    ``type`` is the type of the values the program sets on it (``float``, ``str``, an enum,
    ``list[float]``...), or None for an untyped port, as every port of LF's Python target is.
    The executor does not check it: it is what a trace's schema says about the port's values
    (see ``replaykit.trace.format.port_schema``), so viewers such as Foxglove know them.
    """

    __slots__ = ("_fan1", "_fanout", "_feeders", "type")

    def __init__(self, name: str, container: Any, claim: bool = True, type: Any = None) -> None:
        Trigger.__init__(self, name, container, claim)  # not super(): a port is made often
        self.type = type
        # Every port reached from this one through zero-delay connections (assembly).
        self._fanout: list[Port] = []
        # The only element of _fanout when it has exactly one, else None (assembly).
        self._fan1: Port | None = None
        # The connections feeding this port: one, or several in mutually exclusive modes
        # (a shared empty tuple until there is one: most ports have none).
        self._feeders: Sequence[Connection] = ()

    def set(self, value: Any) -> None:
        """Write ``value`` at the current tag. Only a reaction that declared it may."""
        env = self._env
        if env is None:
            raise PhaseError(f"{self.fqn} written before the program was assembled")
        reaction = env._current
        if reaction is None or self not in reaction._effect_set:
            raise UndeclaredEffectError(reaction.fqn if reaction else "<none>", self.fqn)
        # Inlined Environment._propagate/_enqueue: this is the hottest path of a run.
        # A for loop over a one-element list costs about as much as the rest of the write,
        # so the common shapes, one zero-delay destination (_fan1) and one reaction to wake
        # outside any mode (_wake1), are taken without one; assembly fills both.
        self.value = value
        if not self.is_present:
            self.is_present = True
            env._touched.append(self)
        q = self._fan1
        if q is not None:
            q.value = value
            if not q.is_present:
                q.is_present = True
                env._touched.append(q)
        elif self._fanout:
            touched = env._touched
            for q in self._fanout:
                q.value = value
                if not q.is_present:
                    q.is_present = True
                    touched.append(q)
        r = self._wake1
        if r is not None:
            if not r._queued:
                r._queued = True
                _heappush(env._queue, r._index)
        elif self._downstream:
            queue = env._queue
            for r in self._downstream:
                if not r._queued and (not r._modes or r._active()):
                    r._queued = True
                    _heappush(queue, r._index)
        obs = env.observer
        if obs is not None:
            obs.port_set(env.tag, reaction, self, value)

    def _fire(self, env: Environment, value: Any) -> None:
        # A delayed connection delivering its value.
        env._propagate(self, value)


@mypyc_attr(allow_interpreted_subclasses=True)
class Input(Port):
    """An input port of a reactor."""

    __slots__ = ()
    kind: ClassVar[str] = "input"


@mypyc_attr(allow_interpreted_subclasses=True)
class Output(Port):
    """An output port of a reactor."""

    __slots__ = ()
    kind: ClassVar[str] = "output"
