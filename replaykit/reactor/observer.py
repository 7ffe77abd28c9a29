"""Observers: one point where a later layer sees everything a run produces.

Every port value a reaction sets, every deadline miss, mode change and tag end is reported
to the environment's observer, so a recorder can encode, digest and write them without
touching the scheduler. The base class ignores everything.

:class:`SharingCheck` is an observer that enforces a rule of LF's Python target: a port's
value is passed by reference to every reader, so nobody may change it in place (a reader that
needs to declares its input ``mutable``).
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

from ..errors import ReplayKitError

if TYPE_CHECKING:
    from .mode import Mode
    from .port import Port
    from .reaction import Reaction
    from .reactor import Reactor
    from .scheduler import Environment
    from .tag import Tag


class Observer:
    """Receives what a run produces. Subclass and override what you need."""

    def started(self, env: Environment) -> None:
        """The run is about to process its first tag."""

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        """A reaction's body (or, if ``handler``, its deadline handler) starts."""

    def reaction_resumed(self, tag: Tag, reaction: Reaction) -> None:
        """A body continues after its mid-reaction deadline handler returned."""

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        """A reaction wrote ``value`` to ``port`` at ``tag``."""

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        """A deadline was violated; ``where`` is ``start`` or ``check`` (mid-reaction)."""

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        """A mode transition took effect at the end of ``tag``."""

    def tag_ended(self, tag: Tag) -> None:
        """All reactions at ``tag`` have run."""

    def stopped(self, env: Environment, error: BaseException | None) -> None:
        """The run ended (``error`` if it ended by an exception)."""


class Observers(Observer):
    """Fan one stream of notifications out to several observers, in order."""

    def __init__(self, *observers: Observer) -> None:
        self.observers = observers

    def started(self, env: Environment) -> None:
        for o in self.observers:
            o.started(env)

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        for o in self.observers:
            o.reaction_started(tag, reaction, handler)

    def reaction_resumed(self, tag: Tag, reaction: Reaction) -> None:
        for o in self.observers:
            o.reaction_resumed(tag, reaction)

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        for o in self.observers:
            o.port_set(tag, reaction, port, value)

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        for o in self.observers:
            o.deadline_missed(tag, reaction, lag, where)

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        for o in self.observers:
            o.mode_changed(tag, reactor, old, new, history)

    def tag_ended(self, tag: Tag) -> None:
        for o in self.observers:
            o.tag_ended(tag)

    def stopped(self, env: Environment, error: BaseException | None) -> None:
        for o in self.observers:
            o.stopped(env, error)


class SharedValueMutated(ReplayKitError):
    """A value set on a port was changed in place after it was set."""


#: Values that cannot change in place: nothing to watch.
_IMMUTABLE = frozenset({int, float, complex, str, bytes, bool, type(None), range})


class SharingCheck(Observer):
    """Raise :class:`SharedValueMutated` when a value that a reaction set on a port has
    changed in place by the time the next reaction starts (or the tag ends), naming the
    reaction that ran in between and the port.

    It keeps a deep copy of every value set (until its port is set again) and compares the
    value with it, structurally (lists, tuples and dicts element by element, plain objects by
    their attributes, anything else by ``==``), so it costs a copy per write and a comparison
    per live value per reaction: a checking mode for tests and for a suspicious program, not
    for speed. Values that cannot be copied or compared are not watched.
    """

    def __init__(self) -> None:
        self._live: dict[Port, tuple[Any, Any, Tag, str]] = {}
        self._last: Reaction | None = None

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        if type(value) in _IMMUTABLE:
            self._live.pop(port, None)
            return
        try:
            snapshot = copy.deepcopy(value)
        except Exception:
            self._live.pop(port, None)
            return
        self._live[port] = (value, snapshot, tag, reaction.fqn)

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        self._check()
        self._last = reaction

    def tag_ended(self, tag: Tag) -> None:
        self._check()
        self._last = None

    def _check(self) -> None:
        culprit = self._last
        if culprit is None:
            return
        for port, (value, snapshot, tag, writer) in self._live.items():
            try:
                same = _same(value, snapshot, 0)
            except Exception:
                continue
            if not same:
                if writer == culprit.fqn:
                    what = f"after setting it on {port.fqn} at {tag}"
                else:
                    what = f"of {port.fqn}, set by {writer} at {tag}; declare the input mutable"
                raise SharedValueMutated(
                    f"reaction {culprit.fqn} changed in place the value {what}"
                )


def _same(a: Any, b: Any, depth: int) -> bool:
    """Structural equality of a value and its deep copy."""
    if depth > 50:
        return True  # too deep to tell: do not accuse
    t = type(a)
    if t is not type(b):
        return False
    if t is list or t is tuple:
        return len(a) == len(b) and all(_same(x, y, depth + 1) for x, y in zip(a, b))
    if t is dict:
        return a.keys() == b.keys() and all(_same(a[k], b[k], depth + 1) for k in a)
    if t.__eq__ is object.__eq__:  # identity only: compare what the object holds
        if hasattr(a, "__dict__"):
            return _same(vars(a), vars(b), depth + 1)
        slots = [n for c in t.__mro__ for n in getattr(c, "__slots__", ())]
        return all(_same(getattr(a, n, None), getattr(b, n, None), depth + 1) for n in slots)
    return bool(a == b)
