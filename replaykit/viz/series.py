"""The series the coach figure plots, read from a trace (no matplotlib needed).

Everything comes from the trace alone: the car's velocity and the distance left from the
port records, the spoken instructions and the actuation commands from the planner's
ports, and the deadline misses with their causes and the per-call latency, lag and slack
from :func:`replaykit.replay.explain.explain` (a deterministic replay of the trace).

Conventions:

- *travelled* distance integrates ``v·dt`` over the Car's samples, with the same float
  operations as the run summary (:class:`~replaykit.coach.outcome.CoachOutcome`), so a car
  that runs the sign shows how far past it went; the Environment's ``displacement`` port
  (the distance left) stops at 0 at the sign and is kept as ``remaining``;
- times are *logical* times (the tags), not wall-clock times;
- an instruction is every value the planner's ``planned_instr`` port spoke (the same as
  ``/foxglove/log`` and the run summary's "instructions spoken", announcements of a sent
  command included);
- an actuation command is placed at the tag it **reaches the car** (sent + the scenario's
  actuation delay), where the velocity responds; the tag it was sent is kept too;
- a miss sits at the velocity the car had at the miss's tag.
"""

from __future__ import annotations

import bisect
from dataclasses import asdict, dataclass, field
from typing import Any

from ..coach.envelope import bounds, desired
from ..coach.program import PROGRAM_ID
from ..coach.scenario import Scenario, scenario_from_config
from ..errors import ReplayKitError
from ..replay.explain import Explanation, explain
from ..replay.session import on_trace_data
from ..trace.reader import Trace

VELOCITY = "main.car.velocity"
REMAINING = "main.environment.displacement"
STEER = "main.car.steer_pos"
HEAD = "main.car.head_pos"
INSTRUCTION = "main.coach.planner.planned_instr"
ACTUATION = "main.coach.planner.act"
LLM_REACTION = "main.coach.llm.infer"

NS = 1_000_000_000
MS = 1_000_000


class NotACoachTrace(ReplayKitError):
    """The trace's program is not the driving coach, so there is no figure to draw."""

    exit_code = 2

    def __init__(self, path: str, program: str) -> None:
        super().__init__(
            f"{path}: program {program!r} is not the driving coach "
            f"({PROGRAM_ID}); replay plot draws coach traces only"
        )


@dataclass(frozen=True)
class Sample:
    """The car after one Car reaction: logical time (s), travelled and remaining (m), v (m/s).

    ``travelled`` is integrated (it goes on past the sign); ``remaining`` is the
    Environment's distance left, which stops at 0.
    """

    t: float
    travelled: float
    remaining: float
    v: float


@dataclass(frozen=True)
class Marker:
    """One marker on the velocity panels, with what it stands for."""

    t: float
    travelled: float
    v: float
    label: str
    tag: tuple[int, int]


@dataclass(frozen=True)
class MissMarker(Marker):
    """A deadline miss: where it was caught, why, and the call its cascade started from."""

    where: str = "start"
    lag_ms: float = 0.0
    origin: tuple[int, int] | None = None


@dataclass(frozen=True)
class Actuation(Marker):
    """An actuation command, placed where it reaches the car; ``sent_t`` when it was sent."""

    sent_t: float = 0.0


@dataclass(frozen=True)
class CallPoint:
    """One LLM call: latency, lag at the mid-reaction check and slack, all ms."""

    t: float
    latency_ms: float
    start_lag_ms: float | None
    check_lag_ms: float | None
    slack_ms: float | None
    missed: bool


@dataclass(frozen=True)
class Cascade:
    """A chain of late starts and the call whose overrun began it."""

    origin_t: float
    origin_latency_ms: float
    #: How many executions started late because of it.
    length: int


