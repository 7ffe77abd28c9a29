"""Reactions: a body with declared triggers, sources and effects, and an optional deadline."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from .tag import FOREVER

if TYPE_CHECKING:
    from .mode import Mode
    from .reactor import Reactor

Body = Callable[[], Any]


class Reaction:
    """One reaction of a reactor.

    ``triggers`` make it run; ``sources`` are read without triggering; ``effects`` are the
    ports it may write, the actions it may schedule and the modes it may switch to. With a
    ``deadline`` (ns) the ``handler`` runs instead of the body when the lag at the reaction's
    start exceeds it, or at once when a body's :meth:`Reactor.check_deadline` finds it late.

    Assembly sets ``level`` and ``inferred_deadline`` (the smallest deadline of this reaction
    and of everything downstream of it, ``FOREVER`` if none), which order execution.
    """

    __slots__ = (
        "_effect_set",
        "_index",
        "_mode",
        "_modes",
        "_queued",
        "body",
        "deadline",
        "effects",
        "fqn",
        "handler",
        "inferred_deadline",
        "level",
        "name",
        "position",
        "reactor",
        "sources",
        "triggers",
    )

    def __init__(
        self,
        reactor: Reactor,
        name: str,
        body: Body,
        triggers: Sequence[Any],
        sources: Sequence[Any],
        effects: Sequence[Any],
        deadline: int | None,
        handler: Body | None,
        position: int,
    ) -> None:
        self.reactor = reactor
        self.name = name
        #: Fully qualified name, e.g. ``main.coach.llm.infer``.
        self.fqn = f"{reactor._fqn}.{name}"
        self.body = body
        self.triggers = tuple(triggers)
        self.sources = tuple(sources)
        self.effects = tuple(effects)
        self.deadline = deadline
        self.handler = handler
        self.position = position
        self.level = 0
        self.inferred_deadline = FOREVER
        self._mode: Mode | None = reactor._declaring_mode
        self._modes: tuple[Mode, ...] = ()
        self._effect_set = frozenset(self.effects)
        self._index = -1
        self._queued = False

    @property
    def mode(self) -> Mode | None:
        """The mode of its reactor this reaction was declared in (None: outside modes)."""
        return self._mode

    def _active(self) -> bool:
        # A loop, not all(...): called per wake of a reaction in a mode; a generator costs more.
        for mode in self._modes:  # noqa: SIM110
            if not mode._active:
                return False
        return True

    def __repr__(self) -> str:
        return f"<reaction {self.fqn} level={self.level}>"
