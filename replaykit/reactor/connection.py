"""Connections: LF's ``left -> right [after d]``, ``~>``, ``(left)+ -> right``.

Each end is a list of channels (ports, multiports, banks' ports, concatenated in the order
given). :func:`pair` matches them as LF's ``establishPortConnections`` does: channel ``i`` on
the left feeds channel ``i`` on the right; a *broadcast* (LF's ``(…)+``) repeats the left
list until the right one is full. Widths that do not match (or, for a broadcast, a left
width that does not divide the right) are legal in LF and draw a warning: the extra
channels stay unconnected. A connection is one :class:`Connection` per channel pair, and
remembers the mode of its container it was declared in.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

from .port import Port
from .tag import Tag

if TYPE_CHECKING:
    from .event import Event
    from .mode import Mode
    from .reactor import Reactor
    from .scheduler import Environment


class WidthWarning(UserWarning):
    """The two ends of a connection have different widths (LF warns and connects what fits)."""


class Connection:
    """One channel of a connection declared in ``container``: ``source -> destination``.

    ``delay`` is the ``after`` delay in ns (None: none); ``physical`` marks LF's ``~>``, whose
    receiving tag comes from a physical-clock reading. ``mode`` is the container's mode the
    connection was declared in (None: outside modes); ``statement`` numbers the ``connect``
    call it came from within its container.
    """

    __slots__ = ("container", "delay", "destination", "mode", "physical", "source", "statement")

    def __init__(
        self,
        container: Reactor,
        source: Port,
        destination: Port,
        delay: int | None,
        physical: bool = False,
        mode: Mode | None = None,
        statement: int = 0,
    ) -> None:
        self.container = container
        self.source = source
        self.destination = destination
        self.delay = delay
        self.physical = physical
        self.mode = mode
        self.statement = statement

    def __repr__(self) -> str:
        arrow = "~>" if self.physical else "->"
        after = "" if self.delay is None else f" after {self.delay} ns"
        where = f" in mode {self.mode.name}" if self.mode is not None else ""
        return f"<connection {self.source.fqn} {arrow} {self.destination.fqn}{after}{where}>"


class PhysicalLink:
    """The receiving end of a physical connection (LF ``~>``), made at assembly.

    When the sending port was set at a tag, the tag's end reads the physical clock once (a
    reading that crosses the journal boundary) and queues the value for ``destination`` at
    (reading + ``delay``, 0), never earlier than the next microstep; like a physical action,
    an event onto a tag this link already occupies moves to the next free microstep.
    """

    __slots__ = ("_modes", "_pending", "delay", "destination", "fqn")

    def __init__(self, destination: Port, delay: int) -> None:
        self.destination = destination
        self.delay = delay
        self.fqn = f"~> {destination.fqn}"
        # Events queue for this link, so they are held with the destination's modes.
        self._modes = destination._modes
        self._pending: dict[Tag, Event] = {}

    def _fire(self, env: Environment, value: Any) -> None:
        self._pending.pop(env.tag, None)
        self.destination._fire(env, value)

    def __repr__(self) -> str:
        return f"<physical link {self.fqn}>"


def pair(
    where: str, left: list[Port], right: list[Port], broadcast: bool
) -> list[tuple[Port, Port]]:
    """Match left channels to right channels by LF's rules, warning where widths differ."""
    if not left or not right:
        if left or right:
            lost = "no sources to provide inputs" if right else "no destination: outputs are lost"
            warnings.warn(f"connection in {where}: {lost}", WidthWarning, stacklevel=3)
        return []
    n, m = len(left), len(right)
    if broadcast:
        if m % n:
            warnings.warn(
                f"connection in {where}: left width {n} does not divide right width {m}",
                WidthWarning,
                stacklevel=3,
            )
        return [(left[i % n], right[i]) for i in range(m)]
    if n != m:
        warnings.warn(
            f"connection in {where}: left width {n} does not match right width {m}",
            WidthWarning,
            stacklevel=3,
        )
    return list(zip(left, right, strict=False))
