"""Triggers: anything whose presence at a tag can make reactions run.

Ports, timers, actions and the startup, shutdown and reset triggers share one small base.
A trigger is *present* only at the tag where it fired; ``value`` persists across tags (LF's
inputs keep their last value), and is ``None`` before the first.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

from .native import mypyc_attr

if TYPE_CHECKING:
    from .mode import Mode
    from .reaction import Reaction
    from .reactor import Reactor
    from .scheduler import Environment


@mypyc_attr(allow_interpreted_subclasses=True)
class Trigger:
    """Base of every element that can be present at a tag."""

    __slots__ = (
        "_delayed",
        "_downstream",
        "_env",
        "_mode",
        "_modes",
        "_physical",
        "_reactions",
        "_wake1",
        "container",
        "fqn",
        "is_present",
        "name",
        "value",
    )

    #: A word used in error messages and traces.
    kind: ClassVar[str] = "trigger"

    def __init__(self, name: str, container: Reactor, claim: bool = True) -> None:
        # ``claim`` False: a channel of a multiport, whose name the multiport claims.
        self._setup(name, container, container._declaring_mode)
        container._register(self, claim)

    def _setup(self, name: str, container: Reactor, mode: Mode | None) -> None:
        """Every field, without declaring it in ``container`` (see Reactor._builtin)."""
        self._env: Environment | None = None
        self.name = name
        #: Fully qualified name, e.g. ``main.coach.planner.act``.
        self.fqn = f"{container._fqn}.{name}"
        self.container = container
        self.is_present = False
        self.value: Any = None
        self._mode: Mode | None = mode
        # Filled at assembly: the chain of modes that must all be active for this trigger.
        self._modes: tuple[Mode, ...] = ()
        # Reactions that declared this trigger, and (at assembly) every reaction it wakes.
        self._reactions: list[Reaction] = []
        self._downstream: list[Reaction] = []
        # The only reaction in _downstream when it has exactly one and it is in no mode, so
        # waking it needs neither a loop nor a mode check (assembly); else None.
        self._wake1: Reaction | None = None
        # Delayed connections leaving this element: (delay, destination).
        self._delayed: list[tuple[int, Any]] = []
        # Physical connections leaving this element (connection.PhysicalLink); a shared empty
        # tuple until assembly makes one, as few elements have any.
        self._physical: Sequence[Any] = ()

    def _fire(self, env: Environment, value: Any) -> None:
        """An event for this trigger reached its tag."""
        self.value = value
        if not self.is_present:
            self.is_present = True
            env._touched.append(self)
        env._enqueue(self._downstream)

    def __repr__(self) -> str:
        return f"<{self.kind} {self.fqn}>"


@mypyc_attr(allow_interpreted_subclasses=True)
class _ModeEntry(Trigger):
    """Startup and reset: also fired for one mode of their own reactor when it is entered."""

    __slots__ = ()

    def _fire(self, env: Environment, value: Any) -> None:
        # ``value`` is None, or the mode of this reactor being entered: then only that mode's
        # reactions run, not the reactor's mode-less ones (they saw this trigger already).
        if not self.is_present:
            self.is_present = True
            env._touched.append(self)
        if value is None:
            env._enqueue(self._downstream)
        else:
            env._enqueue([r for r in self._downstream if r._mode is value])


@mypyc_attr(allow_interpreted_subclasses=True)
class Startup(_ModeEntry):
    """Present at the start tag (0, 0), and one microstep after the first entry of a mode
    (for the reactions in that mode, and in everything nested in it)."""

    __slots__ = ()
    kind: ClassVar[str] = "startup"


@mypyc_attr(allow_interpreted_subclasses=True)
class Shutdown(Trigger):
    """Present at the final tag of a run.

    As in LF, its reactions in modes that were ever entered run even if the mode is inactive.
    """

    __slots__ = ()
    kind: ClassVar[str] = "shutdown"

    def _fire(self, env: Environment, value: Any) -> None:
        if not self.is_present:
            self.is_present = True
            env._touched.append(self)
        env._enqueue_in_any_mode([r for r in self._downstream if all(m._entered for m in r._modes)])


@mypyc_attr(allow_interpreted_subclasses=True)
class Reset(_ModeEntry):
    """Present one microstep after a mode is entered by a reset transition (the first entry
    too), for the reactions in that mode and in everything nested in it."""

    __slots__ = ()
    kind: ClassVar[str] = "reset"
