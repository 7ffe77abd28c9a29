"""Triggers: anything whose presence at a tag can make reactions run.

Ports, timers, actions and the startup, shutdown and reset triggers share one small base.
A trigger is *present* only at the tag where it fired; ``value`` persists across tags (LF's
inputs keep their last value), and is ``None`` before the first.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .mode import Mode
    from .reaction import Reaction
    from .reactor import Reactor
    from .scheduler import Environment


class Trigger:
    """Base of every element that can be present at a tag."""

    __slots__ = (
        "name", "container", "is_present", "value", "_mode", "_modes", "_reactions",
        "_downstream", "_delayed", "_env",
    )

    #: A word used in error messages and traces.
    kind = "trigger"

    def __init__(self, name: str, container: Reactor) -> None:
        self.name = name
        self.container = container
        self.is_present = False
        self.value: Any = None
        self._mode: Mode | None = container._declaring_mode
        # Filled at assembly: the chain of modes that must all be active for this trigger.
        self._modes: tuple[Mode, ...] = ()
        # Reactions that declared this trigger, and (at assembly) every reaction it wakes.
        self._reactions: list[Reaction] = []
        self._downstream: list[Reaction] = []
        # Delayed connections leaving this element: (delay, destination).
        self._delayed: list[tuple[int, Any]] = []
        self._env: Environment | None = None
        container._register(self)

    @property
    def fqn(self) -> str:
        """Fully qualified name, e.g. ``main.coach.planner.act``."""
        return f"{self.container.fqn}.{self.name}"

    def _fire(self, env: Environment, value: Any) -> None:
        """An event for this trigger reached its tag."""
        self.value = value
        if not self.is_present:
            self.is_present = True
            env._touched.append(self)
        env._enqueue(self._downstream)

    def __repr__(self) -> str:
        return f"<{self.kind} {self.fqn}>"


class Startup(Trigger):
    """Present at the start tag (0, 0), and on the first entry of the mode it lives in."""

    __slots__ = ()
    kind = "startup"


class Shutdown(Trigger):
    """Present at the final tag of a run."""

    __slots__ = ()
    kind = "shutdown"


class Reset(Trigger):
    """Present one microstep after the mode it lives in is re-entered by a reset transition."""

    __slots__ = ()
    kind = "reset"
