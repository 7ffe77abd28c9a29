"""Properties a fuzzed run must satisfy, and which ones each scenario declares.

A :class:`Property` makes a fresh :class:`Checker` for every run. The checker is an
:class:`~replaykit.reactor.Observer`: it only listens (so it works the same on a fuzzed run,
on a replay of a saved trace and on a live recording) and, after the run,
:meth:`Checker.verdict` returns None if the property held or one line saying where and how
it failed.

Built-ins:

``determinism``
    The fuzzed run, written to MCAP and replayed by ``replay verify``, is bit-identical.
``determinism-memory``
    The same, replayed in memory from :meth:`MemoryRecorder.journal` (every tag digest
    compared); what the 10,000-run benchmark uses.
``robustness``
    No reply, however malformed, and no timing makes the program raise or end with a failing
    exit status.
``liveness``
    Whenever the lag at the LLM reaction exceeds its deadline (the deadline handler runs),
    the fallback's answer reaches the planner at that tag: the planner's ``ctrl``/``instr``
    inputs then hold what LLMInference last wrote at that tag, or, if the handler stayed
    silent because it would have repeated itself, the fallback's answer.
``safety``
    Stop sign: the car is at 0 m/s before passing the sign, or an actuation command reaches
    the car within 300 ms of the first tag where s <= 25 m and v > 2.5 m/s.
``throttle``
    At most one corrective instruction (a spoken WARNING) per ``warning_throttle`` of logical
    time (one second: the paper's throttling, so the driver is not overwhelmed).
``tokens``
    LLMInference only ever emits a control token of NONE, WARNING, ACTUATE, whatever the
    reply (the parser normalises or rejects everything else).
``timeliness``
    The deadline is achievable: no deadline miss has a lag at or below the latency
    model's floor (the fastest of the measured calls). It fails exactly when a deadline is
    set below the latency floor.

Declarations: a scenario's TOML forbids unknown keys, so for now the properties of each
scenario are declared here (:data:`SCENARIO_PROPERTIES`) and extended with
:func:`declare`; :func:`register` adds a property written in Python.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..reactor import Environment, Observer, Port, Reaction, Tag
from ..reactor.tag import format_time

if TYPE_CHECKING:
    from .target import FuzzRun

MS = 1_000_000


class Checker(Observer):
    """Observes one run; :meth:`verdict` judges it afterwards."""

    def verdict(self, run: FuzzRun) -> str | None:
        """None if the property held, else one line describing the failure."""
        raise NotImplementedError


@dataclass(frozen=True)
class Property:
    """A named property: ``checker()`` makes a fresh :class:`Checker` per run."""

    name: str
    description: str
    checker: Callable[[], Checker]
    #: Kinds of coach scenario it applies to (empty: any program).
    kinds: tuple[str, ...] = ()
    #: Needs a coach program (binds to its reactors).
    coach: bool = True
    #: Reads the run's records (``run.recorder``'s messages or journal), not only its
    #: observations and final digest. A campaign whose properties all say False records
    #: its runs as digests only (:class:`~.target.DigestRecorder`); a property registered
    #: without saying is given the records.
    records: bool = True


# -------------------------------------------------------------------- checkers


class _CoachChecker(Checker):
    """Binds to the coach program's reactors when the run starts."""

    def started(self, env: Environment) -> None:
        main: Any = env.main
        self.program = main
        self.llm = main.coach.llm
        self.planner = main.coach.planner
        self.scenario = main.scenario


class Robustness(Checker):
    """No exception escapes the run, and the program does not end it with a failing exit
    status (an LF program's ``exit(n)``, n != 0)."""

    def verdict(self, run: FuzzRun) -> str | None:
        if run.error is not None:
            return f"the run raised {type(run.error).__name__}: {run.error}"
        status = getattr(getattr(run, "env", None), "exit_status", None)
        if status:
            return f"the program ended the run with exit status {status} at tag {run.env.tag}"
        return None


