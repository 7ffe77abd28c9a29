"""Reactors: the unit of composition, with ports, timers, actions, reactions and modes.

A program is a tree of reactors. Each declares its elements in ``__init__`` and wires its
children with :meth:`Reactor.connect`; :meth:`Reactor.bank` makes a row of children and
``input(name, width=W)`` a multiport. Reaction bodies are plain callables (usually bound
methods) and reach the runtime through the reactor: :attr:`tag`, :meth:`physical_time`,
:meth:`check_deadline`, :meth:`update_deadline`, :meth:`request_stop`, :meth:`set_mode`,
:meth:`call`.

A reactor's own attributes must not hide this API: assigning ``name``, ``fqn``, ``parent``,
``bank_index``, ``tag``, ``env``, ``startup``, ``shutdown`` or ``reset`` raises at once, and a
subclass member that shadows a name of :class:`Reactor` (a reaction body called
``shutdown``) is refused at assembly. (An instance attribute named like a method, as in
``self.timer = self.timer(...)``, is not refused: the next call of that method fails.)
"""

from __future__ import annotations

import copy
import keyword
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar, overload

from ..errors import PhaseError, UndeclaredEffectError, ValidationError
from .action import LogicalAction, PhysicalAction, Policy
from .bank import Bank
from .connection import Connection, pair
from .mode import Mode
from .multiport import Channels, Multiport, channels, expand
from .mutable import MutableInput
from .port import Input, Output, Port
from .reaction import Body, Reaction
from .tag import Tag
from .timer import Timer
from .trigger import Reset, Shutdown, Startup, Trigger

if TYPE_CHECKING:
    from .scheduler import Environment

T = TypeVar("T")
B = TypeVar("B", Startup, Shutdown, Reset)
R = TypeVar("R", bound="Reactor")

RESERVED = frozenset({"startup", "shutdown", "reset"})
#: What stands for several channels where a reaction lists its triggers, sources, effects.
_GROUPS = frozenset({Multiport, Channels})


