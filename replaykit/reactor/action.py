"""Logical and physical actions.

A logical action is scheduled by a reaction at ``now + min_delay + extra`` (a total of zero
means the next microstep). A physical action is tagged from physical time, read through the
environment's boundary, so a journal can record and replay the tag it was given. Both honour
``min_spacing`` with the ``defer``, ``drop`` or ``replace`` policy, and an event scheduled
onto a tag this action already occupies moves to the next free microstep.
"""

from __future__ import annotations

import heapq
from typing import TYPE_CHECKING, Any, ClassVar, Final, Literal

from ..errors import PhaseError, UndeclaredEffectError
from .event import VALUE, push
from .tag import Tag
from .trigger import Trigger

if TYPE_CHECKING:
    from .reactor import Reactor
    from .scheduler import Environment

Policy = Literal["defer", "drop", "replace"]
POLICIES = ("defer", "drop", "replace")

# Final: the compiled build keeps these in C statics, not module-dict lookups.
_new_tag: Final = tuple.__new__
_TAG: Final = Tag
_heappush: Final = heapq.heappush


class Action(Trigger):
    """Common part of logical and physical actions."""

    __slots__ = ("_last", "_pending", "min_delay", "min_spacing", "policy")

    def __init__(
        self,
        name: str,
        container: Reactor,
        min_delay: int = 0,
        min_spacing: int = 0,
        policy: Policy = "defer",
    ) -> None:
        if policy not in POLICIES:
            raise ValueError(f"action {name}: policy must be one of {POLICIES}, not {policy!r}")
        if min_delay < 0 or min_spacing < 0:
            raise ValueError(f"action {name}: min_delay and min_spacing must be >= 0")
        super().__init__(name, container)
        self.min_delay = min_delay
        self.min_spacing = min_spacing
        self.policy: Policy = policy
        self._last: Tag | None = None
        # Tags this action has pending events at, each with its queue entry (for replace).
        self._pending: dict[Tag, list[Any]] = {}

    def _place(self, env: Environment, tag: Tag, value: Any) -> Tag | None:
        """Apply min_spacing and microstep bumping, queue the event; return its tag."""
        last = self._last
        if self.min_spacing and last is not None and tag.time < last.time + self.min_spacing:
            if self.policy == "drop":
                return None
            if self.policy == "replace" and last in self._pending:
                self._pending[last][VALUE] = value
                return last
            tag = Tag(last.time + self.min_spacing, 0)
        pending = self._pending
        while tag in pending:
            tag = _new_tag(_TAG, (tag[0], tag[1] + 1))
        self._last = tag
        pending[tag] = push(env, tag, self, value)
        return tag

    def _fire(self, env: Environment, value: Any) -> None:
        self._pending.pop(env.tag, None)
        # Trigger._fire and Environment._enqueue, inlined (two frames less per action event).
        self.value = value
        if not self.is_present:
            self.is_present = True
            env._touched.append(self)
        r = self._wake1
        if r is not None:
            if not r._queued:
                r._queued = True
                _heappush(env._queue, r._index)
        else:
            queue = env._queue
            for r in self._downstream:
                if not r._queued and (not r._modes or r._active()):
                    r._queued = True
                    _heappush(queue, r._index)

    def _check_effect(self) -> Environment:
        env = self._env
        if env is None:
            raise PhaseError(f"{self.fqn} scheduled before the program was assembled")
        reaction = env._current
        if reaction is None or self not in reaction._effect_set:
            raise UndeclaredEffectError(reaction.fqn if reaction else "<none>", self.fqn)
        return env


class LogicalAction(Action):
    """An action scheduled in logical time by a reaction that declared it as an effect."""

    __slots__ = ()
    kind: ClassVar[str] = "logical action"

    def schedule(self, extra_delay: int = 0, value: Any = None) -> Tag | None:
        """Schedule at now + min_delay + ``extra_delay``; return the tag (None if dropped)."""
        if extra_delay < 0:
            raise ValueError(f"{self.fqn}: negative delay {extra_delay}")
        env = self._env
        if env is None or env._current is None or self not in env._current._effect_set:
            self._check_effect()  # raises the error that applies
        assert env is not None
        delay = self.min_delay + extra_delay
        time, micro = env.tag
        # Tag.delay without the Python-level NamedTuple __new__ (same values).
        tag = _new_tag(_TAG, (time + delay, 0) if delay > 0 else (time, micro + 1))
        pending = self._pending
        if self.min_spacing or (pending and tag in pending):
            return self._place(env, tag, value)
        # _place when there is no spacing to honour and the tag is free, inlined: this is
        # the hot path of a program driven by its own actions.
        self._last = tag
        pending[tag] = push(env, tag, self, value)
        return tag


class PhysicalAction(Action):
    """An action tagged from physical time; may be scheduled from any thread."""

    __slots__ = ()
    kind: ClassVar[str] = "physical action"

    def schedule(self, extra_delay: int = 0, value: Any = None) -> None:
        """Schedule at physical now + min_delay + ``extra_delay`` (never before the current tag).

        Safe to call from another thread, e.g. a sensor or a human-input callback.
        """
        if extra_delay < 0:
            raise ValueError(f"{self.fqn}: negative delay {extra_delay}")
        env = self._env
        if env is None:
            raise PhaseError(f"{self.fqn} scheduled before the program was assembled")
        env._schedule_physical(self, extra_delay, value)
