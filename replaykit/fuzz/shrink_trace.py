"""Minimising a *recorded* failing trace (a live run, say) while its property still fails.

A live trace has no fuzz case to shrink: its inputs are the journal. :func:`shrink_trace`
re-executes the trace counterfactually (:class:`~replaykit.replay.counterfactual.
CounterfactualSource`) with :class:`~replaykit.replay.counterfactual.Edit` s that make its
LLM calls unremarkable: a *softened* call answers with the scenario's policy reply (the rule
table's answer for the recorded request) and/or a *shortened* latency (the latency model's
median, but never longer than recorded). Questions the edited run asks that the trace no
longer answers (different requests, more calls) are answered by the fill model, the
scenario's policy rule via :func:`~replaykit.coach.policy.policy_rule` at the median latency.

The search is delta debugging over the calls: normalise whole chunks of calls while the
property still fails, halving the chunk size, then try the remaining calls' reply and
latency separately. What is left un-normalised is the failure's essence. The minimal run is
saved with ``make_manifest(edits=..., origin=...)``, so ``replay info`` lists the edits, and
with ``fuzz = {"property": ..., "message": ...}`` so the pytest plugin re-checks it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .. import programs
from ..errors import ReplayKitError
from ..journal.boundary import JournalBoundary
from ..journal.entries import CallEntry
from ..llm.latency import LATENCY_MODELS, canonical_model_name
from ..llm.protocol import ChatRequest, Reply
from ..reactor import Environment, Observers, SimulatedClock
from ..replay.counterfactual import CounterfactualSource, Edit, check_ended, run_limit
from ..replay.session import build_from_trace
from ..trace.reader import Trace
from ..trace.recorder import MemoryRecorder
from . import properties as props


class ShrinkError(ReplayKitError):
    """The trace cannot be shrunk for this property."""

    exit_code = 2


class PropertyHolds(ShrinkError):
    """The property holds on the trace: there is no failure to shrink."""


@dataclass
class ShrinkResult:
    """The minimal edit set, the failure it still shows, and the run that shows it."""

    edits: list[Edit]
    message: str
    calls: int
    runs: int
    recorder: MemoryRecorder
    kept: list[int] = field(default_factory=list)


class _SofteningSource(CounterfactualSource):
    """A counterfactual source whose ``soften`` edits answer with the policy's reply to the
    request actually asked (after earlier edits moved it, it may differ from the recorded
    one)."""

    def __init__(self, *args: Any, rule: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.rule = rule
        self.softened: dict[int, str] = {}

    def call(
        self, key: Any, name: str, request: Any, request_digest: str, perform: Any
    ) -> tuple[Any, int, str]:
        k = self.calls[name].asked if name in self.calls else 0
        reply, duration, origin = super().call(key, name, request, request_digest, perform)
        if name == "llm" and any(e.index == k and "soften" in e.label for e in self.edits):
            text = self.rule(ChatRequest(**request))
            self.softened[k] = text
            reply = {**reply, "text": text, "error": None} if isinstance(reply, dict) else reply
            origin = "edit"
        return reply, duration, origin


class _Replayed:
    def __init__(self, error: BaseException | None) -> None:
        self.error = error


def _llm_calls(trace: Trace) -> list[Any]:
    calls = [e for e in trace.entries if isinstance(e, CallEntry) and e.name == "llm"]
    return sorted(calls, key=lambda e: (e.time, e.microstep, e.reaction, e.index))


class _Shrinker:
    def __init__(self, trace: Trace, name: str, max_runs: int) -> None:
        from ..coach.policy import policy_rule

        self.trace = trace
        self.prop = props.get(name)
        self.max_runs = max_runs
        self.runs = 0
        m = trace.manifest
        self.spec = programs.get(m.program.id)
        built = build_from_trace(self.spec, m.config, trace.path)
        main: Any = built.main
        scenario = getattr(main, "scenario", None)
        if scenario is None:
            raise ShrinkError(f"{trace.path}: replay shrink needs a driving-coach trace")
        self.rule = policy_rule(scenario)
        try:
            model = LATENCY_MODELS[canonical_model_name(str(main.model))]
        except Exception:
            model = LATENCY_MODELS[canonical_model_name(scenario.default_model)]
        self.median = round(model.quantile_ms(0.5) * 1_000_000)
        self.calls = _llm_calls(trace)

    def fill(self, name: str, request: Any, recorded: int | None) -> tuple[Any, int]:
        if name != "llm":
            raise ShrinkError(f"the trace cannot answer a new {name!r} call")
        text = self.rule(ChatRequest(**request))
        return Reply(text, (), self.median).to_json(), self.median

    def edit(self, k: int, reply: bool, latency: bool) -> Edit:
        lat = min(self.median, int(self.calls[k].duration_ns)) if latency else None
        label = "+".join(w for w, on in (("soften", reply), ("shorten", latency)) if on)
        return Edit("llm", index=k, latency_ns=lat, label=label)

    def run(self, edits: Sequence[Edit]) -> tuple[str | None, MemoryRecorder]:
        self.runs += 1
        m = self.trace.manifest
        built = build_from_trace(self.spec, m.config, self.trace.path)
        rec = MemoryRecorder(self.spec.log_ports)
        checker = self.prop.checker()
        source = _SofteningSource(
            self.trace.entries, edits, fill=self.fill, fill_name="policy", rule=self.rule
        )
        self.last_source = source
        # The program's own timeout (not the trace's word for it), within the limit of
        # every counterfactual run.
        timeout, capped = run_limit(built.timeout, self.trace.end_tag.time)
        env = Environment(
            built.main,
            timeout=timeout,
            keepalive=m.keepalive,
            clock=SimulatedClock(),
            boundary=JournalBoundary(source, sink=rec.entry),
            observer=Observers(rec, checker),
        )
        error: BaseException | None = None
        try:
            env.run()
        except Exception as e:
            error = e
        check_ended(env, timeout, capped, self.trace.path)
        run: Any = _Replayed(error)
        return checker.verdict(run), rec

    def fails(self, edits: Sequence[Edit]) -> bool:
        if self.runs >= self.max_runs:
            return False
        return self.run(edits)[0] is not None


def shrink_trace(trace: Trace, name: str, max_runs: int = 300) -> ShrinkResult:
    """Minimise ``trace`` for property ``name`` (see the module docstring)."""
    s = _Shrinker(trace, name, max_runs)
    first, _ = s.run(())
    if first is None:
        raise PropertyHolds(f"{trace.path}: property {name} holds on this trace")
    n = len(s.calls)
    normal: set[int] = set()  # calls fully normalised (reply and latency)

    def edits_for(full: set[int], extra: dict[int, tuple[bool, bool]] | None = None) -> list[Edit]:
        out = [s.edit(k, True, True) for k in sorted(full)]
        for k, (r, lat) in sorted((extra or {}).items()):
            out.append(s.edit(k, r, lat))
        return out

    chunk = max(1, n // 2)
    while chunk >= 1:
        k = 0
        while k < n:
            group = {i for i in range(k, min(n, k + chunk)) if i not in normal}
            if group and s.fails(edits_for(normal | group)):
                normal |= group
            k += chunk
        if chunk == 1:
            break
        chunk //= 2
    partial: dict[int, tuple[bool, bool]] = {}
    for k in range(n):
        if k in normal:
            continue
        for option in ((True, False), (False, True)):
            trial = {**partial, k: option}
            if s.fails(edits_for(normal, trial)):
                partial = trial
                break
    edits = edits_for(normal, partial)
    message, rec = s.run(edits)
    assert message is not None
    softened = s.last_source.softened
    edits = [
        Edit(e.name, e.index, e.latency_ns, e.scale, softened.get(e.index or 0), e.label)
        if "soften" in e.label
        else e
        for e in edits
    ]
    kept = [k for k in range(n) if k not in normal]
    return ShrinkResult(edits, message, n, s.runs, rec, kept)


def save_shrunk(
    trace: Trace, name: str, result: ShrinkResult, path: str, command: str = ""
) -> None:
    """Write the minimal run with its edits, origin and property in the manifest."""
    from ..trace.recording import make_manifest

    m = trace.manifest
    manifest = make_manifest(
        m.program.id,
        m.config,
        backend={**m.backend, "shrunk": True},
        simulated=m.clock == "simulated",  # reused real-clock readings are measured ones
        fast=True,
        timeout=m.timeout_ns,
        keepalive=m.keepalive,
        command=command,
        fuzz={
            "property": name,
            "message": result.message,
            "shrunk_from": trace.path,
            "kept_calls": result.kept,
            "shrink_runs": result.runs,
        },
        edits=[e.to_json() for e in result.edits],
        origin={"trace": trace.path, "final_digest": trace.final_digest, "fill": "policy"},
    )
    result.recorder.save(path, manifest, programs.get(m.program.id).attachments())
