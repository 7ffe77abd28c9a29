"""Deadline calibration (paper section IV-B): measure an LLM's latency on the coach's prompts.

The authors chose each model's deadline as the worst case of 300 measured calls. This
module does the same, as a recorded reactor program so the measurement is a trace like any
run (``replay verify`` re-executes it, ``replay info`` shows it):

- a timer steps through a deterministic grid of states of the scenario (:func:`states`):
  the distance left sweeps from the initial distance down to 0 while the velocity cycles
  through levels spanning the plausible range (and, for a lane change, the head and steer
  positions cycle too);
- one reaction builds the scenario's structured prompt for the state and makes the call
  through ``self.call("llm", request_json, perform)``: live it is performed and journalled,
  in replay it is served back;
- :func:`latency_stats` turns the journalled call durations into min / median / p99 / max,
  mean, sd, deciles and the suggested deadline: the worst case, rounded up to the
  millisecond as the paper's 186 / 250 / 613 ms are.

The program is declared as :data:`PROGRAM_ID` in the ``replaykit.programs`` entry points.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

from .. import stats
from ..errors import ReplayKitError, ValidationError
from ..journal.entries import CallEntry
from ..llm import warm
from ..llm.protocol import Backend, Reply
from ..programs import Built, ProgramSpec
from ..reactor import Reactor
from ..trace.reader import Trace
from .parsing import parse_reply
from .plant import HEAD, STEER
from .prompt import build_request
from .scenario import Scenario, scenario_from_config

#: The allow-listed id of the calibration program, recorded in its traces' manifests. It
#: names the module the program lived in first; traces name it, so it stays.
PROGRAM_ID = "replaykit.calibrate"
#: Name of the external call, as the coach's.
LLM_CALL = "llm"
#: Logical time between two calls. The clock is simulated, so nothing waits for it; it only
#: has to exceed any plausible latency so that no call starts late.
PERIOD_NS = 10_000_000_000
#: Levels the velocity cycles through.
V_LEVELS = 11
#: Largest sweep the command accepts (a trace of it is still small).
MAX_RUNS = 100_000


class CalibrationError(ReplayKitError):
    """A calibration cannot run or has nothing to measure."""

    exit_code = 2


State = tuple[float, float, str, str]


def velocity_range(scenario: Scenario) -> tuple[float, float]:
    """The plausible velocities of ``scenario``, m/s: 4 below the lowest safe velocity
    (at least 0) to 2 above the highest of the safe band and the initial velocity."""
    from .envelope import bounds

    d = scenario.plant.distance
    band = [bounds(scenario.envelope, d * k / 100) for k in range(101)]
    lo = max(0.0, min(b[0] for b in band) - 4.0)
    hi = max(scenario.plant.initial_velocity, *(b[1] for b in band)) + 2.0
    return lo, hi


def states(scenario: Scenario, runs: int) -> list[State]:
    """The deterministic grid of ``runs`` states: (rd, v, head, steer).

    ``rd`` falls evenly from the initial distance to 0; ``v`` cycles through
    :data:`V_LEVELS` evenly spaced levels of :func:`velocity_range`; for a lane change the
    head and steer positions cycle more slowly. Values are rounded to two decimals, as the
    prompt shows them.
    """
    if runs < 1:
        raise ValidationError(f"runs must be at least 1, got {runs}")
    d = scenario.plant.distance
    lo, hi = velocity_range(scenario)
    heads = list(HEAD.values())
    steers = list(STEER.values())
    out: list[State] = []
    for i in range(runs):
        rd = d if runs == 1 else d * (runs - 1 - i) / (runs - 1)
        v = lo + (hi - lo) * (i % V_LEVELS) / (V_LEVELS - 1)
        head = heads[(i // V_LEVELS) % len(heads)] if scenario.lane else "Center"
        steer = steers[(i // (V_LEVELS * len(heads))) % len(steers)] if scenario.lane else "Center"
        out.append((round(rd, 2), round(v, 2), head, steer))
    return out


class Sweep(Reactor):
    """One LLM call per timer tick, over :func:`states`; stops after the last.

    Outputs per call: ``index`` (the state), ``latency`` (ns, the reply's), ``token`` (the
    parsed control token) and, for a failed call, ``error``.
    """

    def __init__(
        self,
        name: str,
        parent: Reactor,
        scenario: Scenario,
        model_tag: str,
        grid: list[State],
        backend: Backend | None,
        period: int,
    ) -> None:
        super().__init__(name, parent)
        self.scenario = scenario
        self.model_tag = model_tag
        self.grid = grid
        self.backend = backend
        #: Index of the next state.
        self.n = 0
        self.tick = self.timer("tick", 0, period)
        self.index = self.output("index")
        self.latency = self.output("latency")
        self.token = self.output("token")
        self.error = self.output("error")
        self.reaction(
            self.step,
            triggers=[self.tick],
            effects=[self.index, self.latency, self.token, self.error],
        )

    def step(self) -> None:
        """Ask about the next state; stop after the last."""
        i = self.n
        rd, v, head, steer = self.grid[i]
        request = build_request(self.scenario, self.model_tag, rd, v, head, steer)
        backend = self.backend

        def perform() -> tuple[Any, int]:
            if backend is None:
                raise ValidationError("the calibration was built without a backend (replay only)")
            reply = backend.complete(request)
            return reply.to_json(), reply.latency_ns

        answer, duration = self.timed_call(LLM_CALL, request.to_json(), perform)
        reply = Reply.from_json(answer)
        self.index.set(i)
        self.latency.set(duration)
        if reply.error is not None:
            self.error.set(reply.error)
        else:
            self.token.set(parse_reply(reply.text, self.scenario.parsing)[0])
        self.n += 1
        if self.n >= len(self.grid):
            self.request_stop()


class Calibration(Reactor):
    """The top-level reactor ``main`` of a calibration run."""

    def __init__(
        self,
        scenario: Scenario,
        model_tag: str,
        runs: int,
        backend: Backend | None,
        period: int = PERIOD_NS,
    ) -> None:
        super().__init__("main")
        self.sweep = Sweep(
            "sweep", self, scenario, model_tag, states(scenario, runs), backend, period
        )


def config(scenario: Scenario, model: str, model_tag: str, runs: int) -> dict[str, Any]:
    """The manifest config of a calibration: plain JSON data that :func:`build` accepts."""
    return {
        "scenario": scenario.model_dump(mode="json"),
        "model": model,
        "model_tag": model_tag,
        "runs": runs,
        "period_ns": PERIOD_NS,
    }


def build(cfg: Mapping[str, Any], backend: Any) -> Built:
    """Build from :func:`config` output; ``backend`` is the LLM backend (None in replay)."""
    scenario = scenario_from_config(cfg.get("scenario"))
    runs = int(cfg.get("runs", 0))
    if not 1 <= runs <= MAX_RUNS:
        raise ValidationError(f"runs must be in 1..{MAX_RUNS}, got {runs}")
    period = int(cfg.get("period_ns", PERIOD_NS))
    if period <= 0:
        raise ValidationError(f"period_ns must be positive, got {period}")
    main = Calibration(scenario, str(cfg.get("model_tag", "")), runs, backend, period)
    return Built(main, timeout=None)


#: Declared in the ``replaykit.programs`` entry-point group (pyproject.toml).
SPEC = ProgramSpec(
    PROGRAM_ID,
    build,
    (
        "replaykit.coach.calibrate",
        "replaykit.coach.prompt",
        "replaykit.coach.parsing",
        "replaykit.coach.scenario",
        "replaykit.coach.envelope",
        "replaykit.llm.protocol",
    ),
)


# ------------------------------------------------------------------------- statistics


@dataclass(frozen=True)
class LatencyStats:
    """Latency figures of the successful calls, ns (floats where they interpolate).

    ``median``, ``p99`` and ``deciles`` follow :mod:`replaykit.stats`, the one percentile
    definition of every report (linear interpolation between order statistics).
    ``suggested_deadline_ns`` is the worst case rounded up to
    the millisecond.
    """

    calls: int
    errors: int
    min: int
    median: float
    p99: float
    max: int
    mean: float
    sd: float
    deciles: tuple[float, ...]
    suggested_deadline_ns: int

    def to_json(self) -> dict[str, Any]:
        """Plain data, ns, with the headline figures in ms too."""
        data = asdict(self)
        data["deciles"] = list(self.deciles)
        data["ms"] = {
            k: getattr(self, k) / 1e6 for k in ("min", "median", "p99", "max", "mean", "sd")
        }
        data["ms"]["suggested_deadline"] = self.suggested_deadline_ns / 1e6
        return data


def latency_stats(latencies_ns: list[int], errors: int = 0) -> LatencyStats:
    """Summarise ``latencies_ns`` (successful calls only); ``errors`` failed calls."""
    if not latencies_ns:
        raise CalibrationError(f"no successful calls to measure ({errors} failed)")
    xs = sorted(latencies_ns)
    worst = xs[-1]
    return LatencyStats(
        calls=len(xs),
        errors=errors,
        min=xs[0],
        median=stats.median(xs),
        p99=stats.quantile(xs, 99, 100),
        max=worst,
        mean=statistics.fmean(xs),
        sd=statistics.stdev(xs) if len(xs) > 1 else 0.0,
        deciles=tuple(stats.quantile(xs, i, 10) for i in range(11)),
        suggested_deadline_ns=math.ceil(worst / 1_000_000) * 1_000_000,
    )


def trace_stats(trace: Trace) -> LatencyStats:
    """:func:`latency_stats` of a calibration trace's journalled calls."""
    if trace.manifest.program.id != PROGRAM_ID:
        raise CalibrationError(
            f"{trace.path}: program {trace.manifest.program.id!r} is not "
            f"a calibration ({PROGRAM_ID})"
        )
    ok: list[int] = []
    errors = 0
    for e in trace.entries:
        if isinstance(e, CallEntry) and e.name == LLM_CALL:
            failed = isinstance(e.reply, dict) and e.reply.get("error") is not None
            if failed:
                errors += 1
            else:
                ok.append(e.duration_ns)
    return latency_stats(ok, errors)


