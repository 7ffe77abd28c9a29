"""What a campaign fuzzes, and one fuzzed run of it.

A :class:`FuzzTarget` names an allow-listed program and its plain-data config (the same
pair a trace manifest carries), plus the modules that register it (a test variant lives in
a test module; a worker process imports them by the names given *in code*, never from a
trace) and the latency model its cases draw from. It is plain data, so it crosses process
and Ray boundaries unchanged; every worker rebuilds the same :class:`Prepared` from it.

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
from ..reactor import Environment, Observer, Observers, SimulatedClock
from ..trace.recorder import MemoryRecorder
from .case import CaseModel, FuzzCase, Rule
from .jitter import JitterBoundary


@dataclass(frozen=True)
class FuzzTarget:
    """An allow-listed program and config to fuzz (plain data)."""

    program_id: str
    config_json: str
    #: Modules whose import registers ``program_id`` (for programs outside the built-ins).
    modules: tuple[str, ...] = ()
    #: Latency model the cases draw from (a name of ``replaykit.llm.latency``).
    latency: str = "llama3-8b"

    @property
    def config(self) -> dict[str, Any]:
        """The program config (a fresh copy)."""
        import json

        data: dict[str, Any] = json.loads(self.config_json)
        return data

    def to_json(self) -> dict[str, Any]:
        """Plain data for manifests and workers."""
        return {
            "program_id": self.program_id,
            "config": self.config,
            "modules": list(self.modules),
            "latency": self.latency,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> FuzzTarget:
        """Inverse of :meth:`to_json`. Data read from a trace must drop ``modules`` first:
        nothing a trace names is imported."""
        from ..journal.canonical import encode

        return cls(
            str(data["program_id"]),
            encode(data["config"]).decode(),
            tuple(str(m) for m in data.get("modules", ())),
            str(data.get("latency", "llama3-8b")),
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


@lru_cache(maxsize=32)
def prepare(target: FuzzTarget) -> Prepared:
    """Import the target's modules, look its program up and probe it once."""
    for module in target.modules:
        importlib.import_module(module)
    spec = programs.get(target.program_id)
    built = spec.build(target.config, None)
    main: Any = built.main
    scenario = getattr(main, "scenario", None)
    rule: Rule | None = None
    script: list[tuple[int, ...]] = []
    deadline = int(getattr(main, "deadline", 0) or 0)
    lane = False
    kind = ""
    if scenario is not None:
        from ..coach.policy import policy_rule

        rule = policy_rule(scenario)
        script = [tuple(a) for a in scenario.driver(main.driver_name).actions]
        lane = bool(scenario.lane)
        kind = str(scenario.kind)
    model = LATENCY_MODELS.get(target.latency) or LATENCY_MODELS["llama3-8b"]
    return Prepared(
        target, spec, scenario, rule, script, deadline, built.timeout, model, lane, kind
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


def _no_rule(request: ChatRequest) -> str:
    raise KeyError("this target has no policy rule to answer LLM calls")


def run_case(target: FuzzTarget, case: FuzzCase, observers: Sequence[Observer] = ()) -> FuzzRun:
    """Execute ``case`` against ``target``, recording in memory. Never raises for a failure
    of the program: the exception is kept in :attr:`FuzzRun.error` (robustness)."""
    prep = prepare(target)
    built = prep.spec.build(target.config, None)
    rec = MemoryRecorder(prep.spec.log_ports)
    model = CaseModel(case, prep.rule or _no_rule, prep.script)
    source = ModelSource(model.answer, name="fuzz")
    boundary = (
        JitterBoundary(source, case.jitter_ns, sink=rec.entry)
        if case.jitter_ns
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
        simulated=True,
        fast=True,
        timeout=prep.timeout,
        keepalive=bool(getattr(run.env, "keepalive", False)),
        command=command,
        fuzz=fuzz,
    )
    run.recorder.save(path, manifest, prep.spec.attachments())