class MemoryDeterminism(Checker):
    """Replay the journal in memory; every tag digest must match."""

    def verdict(self, run: FuzzRun) -> str | None:
        if run.error is not None:
            return None  # robustness judges runs that raised
        return replay_in_memory(run)


def replay_in_memory(run: FuzzRun) -> str | None:
    """Re-execute ``run`` from its own journal; None if bit-identical, else where not."""
    from ..journal.boundary import JournalBoundary, ReplaySource
    from ..reactor import SimulatedClock
    from ..trace.recorder import MemoryRecorder
    from .target import prepare

    prep = prepare(run.target)
    built = prep.spec.build(run.target.config, None)
    again = MemoryRecorder(prep.spec.log_ports)
    env = Environment(
        built.main,
        timeout=built.timeout,
        keepalive=built.keepalive,
        clock=SimulatedClock(),
        boundary=JournalBoundary(ReplaySource(run.recorder.journal()), sink=again.entry),
        observer=again,
    )
    try:
        env.run()
    except Exception as e:
        return f"the in-memory replay raised {type(e).__name__}: {e}"
    want = [d for t, _, d in run.recorder.messages if t == "/digest"]
    got = [d for t, _, d in again.messages if t == "/digest"]
    if want == got and again.final_digest == run.recorder.final_digest:
        return None
    for i, (a, b) in enumerate(zip(want, got)):
        if a != b:
            return f"replay differs at tag #{i}: recorded {a.decode()[:80]}, got {b.decode()[:80]}"
    return f"replay has {len(got)} tags, the run {len(want)}"


class McapDeterminism(Checker):
    """Write the run to a temporary MCAP file and ``verify`` it."""

    def verdict(self, run: FuzzRun) -> str | None:
        if run.error is not None:
            return None
        from ..replay.verify import verify
        from .target import save_run

        fd, path = tempfile.mkstemp(suffix=".mcap", prefix="replaykit-fuzz-")
        os.close(fd)
        try:
            save_run(run, path, {"property": "determinism", "probe": True})
            report = verify(path)
        finally:
            os.unlink(path)
        if report.identical:
            return None
        d = report.divergence
        return f"replay verify diverges: {d.message if d else 'unknown'}"


class Liveness(_CoachChecker):
    """The fallback's answer reaches the planner at every tag where the handler runs."""

    def started(self, env: Environment) -> None:
        super().started(env)
        self.where: dict[Tag, str] = {}
        self.expected: dict[Tag, tuple[str, str]] = {}
        self.written: dict[Tag, list[Any]] = {}
        self.failure: str | None = None

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        if reaction.reactor is self.llm:
            self.where[tag] = f"{where}, lag {lag / MS:g} ms"

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        if handler and reaction.reactor is self.llm and tag not in self.expected:
            from ..coach.fallback import fallback_policy

            llm: Any = self.llm
            rd, v, head, steer = llm._inputs()
            self.expected[tag] = fallback_policy(
                self.scenario.fallback, rd, v, steer=steer, head=head
            )

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        if reaction.reactor is self.llm and tag in self.expected:
            w = self.written.setdefault(tag, [None, None])
            llm: Any = self.llm
            if port is llm.control:
                w[0] = value
            elif port is llm.instruction:
                w[1] = value

    def tag_ended(self, tag: Tag) -> None:
        expected = self.expected.get(tag)
        if expected is None or self.failure is not None:
            return
        held = (self.planner.ctrl.value, self.planner.instr.value)
        w = self.written.get(tag)
        want = (
            (w[0] if w[0] is not None else held[0], w[1] if w[1] is not None else held[1])
            if w
            else expected
        )
        if held != want:
            why = (
                "the handler stayed silent (it had said so before)"
                if not w
                else "LLMInference's output did not arrive"
            )
            self.failure = (
                f"deadline miss ({self.where.get(tag, '?')}) at tag {_tag(tag)}: the fallback "
                f"says {expected[0]}|{expected[1]} but {why}; the planner holds "
                f"{held[0]}|{held[1]}"
            )

    def verdict(self, run: FuzzRun) -> str | None:
        return self.failure


