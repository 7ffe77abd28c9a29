"""Multiports and channel groups: LF's ``input[W] p``, a bank's ``b.p``, ``interleaved(b.p)``.

A multiport is a row of ``width`` channels, each an ordinary :class:`Port` named ``p[i]``:
a reaction reads and writes channels (``p[i].value``, ``p[i].is_present``, ``p[i].set(v)``),
``len(p)`` is the width and iterating yields the channels. Naming a multiport where a reaction
declares its triggers, sources or effects, or where a connection lists its ends, means all of
its channels in order.

A :class:`Channels` group is what a bank's port evaluates to (``bank.out``): the channels of
every member, bank-major (member 0's channels first), as LF enumerates ``b[0].p[0..]``,
``b[1].p[0..]``; :func:`interleaved` reorders a group channel-major, as LF's ``interleaved``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any, Generic, TypeVar, overload

from ..errors import ValidationError
from .port import Port

if TYPE_CHECKING:
    from .reactor import Reactor

P = TypeVar("P", bound=Port)


class Multiport(Sequence[P], Generic[P]):
    """A multiport: ``width`` channels of one kind (see the module docstring)."""

    __slots__ = ("_channels", "container", "fqn", "name")

    def __init__(self, name: str, container: Reactor, channels: list[P]) -> None:
        self.name = name
        #: Fully qualified name; channel ``i`` is ``f"{fqn}[{i}]"``.
        self.fqn = f"{container._fqn}.{name}"
        self.container = container
        self._channels = channels

    @property
    def width(self) -> int:
        """The number of channels."""
        return len(self._channels)

    @overload
    def __getitem__(self, index: int) -> P: ...
    @overload
    def __getitem__(self, index: slice) -> Sequence[P]: ...
    def __getitem__(self, index: int | slice) -> P | Sequence[P]:
        return self._channels[index]

    def __len__(self) -> int:
        return len(self._channels)

    def __iter__(self) -> Iterator[P]:
        return iter(self._channels)

    def __setitem__(self, index: int, value: Any) -> None:
        raise TypeError(f"{self.fqn}[{index}] = ...: write a channel with {self.fqn}[i].set(v)")

    def __repr__(self) -> str:
        kind = self._channels[0].kind if self._channels else "port"
        return f"<{kind} {self.fqn}[{len(self._channels)}]>"


class Channels(Sequence[Port]):
    """An ordered group of channels: a bank's port, or :func:`interleaved` of one.

    ``rows`` holds each bank member's channels; the group is their concatenation.
    """

    __slots__ = ("_flat", "fqn", "rows")

    def __init__(self, fqn: str, rows: Sequence[Sequence[Port]], flat: list[Port] | None = None):
        self.fqn = fqn
        self.rows = tuple(tuple(r) for r in rows)
        self._flat = flat if flat is not None else [p for r in self.rows for p in r]

    @property
    def width(self) -> int:
        """The number of channels."""
        return len(self._flat)

    @overload
    def __getitem__(self, index: int) -> Port: ...
    @overload
    def __getitem__(self, index: slice) -> Sequence[Port]: ...
    def __getitem__(self, index: int | slice) -> Port | Sequence[Port]:
        return self._flat[index]

    def __len__(self) -> int:
        return len(self._flat)

    def __iter__(self) -> Iterator[Port]:
        return iter(self._flat)

    def __repr__(self) -> str:
        return f"<channels {self.fqn} width={len(self._flat)}>"


def interleaved(group: Channels) -> Channels:
    """LF's ``interleaved(b.p)``: the channels of a bank's multiport, channel-major.

    For a bank of 2 members with a 2-wide ``p``: ``b[0].p[0], b[1].p[0], b[0].p[1], b[1].p[1]``
    instead of the bank-major ``b[0].p[0], b[0].p[1], b[1].p[0], b[1].p[1]``.
    """
    if not isinstance(group, Channels):
        raise ValidationError(f"interleaved() takes a bank's port (bank.port), not {group!r}")
    rows = group.rows
    width = max((len(r) for r in rows), default=0)
    flat = [r[c] for c in range(width) for r in rows if c < len(r)]
    return Channels(f"interleaved({group.fqn})", rows, flat)


def channels(element: object) -> list[Port]:
    """The channels ``element`` stands for, in order: a port, a multiport, a channel group,
    or a list or tuple of those (concatenated, as LF lists the ends of a connection)."""
    if isinstance(element, Port):
        return [element]
    if isinstance(element, (Multiport, Channels)):
        return list(element)
    if isinstance(element, (list, tuple)):
        out: list[Port] = []
        for e in element:
            out.extend(channels(e))
        return out
    raise ValidationError(f"{element!r} is not a port, a multiport or a bank's port")


def expand(elements: Sequence[Any]) -> Sequence[Any]:
    """A reaction's triggers, sources or effects with every multiport and channel group
    replaced by its channels (anything else is kept as it is, to be checked at assembly)."""
    for e in elements:
        if type(e) is Multiport or type(e) is Channels:
            break
    else:
        return elements  # the common case: nothing to expand
    out: list[Any] = []
    for e in elements:
        if isinstance(e, (Multiport, Channels)):
            out.extend(e)
        else:
            out.append(e)
    return out
