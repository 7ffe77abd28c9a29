"""What a coach run did: an observer that collects it, and a summary that judges it.

:class:`CoachOutcome` is an :class:`~replaykit.reactor.Observer`; attach it to the
environment (alone or inside :class:`~replaykit.reactor.Observers` next to a recorder) and
after the run read its lists or call :meth:`CoachOutcome.summary`. It only listens, so it
cannot change what it observes, and it works the same live, in replay and under fuzzing.
The CLI's summary table and the fuzz properties are built on it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from .. import stats
from ..reactor.observer import Observer
from ..reactor.tag import Tag
from .envelope import inside

if TYPE_CHECKING:
    from ..reactor.mode import Mode
    from ..reactor.port import Port
    from ..reactor.reaction import Reaction
    from ..reactor.reactor import Reactor
    from ..reactor.scheduler import Environment
    from .program import CoachProgram


@dataclass(frozen=True, slots=True)
class CarSample:
    """The car's state after one Car reaction."""

    tag: Tag
    v: float
    remaining: float
    steer: str | None = None
    head: str | None = None


@dataclass(frozen=True, slots=True)
class Instruction:
    """Something the coach said to the driver."""

    tag: Tag
    text: str


@dataclass(frozen=True, slots=True)
class Actuation:
    """An actuation command: when it was sent and when it reaches the car."""

    sent: Tag
    arrives: Tag
    command: str


@dataclass(frozen=True, slots=True)
class DeadlineMiss:
    """A deadline violation of LLMInference: at reaction ``start`` or at the mid-body
    ``check``, with the lag (physical minus logical time, ns) that violated it."""

    tag: Tag
    lag_ns: int
    where: str


@dataclass(frozen=True, slots=True)
class ModeChange:
    """A planner mode transition, effective after ``tag``."""

    tag: Tag
    old: str
    new: str


@dataclass(frozen=True, slots=True)
class CoachSummary:
    """One run judged. Distances in m, velocities in m/s, times in s, latencies in ms.

    ``stop_offset`` is the distance from the sign when the run ended, computed from the
    velocities without the Environment's clamp: positive short of the sign, negative past
    it. ``time_outside`` is the time the car spent outside the scenario's safety envelope
    (each Car reaction stands for one time step).
    """

    scenario: str
    driver: str
    model: str
    deadline_ms: float
    end_time: float
    steps: int
    final_velocity: float
    final_remaining: float
    stop_offset: float
    passed: bool
    stopped: bool
    time_outside: float
    instructions: int
    actuations: int
    deadline_misses: int
    misses_at_start: int
    misses_at_check: int
    mode_changes: int
    llm_calls: int
    #: Calls whose reply was an error (refused, timed out, ...); the first error's text.
    llm_errors: int
    llm_error: str | None
    #: Latency of the calls that answered (errors excluded), by :mod:`replaykit.stats`.
    latency_min_ms: float | None
    latency_median_ms: float | None
    latency_max_ms: float | None

    def as_dict(self) -> dict[str, Any]:
        """Plain data, e.g. for JSON output."""
        return asdict(self)


@dataclass
class _TagState:
    v: float | None = None
    remaining: float | None = None
    steer: str | None = None
    head: str | None = None