class StopSafety(_CoachChecker):
    """Stop sign: stopped before the sign, or an actuation within 300 ms of the condition."""

    def __init__(self, rd: float = 25.0, v: float = 2.5, within_ns: int = 300 * MS) -> None:
        self.rd = rd
        self.v = v
        self.within = within_ns

    def started(self, env: Environment) -> None:
        super().started(env)
        self.car_v = self.program.car.velocity
        self.rd_port = self.program.environment.displacement
        self.act = self.planner.act
        self.delay = self.scenario.timing.actuation_delay
        self.now_v: float | None = None
        self.now_rd: float | None = None
        self.last_rd = float(self.scenario.plant.distance)
        self.condition: tuple[Tag, float, float] | None = None
        self.stopped_before: Tag | None = None
        self.passed: tuple[Tag, float] | None = None
        self.arrivals: list[tuple[int, str]] = []

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        if port is self.car_v:
            self.now_v = float(value)
        elif port is self.rd_port:
            self.now_rd = float(value)
        elif port is self.act:
            self.arrivals.append((tag.time + self.delay, str(value)))

    def tag_ended(self, tag: Tag) -> None:
        v, rd = self.now_v, self.now_rd
        self.now_v = self.now_rd = None
        if v is None:
            return
        rd = self.last_rd if rd is None else rd
        before = self.last_rd
        self.last_rd = rd
        if before <= 0.0:
            return
        if rd > 0.0 and v == 0.0 and self.stopped_before is None:
            self.stopped_before = tag
        if rd <= 0.0 and self.passed is None:
            self.passed = (tag, v)
        if self.condition is None and rd <= self.rd and v > self.v:
            self.condition = (tag, rd, v)

    def verdict(self, run: FuzzRun) -> str | None:
        if self.condition is None or self.stopped_before is not None:
            return None
        tag, rd, v = self.condition
        if any(tag.time <= t <= tag.time + self.within for t, _ in self.arrivals):
            return None
        first = next((t for t, _ in self.arrivals if t >= tag.time), None)
        late = (
            f"the first actuation after it arrived at {format_time(first)}"
            if first
            else "no actuation reached the car after it"
        )
        end = f"passed the sign at {self.passed[1]:.2f} m/s" if self.passed else "did not stop"
        return (
            f"at {format_time(tag.time)} (s = {rd:.2f} m, v = {v:.2f} m/s) no actuation "
            f"reached the car within {self.within / MS:g} ms: {late}; the car {end}"
        )


class Timeliness(_CoachChecker):
    """No deadline miss with a lag at or below the latency model's floor."""

    def started(self, env: Environment) -> None:
        super().started(env)
        self.failure: str | None = None

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        if reaction.reactor is not self.llm or self.failure is not None:
            return
        floor = _floor_ns(self.program)
        if lag <= floor:
            self.failure = (
                f"deadline miss ({where}) at tag {_tag(tag)} with lag {lag / MS:g} ms, not more "
                f"than the fastest measured call ({floor / MS:g} ms): the deadline "
                f"({reaction.deadline / MS if reaction.deadline else 0:g} ms) is below the "
                "latency floor"
            )

    def verdict(self, run: FuzzRun) -> str | None:
        return self.failure


class Throttle(_CoachChecker):
    """Spoken warnings at least ``warning_throttle`` apart."""

    def started(self, env: Environment) -> None:
        super().started(env)
        self.last: int | None = None
        self.failure: str | None = None

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        if port is not self.planner.planned_instr or self.failure is not None:
            return
        if not str(value).startswith("[VERBAL] WARNING"):
            return
        gap = self.scenario.timing.warning_throttle
        if self.last is not None and tag.time - self.last < gap:
            self.failure = (
                f"two warnings {(tag.time - self.last) / MS:g} ms apart (at "
                f"{format_time(self.last)} and {format_time(tag.time)}), less "
                f"than the {gap / MS:g} ms throttle: {value}"
            )
        self.last = tag.time

    def verdict(self, run: FuzzRun) -> str | None:
        return self.failure