class Reactor:
    """Base class of every reactor. Subclass it and declare elements in ``__init__``."""

    # The bank member being made (see bank): a class-level default, set on an instance
    # only while it makes a bank.
    _building: tuple[Bank[Any], int] | None = None

    def __init__(self, name: str, parent: Reactor | None = None) -> None:
        if not name.isidentifier() or keyword.iskeyword(name):
            raise ValidationError(f"reactor name {name!r} is not an identifier")
        self._name = name
        self._parent = parent
        member = False
        if parent is None:
            self._fqn: str = name
            self._bank_index = 0
        elif parent._building is None:
            self._fqn = f"{parent._fqn}.{name}"
            self._bank_index = 0
        else:
            # A member of a bank its parent is making (Reactor.bank) learns its index here,
            # so that the rest of its __init__ can depend on it, as LF parameters may.
            bank, index = parent._building
            member = bank.name == name
            self._fqn = f"{parent._fqn}.{name}[{index}]" if member else f"{parent._fqn}.{name}"
            self._bank_index = index if member else 0
        self._env: Environment | None = None
        self._declaring_mode: Mode | None = None
        self._enclosing_mode: Mode | None = parent._declaring_mode if parent else None
        self._names: dict[str, object] = {}
        self._children: list[Reactor] = []
        self._triggers: list[Trigger] = []
        self._reactions: list[Reaction] = []
        self._modes: list[Mode] = []
        self._current_mode: Mode | None = None
        self._connections: list[Connection] = []
        self._reset_states: list[tuple[Mode | None, str, Any]] = []
        self._mode_chain: tuple[Mode, ...] = ()
        if parent is not None:
            if parent._env is not None:
                parent._check_phase("add a child")
            if not member:
                parent._claim(name, self)
            parent._children.append(self)
        # startup, shutdown and reset are made on first access (see _builtin): most reactors
        # never mention them, and the three would cost as much as the rest of the reactor.
        self._startup: Startup | None = None
        self._shutdown: Shutdown | None = None
        self._reset: Reset | None = None

    # ---------------------------------------------------------------- identity

    @property
    def name(self) -> str:
        """The instance name (a bank member's is its bank's)."""
        return self._name

    @name.setter
    def name(self, value: object) -> None:
        _refuse(self, "name", "the reactor's instance name")

    @property
    def fqn(self) -> str:
        """Fully qualified name: the names from the top level down, dot-separated, with a
        bank member's index (``main.sinks[2]``)."""
        return self._fqn

    @fqn.setter
    def fqn(self, value: object) -> None:
        _refuse(self, "fqn", "the reactor's fully qualified name")

    @property
    def parent(self) -> Reactor | None:
        """The containing reactor (None at the top level)."""
        return self._parent

    @parent.setter
    def parent(self, value: object) -> None:
        _refuse(self, "parent", "the containing reactor")

    @property
    def bank_index(self) -> int:
        """This reactor's index in its bank (LF's ``bank_index``); 0 outside banks."""
        return self._bank_index

    @bank_index.setter
    def bank_index(self, value: object) -> None:
        _refuse(self, "bank_index", "the reactor's index in its bank")

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.fqn}>"

    def _claim(self, name: str, element: object) -> None:
        # A reserved name counts as taken whether or not its trigger has been made yet.
        reserved = name in RESERVED
        if (reserved or name in self._names) and not (reserved and isinstance(element, Trigger)):
            raise ValidationError(f"duplicate name {self.fqn}.{name}")
        if reserved and not isinstance(element, Startup | Shutdown | Reset):
            raise ValidationError(f"{self.fqn}.{name}: '{name}' is a reserved name")
        self._names[name] = element

    def _register(self, trigger: Trigger, claim: bool = True) -> None:
        if self._env is not None:  # tested here so the message is only built when raised
            self._check_phase(f"declare {trigger.name}")
        if claim:
            self._claim(trigger.name, trigger)
        self._triggers.append(trigger)

    def _check_phase(self, what: str) -> None:
        # Assembly binds every reactor of the tree at once, and only after every check has
        # passed, so this reactor's own binding says whether its root is assembled.
        if self._env is not None:
            raise PhaseError(f"cannot {what} in {self.fqn}: the program is already assembled")

    # ----------------------------------------------------------------- builtins

    @property
    def startup(self) -> Startup:
        """Present at the start tag, and when a mode this reactor is in is first entered."""
        trigger = self._startup
        return trigger if trigger is not None else self._builtin(Startup)

    @startup.setter
    def startup(self, value: object) -> None:
        _refuse(self, "startup", "the startup trigger")

    @property
    def shutdown(self) -> Shutdown:
        """Present at the final tag of the run."""
        trigger = self._shutdown
        return trigger if trigger is not None else self._builtin(Shutdown)

    @shutdown.setter
    def shutdown(self, value: object) -> None:
        _refuse(self, "shutdown", "the shutdown trigger")

    @property
    def reset(self) -> Reset:
        """Present when a mode this reactor is in is entered by a reset transition."""
        trigger = self._reset
        return trigger if trigger is not None else self._builtin(Reset)

    @reset.setter
    def reset(self, value: object) -> None:
        _refuse(self, "reset", "the reset trigger")

    def _builtin(self, cls: type[B]) -> B:
        """Make this reactor's startup, shutdown or reset trigger, on its first access.

        Before assembly it is declared like any element, but never in a mode, even when first
        named inside ``with self.mode(...)``. Assembly makes all three for every reactor that
        has modes or sits in one (mode entries fire them) and startup for the top level (its
        event makes the start tag). So after assembly only a reactor far from any mode can
        lack one, and for it the environment makes the trigger as it would have been.
        """
        name = cls.kind
        env = self._env
        if env is None:
            mode, self._declaring_mode = self._declaring_mode, None
            try:
                trigger = cls(name, self)
            finally:
                self._declaring_mode = mode
        else:
            trigger = env._late_builtin(self, cls)
        setattr(self, f"_{name}", trigger)
        return trigger

    # ------------------------------------------------------------- declaration

    @overload
    def input(
        self, name: str, width: None = None, *, mutable: bool = False, type: Any = None
    ) -> Input: ...
    @overload
    def input(
        self, name: str, width: int, *, mutable: bool = False, type: Any = None
    ) -> Multiport[Input]: ...
    def input(
        self, name: str, width: int | None = None, *, mutable: bool = False, type: Any = None
    ) -> Input | Multiport[Input]:
        """Declare an input port, or with ``width`` a multiport of that many channels.

        ``mutable`` is LF's ``mutable input``: each reaction invocation of this reactor gets
        its own deep copy of the value, to change or assign. Without it the value is the
        object the sender set, shared with every other reader: read it, never change it.
        ``type`` (optional, as in LF's typed targets) is the type of its values: see
        :class:`~replaykit.reactor.port.Port`.
        """
        cls = MutableInput if mutable else Input
        if width is None:
            return cls(name, self, True, type)
        return self._multiport(name, width, cls, type)

    @overload
    def output(self, name: str, width: None = None, *, type: Any = None) -> Output: ...
    @overload
    def output(self, name: str, width: int, *, type: Any = None) -> Multiport[Output]: ...
    def output(
        self, name: str, width: int | None = None, *, type: Any = None
    ) -> Output | Multiport[Output]:
        """Declare an output port, or with ``width`` a multiport of that many channels;
        ``type`` (optional) is the type of its values, as for :meth:`input`."""
        if width is None:
            return Output(name, self, True, type)
        return self._multiport(name, width, Output, type)

    def _multiport(self, name: str, width: int, cls: type[Port], value_type: Any) -> Multiport[Any]:
        if isinstance(width, bool) or not isinstance(width, int) or width < 0:
            raise ValidationError(f"{self.fqn}.{name}: width must be an int >= 0, not {width!r}")
        self._check_phase(f"declare {name}")
        chans = [cls(f"{name}[{i}]", self, False, value_type) for i in range(width)]
        multiport: Multiport[Any] = Multiport(name, self, chans)
        self._claim(name, multiport)
        return multiport

    def timer(self, name: str, offset: int = 0, period: int = 0) -> Timer:
        """Declare a timer (nanoseconds); ``period`` 0 fires once at ``offset``."""
        return Timer(name, self, offset, period)

    def logical_action(
        self, name: str, min_delay: int = 0, min_spacing: int = 0, policy: Policy = "defer"
    ) -> LogicalAction:
        """Declare a logical action."""
        return LogicalAction(name, self, min_delay, min_spacing, policy)

    def physical_action(
        self, name: str, min_delay: int = 0, min_spacing: int = 0, policy: Policy = "defer"
    ) -> PhysicalAction:
        """Declare a physical action."""
        return PhysicalAction(name, self, min_delay, min_spacing, policy)

    def mode(self, name: str, initial: bool = False) -> Mode:
        """Declare a mode; use it as ``with self.mode(...):`` around what lives in it."""
        self._check_phase(f"declare mode {name}")
        mode = Mode(name, self, initial)
        self._claim(name, mode)
        self._modes.append(mode)
        return mode

    def reset_state(self, name: str, initial: T) -> T:
        """Declare state ``name`` reinitialised to ``initial`` when its mode is reset."""
        self._reset_states.append((self._declaring_mode or self._enclosing_mode, name, initial))
        value = copy.deepcopy(initial)
        setattr(self, name, value)
        return value

    def reaction(
        self,
        body: Body,
        *,
        triggers: Sequence[Any],
        sources: Sequence[Any] = (),
        effects: Sequence[Any] = (),
        deadline: int | None = None,
        handler: Body | None = None,
        name: str | None = None,
    ) -> Reaction:
        """Declare a reaction. Order of declaration is order of execution within a reactor.

        A multiport or a bank's port in ``triggers``, ``sources`` or ``effects`` stands for
        all of its channels. A reaction may read only what it declared (as a trigger or a
        source) and write, schedule or switch to only its effects.
        """
        self._check_phase("declare a reaction")
        # A multiport or channel group stands for its channels (checked in three plain loops:
        # this runs for every reaction of every program).
        grouped = False
        for e in triggers:
            if type(e) in _GROUPS:
                grouped = True
        for e in effects:
            if type(e) in _GROUPS:
                grouped = True
        if sources:
            for e in sources:
                if type(e) in _GROUPS:
                    grouped = True
        if grouped:
            triggers, sources, effects = expand(triggers), expand(sources), expand(effects)
        if not triggers:
            raise ValidationError(f"a reaction of {self.fqn} has no triggers")
        if (deadline is None) != (handler is None):
            raise ValidationError(f"a reaction of {self.fqn}: a deadline needs a handler")
        if deadline is not None and deadline < 0:
            raise ValidationError(f"a reaction of {self.fqn}: negative deadline")
        position = len(self._reactions)
        rname = name or getattr(body, "__name__", None) or f"reaction_{position}"
        if not rname.isidentifier() or rname == "<lambda>":
            rname = f"reaction_{position}"
        if self._reactions and any(r.name == rname for r in self._reactions):
            rname = f"{rname}_{position}"
        reaction = Reaction(
            self, rname, body, triggers, sources, effects, deadline, handler, position
        )
        self._reactions.append(reaction)
        return reaction

    def bank(
        self, name: str, width: int, cls: Callable[..., R], /, *args: Any, **kwargs: Any
    ) -> Bank[R]:
        """Instantiate a bank, LF's ``name = new[width] cls(...)``: ``width`` members, each
        made as ``cls(name, self, *args, **kwargs)``, with ``bank_index`` 0 to width - 1.

        A member's parameters may depend on its index, as an LF parameter expression may read
        ``bank_index``: give ``each=lambda i: {...}`` (keyword arguments per member, merged
        over ``kwargs``), or let the member read ``self.bank_index`` in its ``__init__``.
        """
        each: Callable[[int], dict[str, Any]] | None = kwargs.pop("each", None)
        self._check_phase(f"add bank {name}")
        if isinstance(width, bool) or not isinstance(width, int) or width < 0:
            raise ValidationError(f"bank {self.fqn}.{name}: width must be an int >= 0")
        if not name.isidentifier() or keyword.iskeyword(name):
            raise ValidationError(f"bank name {name!r} is not an identifier")
        bank: Bank[R] = Bank(name, self)
        self._claim(name, bank)
        try:
            for i in range(width):
                self._building = (bank, i)
                params = {**kwargs, **each(i)} if each is not None else kwargs
                member = cls(name, self, *args, **params)
                if not isinstance(member, Reactor) or member.parent is not self:
                    raise ValidationError(f"bank {bank.fqn}: {cls!r} did not make a member")
                bank._members.append(member)
        finally:
            self._building = None
        return bank

    def connect(
        self,
        source: Any,
        destination: Any,
        *,
        after: int | None = None,
        physical: bool = False,
        broadcast: bool = False,
    ) -> None:
        """Connect ports: LF's ``source -> destination [after d]``.

        Each end is a port, a multiport, a bank's port (``bank.out``), :func:`interleaved`
        of one, or a list of those, concatenated; channel ``i`` feeds channel ``i``.
        ``after`` (ns) delays delivery, ``after=0`` by one microstep. ``physical`` is LF's
        ``~>``: the value arrives at a tag read from the physical clock (plus ``after``).
        ``broadcast`` is LF's ``(source)+ -> destination``: the source channels repeat
        until every destination channel is fed. Widths that do not match warn (as in LF)
        and leave the extra channels unconnected.
        """
        if self._env is not None:  # tested here so the message is only built when raised
            self._check_phase(f"connect {_label(source)} -> {_label(destination)}")
        if after is not None and (
            isinstance(after, bool) or not isinstance(after, int) or after < 0
        ):
            what = "negative delay" if isinstance(after, int) else "after must be an int (ns)"
            raise ValidationError(f"{_label(source)} -> {_label(destination)}: {what}")
        mode = self._declaring_mode
        if isinstance(source, Port) and isinstance(destination, Port) and not destination._feeders:
            # The common case, in short: one channel to a port nothing feeds yet.
            c = Connection(self, source, destination, after, physical, mode, len(self._connections))
            destination._feeders = (c,)
            self._connections.append(c)
            return
        if isinstance(source, Port) and isinstance(destination, Port):
            pairs = [(source, destination)]
        else:
            pairs = pair(self.fqn, channels(source), channels(destination), broadcast)
        statement = len(self._connections)  # unique per call that connects anything
        for src, dst in pairs:
            for other in dst._feeders:
                if other.mode is None or mode is None or other.mode is mode:
                    raise ValidationError(
                        f"{dst.kind} {dst.fqn} is fed by two connections: "
                        f"{other.source.fqn} and {src.fqn}"
                    )
            c = Connection(self, src, dst, after, physical, mode, statement)
            dst._feeders = [*dst._feeders, c]
            self._connections.append(c)

    # ---------------------------------------------------------------- runtime

    @property
    def env(self) -> Environment:
        """The environment running this program."""
        env = self._env
        if env is None:
            raise PhaseError(f"{self.fqn} is not part of a running program")
        return env

    @env.setter
    def env(self, value: object) -> None:
        _refuse(self, "env", "the environment running it")

    @property
    def tag(self) -> Tag:
        """The current tag."""
        return self.env.tag

    @tag.setter
    def tag(self, value: object) -> None:
        _refuse(self, "tag", "the current tag")

    def logical_time(self) -> int:
        """Logical time of the current tag, ns since start."""
        return self.env.tag.time

    def physical_time(self) -> int:
        """Physical time, ns since start, read through the environment's boundary."""
        return self.env.physical_time("read")

    def lag(self) -> int:
        """Physical minus logical time now, ns."""
        env = self.env
        return env.physical_time("lag") - env.tag.time

    def update_deadline(self, deadline: int) -> None:
        """Change the running reaction's deadline to ``deadline`` ns (LF ``update_deadline``).

        It holds from now on: for a ``check_deadline()`` later in this body and for every
        later invocation. The execution order stays the one assembly inferred.
        """
        self.env.update_deadline(deadline)

    def check_deadline(self) -> bool:
        """If the running reaction's deadline has passed, run its handler now; return True.

        The body continues afterwards, and what it writes later overwrites the handler's.
        """
        return self.env.check_deadline()

    def request_stop(self) -> None:
        """Stop at the next microstep; shutdown reactions run there."""
        self.env.request_stop()

    def set_mode(self, mode: Mode, history: bool = False) -> None:
        """Switch this reactor to ``mode`` after the current tag (reset unless ``history``)."""
        env = self.env
        reaction = env.current_reaction
        if reaction is None or mode not in reaction._effect_set:
            raise UndeclaredEffectError(
                reaction.fqn if reaction else "<none>", mode.fqn, "mode transition"
            )
        if mode.reactor is not self:
            raise ValidationError(f"{mode.fqn} is not a mode of {self.fqn}")
        env._transitions[self] = (mode, history)

    def elapse(self, duration: int) -> None:
        """Declare that the running reaction spent ``duration`` ns (a modelled call).

        The simulated clock advances by it; the real clock sleeps it, so both modes see the
        same lag.
        """
        self.env.clock.sleep(duration)

    def call(self, name: str, request: Any, perform: Callable[[], tuple[Any, int]]) -> Any:
        """Perform an external call through the environment's boundary.

        ``perform`` returns ``(reply, duration_ns)``. The boundary decides whether to
        perform it (live), answer from a journal (replay) or ask a model (fuzzing).
        """
        return self.env.boundary.call(name, request, perform)[0]

    def timed_call(
        self, name: str, request: Any, perform: Callable[[], tuple[Any, int]]
    ) -> tuple[Any, int]:
        """:meth:`call`, also returning the call's duration (ns) as the boundary accounted
        for it: the one latency a program should report (journaled, replayed, edited)."""
        return self.env.boundary.call(name, request, perform)

    def random(self, name: str = "random") -> float:
        """A random float in [0, 1), drawn through the boundary so it can be replayed."""
        return self.env.boundary.random(name)

    @property
    def current_mode(self) -> Mode | None:
        """The mode this reactor is in (None if it has no modes)."""
        return self._current_mode

    @current_mode.setter
    def current_mode(self, value: object) -> None:
        _refuse(self, "current_mode", "the mode it is in")


def _label(element: object) -> str:
    """A connection end for a message: its name, or its elements' names."""
    fqn = getattr(element, "fqn", None)
    if isinstance(fqn, str):
        return fqn
    if isinstance(element, list | tuple):
        return ", ".join(_label(e) for e in element)
    return repr(element)


def _refuse(reactor: Reactor, attribute: str, what: str) -> None:
    raise ValidationError(
        f"{reactor.fqn}: cannot assign {attribute!r}, {what}; give the attribute another name"
    )


#: The public names of the reactor API, which no attribute or subclass member may hide.
API = frozenset(n for n in vars(Reactor) if not n.startswith("_"))


#: Classes whose members were checked (see check_names).
checked_classes: set[type] = {Reactor}


def check_names(reactor: Reactor) -> None:
    """Refuse a subclass member that hides part of the reactor API (checked once a class)."""
    cls = type(reactor)
    if cls in checked_classes:
        return
    for klass in cls.__mro__:
        if klass is Reactor:
            break
        clash = API & vars(klass).keys()
        if clash:
            name = min(clash)
            raise ValidationError(
                f"{klass.__qualname__}.{name} hides Reactor.{name} (reactor {reactor.fqn}); "
                f"give it another name"
            )
    checked_classes.add(cls)