# ------------------------------------------------------------------------------ running


@dataclass
class CalibrationResult:
    """What :func:`calibrate` measured and where it recorded it."""

    path: str
    scenario: str
    model: str
    model_tag: str
    backend: dict[str, Any]
    stats: LatencyStats
    final_digest: str

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "trace": self.path,
            "scenario": self.scenario,
            "model": self.model,
            "model_tag": self.model_tag,
            "backend": self.backend,
            "latency_ns": self.stats.to_json(),
            "final_digest": self.final_digest,
        }


def calibrate(
    scenario: Scenario,
    backend: Backend,
    path: str,
    *,
    runs: int = 300,
    model: str | None = None,
    model_tag: str | None = None,
    warmup: int = 0,
    progress: Callable[[int], None] | None = None,
) -> CalibrationResult:
    """Measure ``backend`` over :func:`states` and record the run to ``path``.

    ``model`` is a key of the scenario's deadline table (default: its ``default_model``)
    and ``model_tag`` the model name each request carries (default: that key's tag).
    The backend is warmed first (:func:`replaykit.llm.warm`: the model loaded, the
    server's version and model digest learnt for the manifest); then ``warmup`` calls are
    made and not recorded (a cold first call is loading, not inference latency); a failing
    warm-up call raises :class:`CalibrationError`.
    ``progress(n)`` is told after each recorded call.
    """
    from ..reactor import Observer, Tag
    from ..trace.reader import read_trace
    from ..trace.recording import record

    if not 1 <= runs <= MAX_RUNS:
        raise CalibrationError(f"--runs must be in 1..{MAX_RUNS}, got {runs}")
    key = model if model is not None else scenario.default_model
    tag = model_tag or (scenario.model(key).tag if key in scenario.models else key)
    grid = states(scenario, runs)
    warm(backend, tag)
    for _ in range(warmup):
        rd, v, head, steer = grid[0]
        reply = backend.complete(build_request(scenario, tag, rd, v, head, steer))
        if reply.error is not None:
            raise CalibrationError(
                f"the {backend.kind} backend failed its warm-up call: {reply.error}"
            )

    class _Progress(Observer):
        def __init__(self) -> None:
            self.done = 0

        def tag_ended(self, t: Tag) -> None:
            self.done += 1
            if progress is not None:
                progress(min(self.done, runs))

    identity = {**backend.describe(), "purpose": "calibration", "warmup_calls": warmup}
    result = record(
        PROGRAM_ID,
        config(scenario, key, tag, runs),
        path,
        live=backend,
        simulated=True,
        backend=identity,
        observer=_Progress(),
    )
    stats = trace_stats(read_trace(path))
    return CalibrationResult(
        path, scenario.name, key, tag, identity, stats, result.summary.final_digest
    )


__all__ = [
    "LLM_CALL",
    "PROGRAM_ID",
    "CalibrationError",
    "CalibrationResult",
    "LatencyStats",
    "calibrate",
    "latency_stats",
    "states",
    "trace_stats",
    "velocity_range",
]