@dataclass
class CoachSeries:
    """Everything the coach figure shows, in plotting units (s, m, m/s, ms)."""

    path: str
    scenario: Scenario
    driver: str
    model: str
    deadline_ms: float
    samples: list[Sample]
    instructions: list[Marker]
    actuations: list[Actuation]
    misses: list[MissMarker]
    calls: list[CallPoint]
    cascades: list[Cascade]
    steer_changes: list[Marker]
    #: The steering position where it was first reported and at every change.
    steer_positions: list[Marker] = field(default_factory=list)
    #: The driver's head position likewise (a lane change's "check right" step).
    head_positions: list[Marker] = field(default_factory=list)
    #: Distance from the sign when the run ended without the Environment's clamp at 0:
    #: negative past it (as the run summary's ``stop_offset``).
    offset: float = 0.0
    latency_ms: dict[str, float] = field(default_factory=dict)
    min_slack_ms: float | None = None

    @property
    def distance(self) -> float:
        """The initial distance to the sign or manoeuvre point, m."""
        return self.scenario.plant.distance

    def band(self, remaining: float) -> tuple[float, float]:
        """The safety envelope's (lower, upper) velocity with ``remaining`` metres left."""
        return bounds(self.scenario.envelope, remaining)

    def desired(self, remaining: float) -> float:
        """The envelope's desired velocity with ``remaining`` metres left."""
        return desired(self.scenario.envelope, remaining)

    def summary(self) -> dict[str, Any]:
        """The plotted series as plain data (``replay plot --json``)."""
        return {
            "trace": self.path,
            "scenario": self.scenario.name,
            "driver": self.driver,
            "model": self.model,
            "deadline_ms": self.deadline_ms,
            "envelope": self.scenario.envelope.model_dump(mode="json"),
            "samples": len(self.samples),
            "final": asdict(self.samples[-1]) if self.samples else None,
            "offset": self.offset,
            "velocity": [[s.t, s.travelled, s.v] for s in self.samples],
            "instructions": [_marker(m) for m in self.instructions],
            "actuations": [
                {**_marker(a), "sent_t": a.sent_t, "placed_at": "arrival"} for a in self.actuations
            ],
            "misses": {
                "total": len(self.misses),
                "start": sum(m.where == "start" for m in self.misses),
                "mid_reaction": sum(m.where == "check" for m in self.misses),
                "items": [
                    {
                        **_marker(m),
                        "where": m.where,
                        "lag_ms": m.lag_ms,
                        "origin": list(m.origin) if m.origin else None,
                    }
                    for m in self.misses
                ],
            },
            "cascades": [asdict(c) for c in self.cascades],
            "calls": [asdict(c) for c in self.calls],
            "latency_ms": self.latency_ms,
            "min_slack_ms": self.min_slack_ms,
            "steer_changes": [_marker(m) for m in self.steer_changes],
            "steer_positions": [_marker(m) for m in self.steer_positions],
            "head_positions": [_marker(m) for m in self.head_positions],
        }


def _marker(m: Marker) -> dict[str, Any]:
    return {"t": m.t, "travelled": m.travelled, "v": m.v, "label": m.label, "tag": list(m.tag)}


