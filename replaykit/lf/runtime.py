"""What the Python target gives a reaction body, on replaykit's executor.

Names and behaviour follow LF's Python target (``pythontarget.c``, ``python_time.c``,
``python_tag.c`` in reactor-c; ``LinguaFrancaBase`` in lf-python-support): the ``lf``
module (``lf.time.logical()``, ``lf.tag()``, ``lf.request_stop()``, ...), :class:`Tag`,
:class:`Make`, :class:`ReactorBase` (the base of every generated reactor class: parameters,
``bank_index``, ``check_deadline``, ``update_deadline``), the time-unit functions and the
capsules a body receives for modes and multiports.

Every reading of the outside world (physical time, the start time of the run) goes through
the executor's boundary, so a journal records it live and answers it in replay. Logical
time needs no journal: it is the tag. Absolute times are the run's start time (journaled
once, as the call ``lf.start_time``) plus elapsed time.
"""

from __future__ import annotations

import threading
import time as _time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from ..errors import PhaseError, ReplayKitError
from ..reactor import Environment, Mode, Reactor

if TYPE_CHECKING:
    from .interpose import Served

BILLION = 1_000_000_000
FOREVER = 2**63 - 1
#: ``LinguaFrancaBase.constants.NEVER`` (not the int64 bound ``never`` compiles to).
NEVER = -0xFFFFFFFFFFFFFFFF
instant_t = int
interval_t = int


def NSEC(t: Any) -> Any:
    return t


def USEC(t: Any) -> Any:
    return t * 1_000


def MSEC(t: Any) -> Any:
    return t * 1_000_000


def SEC(t: Any) -> Any:
    return t * BILLION


def MINUTE(t: Any) -> Any:
    return t * 60 * BILLION


def HOUR(t: Any) -> Any:
    return t * 3_600 * BILLION


def DAY(t: Any) -> Any:
    return t * 86_400 * BILLION


def WEEK(t: Any) -> Any:
    return t * 604_800 * BILLION


#: The name of the boundary call that journals the run's start time (ns since the epoch).
START_CALL = "lf.start_time"
#: Readings of a standing simulated clock in a row, by one program at one tag, that are
#: taken for a busy-wait (see :meth:`Context.polled`).
POLL_LIMIT = 100_000


class PollingError(ReplayKitError):
    """A reaction busy-waits for physical time on a simulated clock (exit 1)."""

    exit_code = 1


class Context:
    """One built LF program's link to its run: the executor, the journal, the world.

    ``live`` is None in replay: nothing is performed, only journaled answers are served.
    """

    def __init__(
        self, main_file: str, package_dir: str, live: Served | None, tracing: bool = False
    ) -> None:
        self.main_file = main_file
        self.source_dir = main_file.rsplit("/", 1)[0] if "/" in main_file else "."
        self.package_dir = package_dir
        self.live = live
        #: True in replay: the program's printing is not shown again.
        self.quiet = live is None
        self.main: Reactor | None = None
        #: The ``lf`` module the program's code sees (set when its module is made).
        self.module: LFModule | None = None
        self._env: Environment | None = None
        #: The thread that runs the program's reactions (the one that built it).
        self.thread = threading.get_ident()
        self._start_ns: int | None = None
        self._wall_at_build = _time.time_ns()
        self.tracing = tracing
        self._last_read: int | None = None
        self._last_tag: Any = None
        self._same_reads = 0
        self._trace_events: list[str] = []

    # --------------------------------------------------------------- the run

    @property
    def env(self) -> Environment | None:
        """The running environment, or None before the program is assembled."""
        env = self._env
        if env is None and self.main is not None:
            try:
                env = self._env = self.main.env
            except PhaseError:
                return None
        return env

    def journaled(self) -> Environment | None:
        """The environment if this call comes from a reaction (so it can be journaled)."""
        env = self.env
        if env is None or threading.get_ident() != self.thread:
            return None
        return env

    def physical_elapsed(self, reason: str) -> int:
        """Physical time since start, ns, through the journal (real time outside a run)."""
        env = self.journaled()
        if env is None:
            return _time.time_ns() - self.start_ns()
        return self.polled(env, env.boundary.read_clock(reason))

    def polled(self, env: Environment, now: int) -> int:
        """Note a reading of physical time; fail a reaction that polls a clock that stands.

        A simulated clock only moves when the program waits, sleeps or calls out, so a
        reaction that busy-waits for physical time to pass would spin for ever. (A replay
        serves what was recorded, which ends.)
        """
        if self.live is None or not env.clock.simulated:
            return now
        if now != self._last_read or env.tag != self._last_tag:
            self._last_read, self._last_tag, self._same_reads = now, env.tag, 0
            return now
        self._same_reads += 1
        if self._same_reads >= POLL_LIMIT:
            raise PollingError(
                f"a reaction read physical time {POLL_LIMIT:,} times at tag {env.tag} and it "
                "never moved: it waits for time to pass, which a simulated clock does only "
                "when the program sleeps or calls out; run it with --realtime"
            )
        return now

    def start_ns(self) -> int:
        """The run's start time, ns since the epoch (journaled at its first use)."""
        if self._start_ns is None:
            env = self.journaled()
            wall = self._wall_at_build
            if env is None:
                return wall
            start, _ = env.boundary.call(START_CALL, None, lambda: (wall, 0))
            self._start_ns = int(start)
        return self._start_ns

    def logical_elapsed(self) -> int:
        env = self.env
        return env.tag.time if env is not None else 0

    def microstep(self) -> int:
        env = self.env
        return env.tag.microstep if env is not None else 0

    def register_trace_event(self, description: str) -> int:
        """A handle for a user trace event: 0 unless the target enables tracing (as in LF).

        The events themselves are not written anywhere: replaykit's trace is the record.
        """
        if not self.tracing:
            return 0
        self._trace_events.append(description)
        return len(self._trace_events)

    def request_stop(self) -> None:
        env = self.env
        if env is not None:
            env.request_stop()

    def sleep(self, seconds: float) -> None:
        """``time.sleep`` in a reaction: the executor's clock passes the time."""
        env = self.journaled()
        if env is None:
            _time.sleep(seconds)
        elif seconds > 0:
            env.clock.sleep(round(seconds * BILLION))


