"""Reactors: the unit of composition, with ports, timers, actions, reactions and modes.

A program is a tree of reactors. Each declares its elements in ``__init__`` and wires its
children with :meth:`Reactor.connect`. Reaction bodies are plain callables (usually bound
methods) and reach the runtime through the reactor: :attr:`tag`, :meth:`physical_time`,
:meth:`check_deadline`, :meth:`request_stop`, :meth:`set_mode`, :meth:`call`.
"""

from __future__ import annotations

import copy
import keyword
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

from ..errors import PhaseError, UndeclaredEffectError, ValidationError
from .action import LogicalAction, PhysicalAction, Policy
from .mode import Mode
from .port import Input, Output, Port
from .reaction import Body, Reaction
from .tag import Tag
from .timer import Timer
from .trigger import Reset, Shutdown, Startup, Trigger

if TYPE_CHECKING:
    from .scheduler import Environment

T = TypeVar("T")
B = TypeVar("B", Startup, Shutdown, Reset)

RESERVED = frozenset({"startup", "shutdown", "reset"})


class Connection:
    """A connection declared in a container: ``source -> destination [after delay]``."""

    __slots__ = ("container", "delay", "destination", "source")

    def __init__(self, container: Reactor, source: Port, destination: Port, delay: int | None):
        self.container = container
        self.source = source
        self.destination = destination
        self.delay = delay

    def __repr__(self) -> str:
        after = "" if self.delay is None else f" after {self.delay} ns"
        return f"<connection {self.source.fqn} -> {self.destination.fqn}{after}>"


class Reactor:
    """Base class of every reactor. Subclass it and declare elements in ``__init__``."""

    def __init__(self, name: str, parent: Reactor | None = None) -> None:
        if not name.isidentifier() or keyword.iskeyword(name):
            raise ValidationError(f"reactor name {name!r} is not an identifier")
        self.name = name
        self.parent = parent
        #: Fully qualified name: the names from the top-level reactor down, dot-separated.
        self.fqn: str = name if parent is None else f"{parent.fqn}.{name}"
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
            parent._check_phase("add a child")
            parent._claim(name, self)
            parent._children.append(self)
        # startup, shutdown and reset are made on first access (see _builtin): most reactors
        # never mention them, and the three would cost as much as the rest of the reactor.
        self._startup: Startup | None = None
        self._shutdown: Shutdown | None = None
        self._reset: Reset | None = None

    # ---------------------------------------------------------------- identity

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

    def _register(self, trigger: Trigger) -> None:
        if self._env is not None:  # tested here so the message is only built when raised
            self._check_phase(f"declare {trigger.name}")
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

    @property
    def shutdown(self) -> Shutdown:
        """Present at the final tag of the run."""
        trigger = self._shutdown
        return trigger if trigger is not None else self._builtin(Shutdown)

    @property
    def reset(self) -> Reset:
        """Present when a mode this reactor is in is entered by a reset transition."""
        trigger = self._reset
        return trigger if trigger is not None else self._builtin(Reset)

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

    def input(self, name: str) -> Input:
        """Declare an input port."""
        return Input(name, self)

    def output(self, name: str) -> Output:
        """Declare an output port."""
        return Output(name, self)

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
        """Declare a reaction. Order of declaration is order of execution within a reactor."""
        self._check_phase("declare a reaction")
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

    def connect(self, source: Port, destination: Port, *, after: int | None = None) -> None:
        """Connect two ports; ``after`` (ns) delays delivery, ``after=0`` by one microstep."""
        if self._env is not None:  # tested here so the message is only built when raised
            self._check_phase(f"connect {source.fqn} -> {destination.fqn}")
        if after is not None and after < 0:
            raise ValidationError(f"{source.fqn} -> {destination.fqn}: negative delay")
        if destination._fed_by is not None:
            raise ValidationError(
                f"input {destination.fqn} is fed by two connections: "
                f"{destination._fed_by[0].fqn} and {source.fqn}"
            )
        destination._fed_by = (source, after)
        self._connections.append(Connection(self, source, destination, after))

    def connect_all(
        self, sources: Sequence[Port], destinations: Sequence[Port], *, after: int | None = None
    ) -> None:
        """Connect ports pairwise; one source fans out to every destination."""
        if len(sources) == 1:
            sources = list(sources) * len(destinations)
        if len(sources) != len(destinations):
            raise ValidationError(
                f"{self.fqn}: {len(sources)} sources for {len(destinations)} destinations"
            )
        for s, d in zip(sources, destinations, strict=True):
            self.connect(s, d, after=after)

    # ---------------------------------------------------------------- runtime

    @property
    def env(self) -> Environment:
        """The environment running this program."""
        env = self._env
        if env is None:
            raise PhaseError(f"{self.fqn} is not part of a running program")
        return env

    @property
    def tag(self) -> Tag:
        """The current tag."""
        return self.env.tag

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
        reaction = env._current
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