def coach_series(trace: Trace, explanation: Explanation | None = None) -> CoachSeries:
    """Read the figure's series from a coach trace (``explanation`` defaults to explain's)."""
    m = trace.manifest
    if m.program.id != PROGRAM_ID:
        raise NotACoachTrace(trace.path, m.program.id)
    scenario = on_trace_data(
        lambda: scenario_from_config(m.config.get("scenario")), trace.path, "manifest config"
    )
    exp = explanation if explanation is not None else explain(trace)
    distance = scenario.plant.distance

    # Car state per tag: the Car and the Environment both react at the same tag.
    v_at: dict[tuple[int, int], float] = {}
    rem_at: dict[tuple[int, int], float] = {}
    steer: list[tuple[tuple[int, int], str]] = []
    head: list[tuple[tuple[int, int], str]] = []
    spoken: list[tuple[tuple[int, int], str]] = []
    acts: list[tuple[tuple[int, int], str]] = []
    for p in trace.ports:
        r = p.record
        key = (r.time, r.microstep)
        if r.port == VELOCITY:
            v_at[key] = float(r.value)
        elif r.port == REMAINING:
            rem_at[key] = float(r.value)
        elif r.port == STEER:
            steer.append((key, str(r.value)))
        elif r.port == HEAD:
            head.append((key, str(r.value)))
        elif r.port == INSTRUCTION:
            spoken.append((key, str(r.value)))
        elif r.port == ACTUATION:
            acts.append((key, str(r.value)))

    samples = [Sample(0.0, 0.0, distance, scenario.plant.initial_velocity)]
    remaining = distance
    offset = distance  # distance to the sign, negative past it
    for key in sorted(v_at):
        remaining = rem_at.get(key, remaining)
        # The same float operations as the run summary, so the two agree.
        offset -= v_at[key] * scenario.plant.dt
        samples.append(Sample(key[0] / NS, distance - offset, remaining, v_at[key]))
    times = [s.t for s in samples]

    def at(t: float) -> Sample:
        """The car's latest state at time ``t`` (s)."""
        return samples[max(0, bisect.bisect_right(times, t) - 1)]

    def marker(key: tuple[int, int], label: str) -> Marker:
        s = at(key[0] / NS)
        return Marker(key[0] / NS, s.travelled, s.v, label, key)

    delay = scenario.timing.actuation_delay
    actuations = []
    for key, command in acts:
        arrive = (key[0] + delay, 0)
        s = at(arrive[0] / NS)
        actuations.append(
            Actuation(arrive[0] / NS, s.travelled, s.v, command, arrive, sent_t=key[0] / NS)
        )

    misses = []
    for miss in exp.misses:
        if miss.reaction != LLM_REACTION:
            continue
        s = at(miss.tag[0] / NS)
        misses.append(
            MissMarker(
                miss.tag[0] / NS,
                s.travelled,
                s.v,
                miss.cause,
                miss.tag,
                where=miss.where,
                lag_ms=miss.lag_ns / MS,
                origin=miss.origin.tag if miss.origin else None,
            )
        )

    missed_tags = {m.tag for m in misses}
    calls = [
        CallPoint(
            t=c.tag[0] / NS,
            latency_ms=c.latency_ns / MS,
            start_lag_ms=None if c.start_lag_ns is None else c.start_lag_ns / MS,
            check_lag_ms=None if c.check_lag_ns is None else c.check_lag_ns / MS,
            slack_ms=None if c.slack_ns is None else c.slack_ns / MS,
            missed=c.tag in missed_tags,
        )
        for c in exp.calls
        if c.reaction == LLM_REACTION
    ]
    by_tag = {c.tag: c for c in exp.calls}
    cascades = sorted(
        (
            Cascade(
                origin[0] / NS,
                by_tag[origin].latency_ns / MS if origin in by_tag else 0.0,
                len(tags),
            )
            for origin, tags in exp.cascades.items()
        ),
        key=lambda c: (-c.length, c.origin_t),
    )

    def positions(values: list[tuple[tuple[int, int], str]]) -> tuple[list[Marker], list[Marker]]:
        """(the position first reported and at every change, the changes)."""
        at: list[Marker] = []
        changes: list[Marker] = []
        last = None
        for key, value in values:
            if value != last:
                at.append(marker(key, value))
                if last is not None:
                    changes.append(marker(key, f"{last}→{value}"))
            last = value
        return at, changes

    steer_positions, steer_changes = positions(steer)
    head_positions, _ = positions(head)

    summary = exp.summary()
    lat = summary["latency_ns"] or {}
    deadline_ns = exp.deadlines.get(LLM_REACTION) or int(m.backend.get("deadline_ns") or 0)
    return CoachSeries(
        path=trace.path,
        scenario=scenario,
        driver=str(m.config.get("driver", "")),
        model=str(m.config.get("model", "")),
        deadline_ms=deadline_ns / MS,
        samples=samples,
        instructions=[marker(k, text) for k, text in spoken],
        actuations=actuations,
        misses=misses,
        calls=calls,
        cascades=cascades,
        steer_changes=steer_changes,
        steer_positions=steer_positions,
        head_positions=head_positions,
        offset=offset,
        latency_ms={k: v / MS for k, v in lat.items()},
        min_slack_ms=None if summary["min_slack_ns"] is None else summary["min_slack_ns"] / MS,
    )