class CoachOutcome(Observer):
    """Collects car states, instructions, actuations, deadline misses, planner modes and
    LLM latencies from a run of a :class:`~replaykit.coach.program.CoachProgram`."""

    def __init__(self, program: CoachProgram | None = None) -> None:
        self.samples: list[CarSample] = []
        self.instructions: list[Instruction] = []
        self.actuations: list[Actuation] = []
        self.misses: list[DeadlineMiss] = []
        self.modes: list[ModeChange] = []
        #: (tag, latency ns) of every LLM call.
        self.latencies: list[tuple[Tag, int]] = []
        if program is not None:
            self._bind(program)

    def _bind(self, program: CoachProgram) -> None:
        self.program = program
        car, coach = program.car, program.coach
        self._velocity = car.velocity
        self._steer = car.steer_pos
        self._head = car.head_pos
        self._remaining = program.environment.displacement
        self._instr = coach.planner.planned_instr
        self._act = coach.planner.act
        self._latency = coach.llm.latency
        self._llm = coach.llm
        self._planner = coach.planner
        self._delay = program.scenario.timing.actuation_delay
        self._now = _TagState()

    # ------------------------------------------------------------- observer

    def started(self, env: Environment) -> None:
        # Without a program at construction (e.g. when the run is built elsewhere, as
        # replaykit.trace.recording.record does), bind to the one being run.
        if not hasattr(self, "program"):
            from .program import CoachProgram

            if not isinstance(env.main, CoachProgram):
                raise TypeError(f"CoachOutcome observes a coach program, not {env.main!r}")
            self._bind(env.main)
        self._now = _TagState()

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        if port is self._velocity:
            self._now.v = float(value)
        elif port is self._remaining:
            self._now.remaining = float(value)
        elif port is self._steer:
            self._now.steer = value
        elif port is self._head:
            self._now.head = value
        elif port is self._instr:
            self.instructions.append(Instruction(tag, str(value)))
        elif port is self._act:
            self.actuations.append(Actuation(tag, tag.delay(self._delay), str(value)))
        elif port is self._latency:
            self.latencies.append((tag, int(value)))

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        if reaction.reactor is self._llm:
            self.misses.append(DeadlineMiss(tag, lag, where))

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        if reactor is self._planner:
            self.modes.append(ModeChange(tag, old.name if old else "", new.name))

    def tag_ended(self, tag: Tag) -> None:
        now = self._now
        if now.v is not None:
            remaining = now.remaining if now.remaining is not None else self._last_remaining()
            self.samples.append(CarSample(tag, now.v, remaining, now.steer, now.head))
        self._now = _TagState()

    def _last_remaining(self) -> float:
        if self.samples:
            return self.samples[-1].remaining
        return self.program.scenario.plant.distance

    # -------------------------------------------------------------- summary

    def summary(self) -> CoachSummary:
        """Judge the run (see :class:`CoachSummary`)."""
        program = self.program
        scenario = program.scenario
        dt = scenario.plant.dt
        offset = scenario.plant.distance
        outside = 0
        for s in self.samples:
            # Same float operations as the Environment, so they agree up to the sign.
            offset -= s.v * dt
            if not inside(scenario.envelope, s.remaining, s.v):
                outside += 1
        last = self.samples[-1] if self.samples else None
        failed = program.coach.llm.failed
        failed_tags = {t for t, _ in failed}
        answered = sorted(ns for t, ns in self.latencies if t not in failed_tags)
        return CoachSummary(
            scenario=scenario.name,
            driver=program.driver_name,
            model=program.model,
            deadline_ms=program.deadline / 1e6,
            end_time=last.tag.time / 1e9 if last else 0.0,
            steps=len(self.samples),
            final_velocity=last.v if last else scenario.plant.initial_velocity,
            final_remaining=last.remaining if last else scenario.plant.distance,
            stop_offset=offset,
            passed=bool(last and last.remaining <= 0.0),
            stopped=bool(last and last.v == 0.0),
            time_outside=outside * dt,
            instructions=len(self.instructions),
            actuations=len(self.actuations),
            deadline_misses=len(self.misses),
            misses_at_start=sum(1 for m in self.misses if m.where == "start"),
            misses_at_check=sum(1 for m in self.misses if m.where == "check"),
            mode_changes=len(self.modes),
            llm_calls=len(self.latencies),
            llm_errors=len(failed),
            llm_error=failed[0][1] if failed else None,
            latency_min_ms=answered[0] / 1e6 if answered else None,
            latency_median_ms=stats.median(answered) / 1e6 if answered else None,
            latency_max_ms=answered[-1] / 1e6 if answered else None,
        )