# ------------------------------------------------------------------- lf module


class Tag:
    """LF's ``Tag``: ``time`` (ns since the epoch) and ``microstep``, read-only, ordered."""

    __slots__ = ("_microstep", "_time")

    def __init__(self, time: int, microstep: int) -> None:
        self._time = time
        self._microstep = microstep

    @property
    def time(self) -> int:
        return self._time

    @property
    def microstep(self) -> int:
        return self._microstep

    def _key(self, other: object) -> tuple[int, int]:
        if not isinstance(other, Tag):
            raise TypeError(f"cannot compare Tag with {type(other).__name__}")
        return (other._time, other._microstep)

    def __eq__(self, other: object) -> bool:
        return (self._time, self._microstep) == self._key(other)

    def __ne__(self, other: object) -> bool:
        return (self._time, self._microstep) != self._key(other)

    def __lt__(self, other: object) -> bool:
        return (self._time, self._microstep) < self._key(other)

    def __le__(self, other: object) -> bool:
        return (self._time, self._microstep) <= self._key(other)

    def __gt__(self, other: object) -> bool:
        return (self._time, self._microstep) > self._key(other)

    def __ge__(self, other: object) -> bool:
        return (self._time, self._microstep) >= self._key(other)

    def __hash__(self) -> int:
        return hash((self._time, self._microstep))

    def __str__(self) -> str:
        return f"Tag(time={self._time}, microstep={self._microstep})"

    __repr__ = __str__


class Make:
    """An empty object to hang attributes on (the capsule of a contained reactor)."""

    def __repr__(self) -> str:
        return f"Make({', '.join(f'{k}={v!r}' for k, v in vars(self).items())})"


class _Time:
    """``lf.time``."""

    def __init__(self, ctx: Context) -> None:
        self._ctx = ctx

    def logical(self) -> int:
        return self._ctx.start_ns() + self._ctx.logical_elapsed()

    def logical_elapsed(self) -> int:
        return self._ctx.logical_elapsed()

    def physical(self) -> int:
        ctx = self._ctx
        return ctx.start_ns() + ctx.physical_elapsed("lf.time.physical")

    def physical_elapsed(self) -> int:
        return self._ctx.physical_elapsed("lf.time.physical_elapsed")

    def start(self) -> int:
        return self._ctx.start_ns()


