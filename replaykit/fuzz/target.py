"""What a campaign fuzzes, and one fuzzed run of it.

A :class:`FuzzTarget` names an allow-listed program and its plain-data config (the same
pair a trace manifest carries), plus the modules that register it (a test variant lives in
a test module; a worker process imports them by the names given *in code*, never from a
trace) or the source files the user named (an LF program: registered by digest in every
worker), and the latency model its cases draw from. A target made from a trace
(:func:`trace_target`) also carries the recorded answers of the program's other calls
(:mod:`.world`) and how much clock overhead its cases may add. It is plain data, so it
crosses process and Ray boundaries unchanged; every worker rebuilds the same
:class:`Prepared` from it.

:func:`run_case` executes one :class:`~.case.FuzzCase` the way the issue prescribes for fuzz
mode: the program built without a backend, a simulated clock, a journal boundary whose
:class:`~replaykit.journal.boundary.ModelSource` answers every call from the case, a
:class:`~replaykit.trace.recorder.MemoryRecorder` as the journal sink, and the property
checkers as further observers. Nothing is written to disk; :func:`save_run` writes a
trace (for failures only).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

from .. import programs
from ..journal.boundary import JournalBoundary, ModelSource
from ..llm.latency import LATENCY_MODELS, LatencyModel, canonical_model_name
from ..llm.protocol import ChatRequest
from ..reactor import Environment, Observer, Observers, SimulatedClock, Tag
from ..trace.recorder import MemoryRecorder
from .case import CaseModel, FuzzCase, Policy, Rule
from .jitter import JitterBoundary
from .world import World, recorded_answers

#: Clock overhead a case may add before each reading, by default, when the recorded run's
#: readings come from a real clock (the authors' runtime spends 0.1-1.9 ms between calls).
REAL_CLOCK_OVERHEAD_NS = 2_000_000


@dataclass(frozen=True)
class FuzzTarget:
    """An allow-listed program and config to fuzz (plain data)."""

    program_id: str
    config_json: str
    #: Modules whose import registers ``program_id`` (for programs outside the built-ins).
    modules: tuple[str, ...] = ()
    #: Latency model the cases draw from (a name of ``replaykit.llm.latency``).
    latency: str = "llama3-8b"
    #: Source files whose loading allows ``program_id`` (an LF program the user named).
    sources: tuple[str, ...] = ()
    #: The recorded answers of the program's calls other than the fuzzed LLM call (JSON of
    #: :func:`~.world.recorded_answers`); empty for the coach, whose cases script them.
    world_json: str = "[]"
    #: Most clock overhead a case adds before a reading (0: readings are the simulated
    #: clock's; more: the runs' traces say their clock is ``real``), and before how many
    #: readings (those of the recorded run, twice: a fuzzed run may read more often).
    clock_overhead_ns: int = 0
    clock_readings: int = 0

    @property
    def config(self) -> dict[str, Any]:
        """The program config (a fresh copy)."""
        import json

        data: dict[str, Any] = json.loads(self.config_json)
        return data

    def to_json(self) -> dict[str, Any]:
        """Plain data for workers (all of it)."""
        import json

        return {
            **self.public_json(),
            "modules": list(self.modules),
            "sources": list(self.sources),
            "world": json.loads(self.world_json),
        }

    def public_json(self) -> dict[str, Any]:
        """Plain data for a trace manifest: no file names (a trace never names a path to
        open) and no recorded answers (the trace's own journal holds them)."""
        return {
            "program_id": self.program_id,
            "config": self.config,
            "latency": self.latency,
            "clock_overhead_ns": self.clock_overhead_ns,
            "clock_readings": self.clock_readings,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> FuzzTarget:
        """Inverse of :meth:`to_json`. Data read from a trace must drop ``modules`` and
        ``sources`` first: nothing a trace names is imported or opened."""
        from ..journal.canonical import encode

        return cls(
            str(data["program_id"]),
            encode(data["config"]).decode(),
            tuple(str(m) for m in data.get("modules", ())),
            str(data.get("latency", "llama3-8b")),
            tuple(str(f) for f in data.get("sources", ())),
            encode(data.get("world", [])).decode(),
            int(data.get("clock_overhead_ns", 0)),
            int(data.get("clock_readings", 0)),
        )


def trace_target(
    trace: Any, sources: Sequence[str] = (), clock_overhead_ns: int | None = None
) -> FuzzTarget:
    """A target that fuzzes the program of ``trace`` (a read, verified trace): its config,
    the latency model of the model its LLM calls ask for, and the recorded answers of its
    other calls. ``sources`` are the files that allow its program (an LF program's).

    ``clock_overhead_ns`` defaults to what the trace's clock model allows: none on the
    simulated clock (its readings are determined), :data:`REAL_CLOCK_OVERHEAD_NS` on a
    real one (readings need only be monotonic).
    """
    from ..journal.canonical import encode

    m = trace.manifest
    spec = programs.get(m.program.id)
    llm = spec.primary_call or "llm"
    asked = [
        e.request.get("model")
        for e in trace.entries
        if e.kind == "call" and e.name == llm and isinstance(e.request, dict)
    ]
    if clock_overhead_ns is None:
        clock_overhead_ns = REAL_CLOCK_OVERHEAD_NS if m.clock == "real" else 0
    return FuzzTarget(
        m.program.id,
        encode(m.config).decode(),
        (),
        _measured_or(str(asked[0]) if asked else None, "llama3-8b"),
        tuple(sources),
        encode(recorded_answers(trace.entries, llm)).decode(),
        clock_overhead_ns,
        2 * sum(e.kind == "clock" for e in trace.entries) if clock_overhead_ns else 0,
    )


def coach_target(
    scenario: Any = "stop_sign",
    driver: str = "beginner",
    model: str | None = None,
    deadline_ns: int | None = None,
    program_id: str | None = None,
    modules: Sequence[str] = (),
    latency: str | None = None,
) -> FuzzTarget:
    """A target for the driving coach (or a registered variant of it, ``program_id``).

    ``scenario`` is a :class:`~replaykit.coach.scenario.Scenario`, a built-in name or a
    path. Cases draw latencies from ``latency`` (default: the model if it is a measured one,
    else the scenario's default model).
    """
    from ..coach.program import PROGRAM_ID
    from ..coach.registration import config
    from ..coach.scenario import Scenario, load_scenario
    from ..journal.canonical import encode

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc.driver(driver)
    cfg = config(sc, driver, model if model in sc.models else None, deadline_ns)
    if model is not None and model not in sc.models:
        cfg["model"] = model
    if latency is None:
        latency = _measured_or(model, sc.default_model)
    return FuzzTarget(program_id or PROGRAM_ID, encode(cfg).decode(), tuple(modules), latency)


def _measured_or(model: str | None, default: str) -> str:
    for name in (model, default):
        if name is None:
            continue
        try:
            return canonical_model_name(name)
        except Exception:
            continue
    return "llama3-8b"


@dataclass
class Prepared:
    """What every run of a target shares, computed once per process."""

    target: FuzzTarget
    spec: programs.ProgramSpec
    scenario: Any  # a coach Scenario, or None for other programs
    rule: Rule | None
    script: list[tuple[int, ...]]
    deadline_ns: int
    timeout: int | None
    latency: LatencyModel
    lane: bool = False
    kind: str = ""
    #: The call the cases answer (the coach's ``llm``, an LF program's ``ollama.chat``).
    llm: str = "llm"
    #: The declared model's reply to a request of a program other than the coach.
    policy: Policy | None = None
    #: The recorded answers of the program's other calls.
    world: list[Any] = field(default_factory=list)


@lru_cache(maxsize=32)
def prepare(target: FuzzTarget) -> Prepared:
    """Import the target's modules (load its sources), look its program up and probe it."""
    import json

    for module in target.modules:
        importlib.import_module(module)
    if target.sources:
        from ..lf.cli import register_files

        register_files(target.sources)
    spec = programs.get(target.program_id)
    built = spec.build(target.config, None)
    main: Any = built.main
    scenario = getattr(main, "scenario", None)
    rule: Rule | None = None
    script: list[tuple[int, ...]] = []
    deadline = int(getattr(main, "deadline", 0) or 0)
    lane = False
    kind = ""
    llm = "llm"
    policy: Policy | None = None
    if scenario is not None:
        from ..coach.policy import policy_rule

        rule = policy_rule(scenario)
        script = [tuple(a) for a in scenario.driver(main.driver_name).actions]
        lane = bool(scenario.lane)
        kind = str(scenario.kind)
    else:
        llm = spec.primary_call or llm
        if spec.fill is not None:
            fill = spec.fill(target.config)

            def policy(request: Any, latency: int) -> dict[str, Any]:
                reply: dict[str, Any] = fill(llm, request, latency)[0]
                return reply

        # The deadline cases play around: the program's tightest (an LF program's LLM
        # reaction declares the only one), read from the assembled program.
        deadlines = [r.deadline for r in Environment(built.main).reactions if r.deadline]
        deadline = deadline or min(deadlines, default=0)
    model = LATENCY_MODELS.get(target.latency) or LATENCY_MODELS["llama3-8b"]
    return Prepared(
        target,
        spec,
        scenario,
        rule,
        script,
        deadline,
        built.timeout,
        model,
        lane,
        kind,
        llm,
        policy,
        json.loads(target.world_json),
    )


@dataclass
class FuzzRun:
    """One executed case: the recording, the environment, any exception the run raised."""

    target: FuzzTarget
    case: FuzzCase
    recorder: MemoryRecorder
    env: Environment
    error: BaseException | None
    model: CaseModel
    observers: list[Observer] = field(default_factory=list)


class DigestRecorder(MemoryRecorder):
    """A :class:`MemoryRecorder` that keeps the digest chain and the summary but lets each
    ended tag's records go: the same encoding, so the same final digest as the full
    recording. A campaign's passing run needs no more; a failure is re-run from its case
    with the full recorder to be shrunk and saved (:func:`~.campaign.fuzz`)."""

    def tag_ended(self, tag: Tag) -> None:
        self.enc.end(tag)

    def save(self, path: str, manifest: Any, attachments: Sequence[Any] = ()) -> None:
        """Refused: there are no records to write (re-run the case with ``records``)."""
        raise TypeError("a run recorded as digests only cannot be saved as a trace")


def _no_rule(request: ChatRequest) -> str:
    raise KeyError("this target has no policy rule to answer LLM calls")


def run_case(
    target: FuzzTarget,
    case: FuzzCase,
    observers: Sequence[Observer] = (),
    records: bool = True,
) -> FuzzRun:
    """Execute ``case`` against ``target``, recording in memory (with ``records`` False,
    as digests only: :class:`DigestRecorder`). Never raises for a failure of the program:
    the exception is kept in :attr:`FuzzRun.error` (robustness)."""
    prep = prepare(target)
    built = prep.spec.build(target.config, None)
    rec = (MemoryRecorder if records else DigestRecorder)(prep.spec.log_ports)
    model = CaseModel(
        case,
        prep.rule or _no_rule,
        prep.script,
        llm=prep.llm,
        policy=prep.policy,
        world=World(prep.world) if prep.scenario is None else None,
    )
    # Seeded: a program's random draws are the same in every run of a case.
    source = ModelSource(model.answer, name="fuzz", seed=0)
    boundary = (
        JitterBoundary(source, case.jitter_ns, sink=rec.entry, clock_ns=case.clock_ns)
        if case.jitter_ns or case.clock_ns
        else JournalBoundary(source, sink=rec.entry)
    )
    env = Environment(
        built.main,
        timeout=built.timeout,
        keepalive=built.keepalive,
        clock=SimulatedClock(),
        boundary=boundary,
        observer=Observers(rec, *observers),
    )
    error: BaseException | None = None
    try:
        env.run()
    except Exception as e:  # robustness: a property judges it
        error = e
    return FuzzRun(target, case, rec, env, error, model, list(observers))


def save_run(run: FuzzRun, path: str, fuzz: dict[str, Any], command: str = "") -> None:
    """Write a run as an MCAP trace whose manifest carries ``fuzz`` (seed, property, case)."""
    from ..trace.recording import make_manifest

    prep = prepare(run.target)
    manifest = make_manifest(
        run.target.program_id,
        run.target.config,
        backend={
            "kind": "fuzz",
            "latency_model": run.target.latency,
            "deadline_ns": prep.deadline_ns,
        },
        # With clock overhead the readings are no simulated clock's, only monotonic.
        simulated=not any(run.case.clock_ns),
        fast=True,
        timeout=prep.timeout,
        keepalive=bool(getattr(run.env, "keepalive", False)),
        command=command,
        fuzz=fuzz,
    )
    run.recorder.save(path, manifest, prep.spec.attachments())
