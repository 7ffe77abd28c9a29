"""Modes of a modal reactor.

A modal reactor has exactly one initial mode. A reaction switches mode with
:meth:`Reactor.set_mode`; the switch takes effect after the current tag, so the new mode's
reactions run one microstep later at the earliest. Leaving a mode suspends its pending
events with their remaining delay; re-entering by *history* resumes them, re-entering by
*reset* drops them, restarts the mode's timers and reinitialises its reset state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .reactor import Reactor
    from .timer import Timer
    from .trigger import Trigger


class Mode:
    """A mode of a reactor; also a context manager that collects what is declared in it."""

    __slots__ = (
        "_active",
        "_children",
        "_entered",
        "_resets",
        "_startups",
        "_states",
        "_suspended",
        "_timers",
        "fqn",
        "initial",
        "name",
        "reactor",
    )

    def __init__(self, name: str, reactor: Reactor, initial: bool) -> None:
        self.name = name
        #: Fully qualified name, e.g. ``main.coach.planner.warning``.
        self.fqn = f"{reactor._fqn}.{name}"
        self.reactor = reactor
        self.initial = initial
        self._active = initial
        self._entered = initial
        # Events suspended when this mode was left: (remaining delay, trigger, value).
        self._suspended: list[tuple[int, Trigger, Any]] = []
        # Filled at assembly: what a reset of this mode restarts.
        self._timers: list[Timer] = []
        self._states: list[tuple[Any, str, Any]] = []
        self._children: list[Reactor] = []
        self._startups: list[Trigger] = []
        self._resets: list[Trigger] = []

    def __enter__(self) -> Mode:
        if self.reactor._declaring_mode is not None:
            raise ValueError(f"mode {self.fqn}: modes do not nest inside one reactor")
        self.reactor._declaring_mode = self
        return self

    def __exit__(self, *exc: object) -> None:
        self.reactor._declaring_mode = None

    def __repr__(self) -> str:
        return f"<mode {self.fqn}{' initial' if self.initial else ''}>"