class LFModule:
    """The ``lf`` module of one program (``import LinguaFranca<Name> as lf``)."""

    Tag: type[Tag] = Tag

    def __init__(self, ctx: Context) -> None:
        self._ctx = ctx
        self.time = _Time(ctx)

    def tag(self) -> Any:
        ctx = self._ctx
        return Tag(ctx.start_ns() + ctx.logical_elapsed(), ctx.microstep())

    @staticmethod
    def tag_compare(a: Any, b: Any) -> int:
        if a < b:
            return -1
        return 1 if a > b else 0

    def request_stop(self) -> None:
        self._ctx.request_stop()

    def source_directory(self) -> str:
        return self._ctx.source_dir

    def package_directory(self) -> str:
        return self._ctx.package_dir

    @staticmethod
    def check_deadline(reactor: ReactorBase, invoke_handler: bool = True, /) -> bool:
        return reactor.check_deadline(invoke_handler)

    @staticmethod
    def update_deadline(reactor: ReactorBase, ns: int, /) -> None:
        reactor.update_deadline(ns)

    @staticmethod
    def register_user_trace_event(reactor: ReactorBase, description: str, /) -> int:
        return reactor.register_user_trace_event(description)

    @staticmethod
    def tracepoint_user_event(reactor: ReactorBase, handle: int, /) -> None:
        return None

    @staticmethod
    def tracepoint_user_value(reactor: ReactorBase, handle: int, value: int, /) -> None:
        return None

    @staticmethod
    def get_fed_maxwait() -> int:
        raise RuntimeError("get_fed_maxwait() is only for decentralized federated programs")

    @staticmethod
    def set_fed_maxwait(ns: int) -> None:
        raise RuntimeError("set_fed_maxwait() is only for decentralized federated programs")

    @staticmethod
    def start(argv: Any = None) -> None:
        raise RuntimeError("the program is already running")


# ----------------------------------------------------------------- reactor base


class ReactorBase:
    """Base of the class generated for every LF reactor: the ``self`` of its bodies.

    The builder sets ``_lf_reactor`` (the executor's reactor this instance lives in),
    ``_lf_ctx``, ``_bank_index`` and one ``_<param>`` per parameter, read through a property.
    """

    _lf_reactor: Reactor
    _lf_ctx: Context
    _bank_index: int = 0

    @property
    def bank_index(self) -> int:
        return self._bank_index

    def check_deadline(self, invoke_deadline_handler: bool = True) -> bool:
        """Whether the running reaction's deadline has passed; if so, and asked, run its
        handler at once (the body continues afterwards)."""
        reactor = self._lf_reactor
        env = reactor.env
        reaction = env.current_reaction
        if reaction is None or reaction.deadline is None:
            return False
        if invoke_deadline_handler:
            missed = reactor.check_deadline()
            if not missed:
                self._lf_ctx.polled(env, env.clock.now())
            return missed
        now = self._lf_ctx.polled(env, env.boundary.read_clock("check_deadline"))
        return now - env.tag.time > reaction.deadline

    def update_deadline(self, ns: int) -> None:
        """Change the running reaction's deadline, for this and later invocations."""
        self._lf_reactor.update_deadline(int(ns))

    def register_user_trace_event(self, description: str) -> int:
        return self._lf_ctx.register_trace_event(description)

    def tracepoint_user_event(self, handle: int) -> None:
        return None

    def tracepoint_user_value(self, handle: int, value: int) -> None:
        return None

    def lf_module(self) -> LFModule:
        module = self._lf_ctx.module
        assert module is not None
        return module


# ---------------------------------------------------------------------- capsules


class ModeCapsule:
    """A mode named among a reaction's effects: ``M.set()`` switches to it after the tag."""

    __slots__ = ("history", "mode", "reactor")

    def __init__(self, reactor: Reactor, mode: Mode, history: bool) -> None:
        self.reactor = reactor
        self.mode = mode
        self.history = history

    def set(self) -> None:
        self.reactor.set_mode(self.mode, self.history)


class Multiport:
    """A multiport as a body sees it: ``p[i]``, ``len(p)``, iteration over channels."""

    __slots__ = ("channels",)
    value = None
    is_present = False

    def __init__(self, channels: list[Any]) -> None:
        self.channels = channels

    @property
    def width(self) -> int:
        return len(self.channels)

    def __getitem__(self, i: int) -> Any:
        if not isinstance(i, int):
            raise TypeError(f"multiport index must be an int, not {type(i).__name__}")
        return self.channels[i]

    def __setitem__(self, i: int, value: Any) -> None:
        raise TypeError("a multiport channel cannot be assigned; use p[i].set(value)")

    def __len__(self) -> int:
        return len(self.channels)

    def __iter__(self) -> Iterator[Any]:
        return iter(self.channels)

    def __repr__(self) -> str:
        return f"<multiport of width {len(self.channels)}>"
