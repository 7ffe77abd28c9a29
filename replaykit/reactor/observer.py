"""Observers: one point where a later layer sees everything a run produces.

Every port value a reaction sets, every deadline miss, mode change and tag end is reported
to the environment's observer, so a recorder can encode, digest and write them without
touching the scheduler. The base class ignores everything.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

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
