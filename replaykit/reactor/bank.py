"""Banks: LF's ``name = new[width] Class(...)``, a row of reactors of one class.

Each member is an ordinary reactor whose :attr:`~Reactor.bank_index` is its position and
whose fully qualified name is ``parent.name[i]``. A member knows its index from the start of
its ``__init__`` (after ``super().__init__``), so parameters and widths may depend on it, as
they may on ``bank_index`` in LF. ``bank[i]`` is a member, ``len(bank)`` the width;
``bank.port("p")``, or for short ``bank.p``, is the
:class:`~replaykit.reactor.multiport.Channels` group of every member's port ``p``,
bank-major, which reactions and connections take wherever they take a port. (``bank.p``
works for every name the bank does not have itself: ``port``, ``width``, ``name``, ``fqn``
and ``parent``; a program generated from LF should always say ``bank.port(name)``.)
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Generic, TypeVar, overload

from .multiport import Channels, Multiport
from .port import Port

if TYPE_CHECKING:
    from .reactor import Reactor

R = TypeVar("R", bound="Reactor")


class Bank(Generic[R]):
    """The members of a bank, in index order (see the module docstring)."""

    __slots__ = ("_members", "fqn", "name", "parent")

    def __init__(self, name: str, parent: Reactor) -> None:
        self.name = name
        #: Fully qualified name of the bank; member ``i`` is ``f"{fqn}[{i}]"``.
        self.fqn = f"{parent._fqn}.{name}"
        self.parent = parent
        self._members: list[R] = []

    @property
    def width(self) -> int:
        """The number of members."""
        return len(self._members)

    @overload
    def __getitem__(self, index: int) -> R: ...
    @overload
    def __getitem__(self, index: slice) -> Sequence[R]: ...
    def __getitem__(self, index: int | slice) -> R | Sequence[R]:
        return self._members[index]

    def __len__(self) -> int:
        return len(self._members)

    def __iter__(self) -> Iterator[R]:
        return iter(self._members)

    def __getattr__(self, name: str) -> Channels:
        # Only called for names the bank itself lacks: a port every member declares.
        if name.startswith("_"):
            raise AttributeError(name)
        return self.port(name)

    def port(self, name: str) -> Channels:
        """The channels of every member's port ``name``, bank-major (LF's ``bank.name``)."""
        rows: list[list[Port]] = []
        for m in self._members:
            element = getattr(m, name, None)
            if isinstance(element, Port):
                rows.append([element])
            elif isinstance(element, Multiport):
                rows.append(list(element))
            else:
                raise AttributeError(f"bank {self.fqn}: {name!r} is not a port of {m.fqn}")
        return Channels(f"{self.fqn}.{name}", rows)

    def __repr__(self) -> str:
        return f"<bank {self.fqn}[{len(self._members)}]>"


# A sequence by its behaviour, without Sequence's mixin methods: ``count`` and ``index`` are
# common port names, which ``bank.count`` must find on the members.
Sequence.register(Bank)