class Tokens(_CoachChecker):
    """Every control token LLMInference writes is NONE, WARNING or ACTUATE."""

    def started(self, env: Environment) -> None:
        super().started(env)
        self.failure: str | None = None

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        if (
            port is self.llm.control
            and self.failure is None
            and value not in ("NONE", "WARNING", "ACTUATE")
        ):
            self.failure = f"LLMInference emitted control token {value!r} at tag {_tag(tag)}"

    def verdict(self, run: FuzzRun) -> str | None:
        return self.failure


def _floor_ns(program: Any) -> int:
    from ..llm.latency import LATENCY_MODELS, canonical_model_name

    try:
        name = canonical_model_name(str(program.model))
    except Exception:
        name = canonical_model_name(program.scenario.default_model)
    return round(LATENCY_MODELS[name].min_ms * MS)


def _tag(tag: Tag) -> str:
    return f"({format_time(tag.time)}, {tag.microstep})"


# -------------------------------------------------------------------- registry

PROPERTIES: dict[str, Property] = {}


def register(prop: Property) -> Property:
    """Add (or replace) a property by name."""
    PROPERTIES[prop.name] = prop
    return prop


for _p in (
    Property(
        "determinism",
        "the run, written to MCAP and replayed, is bit-identical",
        McapDeterminism,
        coach=False,
    ),
    Property(
        "determinism-memory",
        "the run, replayed in memory from its journal, is bit-identical",
        MemoryDeterminism,
        coach=False,
    ),
    Property(
        "robustness",
        "no reply or timing makes the program raise or exit with a failing status",
        Robustness,
        coach=False,
        records=False,
    ),
    Property(
        "liveness",
        "when the LLM misses its deadline the fallback reaches the planner",
        Liveness,
        records=False,
    ),
    Property(
        "safety",
        "stopped before the sign, or actuated within 300 ms of s <= 25 m and v > 2.5 m/s",
        StopSafety,
        kinds=("stop",),
        records=False,
    ),
    Property(
        "timeliness", "the deadline is not below the latency floor", Timeliness, records=False
    ),
    Property("throttle", "at most one spoken warning per throttle period", Throttle, records=False),
    Property("tokens", "control tokens are always NONE, WARNING or ACTUATE", Tokens, records=False),
):
    register(_p)

#: Properties each built-in scenario declares (in the absence of a ``[properties]`` table).
SCENARIO_PROPERTIES: dict[str, tuple[str, ...]] = {
    "stop_sign": (
        "robustness",
        "determinism-memory",
        "liveness",
        "safety",
        "timeliness",
        "throttle",
        "tokens",
    ),
    "speed_change": (
        "robustness",
        "determinism-memory",
        "liveness",
        "timeliness",
        "throttle",
        "tokens",
    ),
    "lane_change": (
        "robustness",
        "determinism-memory",
        "liveness",
        "timeliness",
        "throttle",
        "tokens",
    ),
}


def declare(scenario: str, *names: str) -> None:
    """Declare the properties of ``scenario`` (a scenario's ``name``)."""
    for n in names:
        get(n)
    SCENARIO_PROPERTIES[scenario] = tuple(names)


class UnknownProperty(KeyError):
    """Raised by :func:`get` (the CLI turns it into a one-line error)."""


def get(name: str) -> Property:
    """The property ``name``."""
    try:
        return PROPERTIES[name]
    except KeyError:
        raise UnknownProperty(
            f"unknown property {name!r} (known: {', '.join(sorted(PROPERTIES))})"
        ) from None


def applicable(prop: Property, kind: str, coach: bool) -> bool:
    """Whether ``prop`` applies to a program (coach or not) of scenario ``kind``."""
    if prop.coach and not coach:
        return False
    return not prop.kinds or kind in prop.kinds


def for_scenario(name: str, kind: str, coach: bool = True) -> list[Property]:
    """The declared properties of a scenario that apply to its program."""
    names = SCENARIO_PROPERTIES.get(name, ("robustness", "determinism-memory"))
    return [p for p in map(get, names) if applicable(p, kind, coach)]
