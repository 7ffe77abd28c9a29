"""LF's ``mutable input``: a private copy of an input's value for each reaction invocation.

This module stays pure Python in the compiled build of the executor (``setup.py``): its
property stands in front of the value slot that every trigger has, which an interpreted
subclass of a compiled :class:`Input` can do and a compiled one cannot.
"""

from __future__ import annotations

import copy
from typing import Any

from .port import Input
from .trigger import Trigger

#: The slot that holds every trigger's value (MutableInput's property stands in front of it).
_SHARED: Any = Trigger.__dict__["value"]


class MutableInput(Input):
    """LF's ``mutable input``: each invocation of a reaction of its reactor reads (and may
    change, or assign) its own deep copy of the value; everyone else sees the original."""

    __slots__ = ("_copy", "_copy_for")

    def __init__(self, name: str, container: Any, claim: bool = True, type: Any = None) -> None:
        self._copy_for: tuple[Any, int] | None = None
        self._copy: Any = None
        super().__init__(name, container, claim, type)

    def _invocation(self) -> tuple[Any, int] | None:
        """The running invocation of one of this port's reactor's reactions, if any."""
        env = self._env
        if env is None:
            return None
        r = env._current
        if r is None or r.reactor is not self.container:
            return None
        return (r, env.tags_processed)

    @property
    def value(self) -> Any:
        """The value; inside a reaction of this port's reactor, that invocation's copy."""
        key = self._invocation()
        if key is None:
            return _SHARED.__get__(self)
        if self._copy_for != key:
            self._copy = copy.deepcopy(_SHARED.__get__(self))
            self._copy_for = key
        return self._copy

    @value.setter
    def value(self, value: Any) -> None:
        key = self._invocation()
        if key is None:  # a delivery (from upstream) or the initial None
            _SHARED.__set__(self, value)
            self._copy_for = None
        else:  # the reaction assigns its own copy (LF: ``inp.value = ...``)
            self._copy = value
            self._copy_for = key
