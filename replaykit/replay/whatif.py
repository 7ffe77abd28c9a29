"""``replay whatif`` and ``replay sweep``: counterfactual replay from a recorded trace.

An edit changes one input of the recorded run (the latency or reply of a call, a driver
action), the program's deadline, or the latency of every call (a scale factor, another
model's distribution). The trace is re-executed under a :class:`CounterfactualSource`:
recorded answers are reused wherever the program still asks the same question, the
program's declared model fills in the rest, and the new trace's manifest records every edit
and every filled-in answer. The result is compared with the original: first divergence,
and the change in outcome.

A sweep bisects a parameter (latency scale or deadline) for the value at which the outcome
class changes (e.g. the car no longer stops in time), saving the runs on either side.
"""

from __future__ import annotations

import os
import random
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from .. import programs
from ..errors import ReplayKitError
from ..journal.boundary import JournalBoundary
from ..programs import ProgramSpec
from ..reactor import Environment, Observers, SimulatedClock, Tag
from ..reactor.tag import parse_time
from ..trace.reader import Trace, read_trace
from ..trace.recorder import MemoryRecorder
from .counterfactual import CounterfactualSource, Edit, Filled
from .diff import DiffReport, diff
from .session import build_from_trace, make_manifest
from .verify import proven


class EditError(ReplayKitError):
    """An edit does not parse or does not apply to this trace."""


@dataclass
class Counterfactual:
    """One counterfactual run, in memory."""

    recorder: MemoryRecorder
    outcome: dict[str, Any]
    source: CounterfactualSource
    config: dict[str, Any]
    edits: list[Edit]
    labels: list[str]

    def save(self, trace: Trace, path: str, command: str = "") -> None:
        """Write this run as a trace whose manifest names the edits and filled answers."""
        m = trace.manifest
        manifest = make_manifest(
            m.program.id,
            self.config,
            backend=m.backend,
            # Readings reused from a real-clock trace are measured, not simulated ones.
            simulated=m.clock == "simulated",
            fast=False,
            timeout=m.timeout_ns,
            keepalive=m.keepalive,
            command=command,
            edits=[{"match": self.source.match}]
            + [{"edit": label} for label in self.labels]
            + [e.to_json() for e in self.edits]
            + [{"filled": f.to_json(), "model": self.source.fill_name} for f in self.source.filled],
            origin={"trace": os.path.basename(trace.path), "final_digest": trace.final_digest},
        )
        self.recorder.save(path, manifest, programs.get(m.program.id).attachments())


@dataclass
class WhatIf:
    """The outcome of ``replay whatif``."""

    path: str
    labels: list[str]
    filled: list[Filled]
    fill_model: str
    first_change: tuple[int, int] | None
    diff: DiffReport
    before: dict[str, Any]
    after: dict[str, Any]
    changes: dict[str, list[Any]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "trace": self.path,
            "edits": self.labels,
            "fill_model": self.fill_model,
            "filled": [f.to_json() for f in self.filled],
            "first_input_change": list(self.first_change) if self.first_change else None,
            "diff": self.diff.to_json(),
            "before": self.before,
            "after": self.after,
            "outcome_changes": self.changes,
        }


def _calls_of(trace: Trace, name: str) -> list[Any]:
    calls = [e for e in trace.entries if e.kind == "call" and e.name == name]
    return sorted(calls, key=lambda e: (e.time, e.microstep, e.reaction, e.index))


def parse_edit(
    text: str, trace: Trace, spec: ProgramSpec, config: dict[str, Any]
) -> tuple[list[Edit], dict[str, Any]]:
    """One ``--set`` edit: the call edits it makes and the (possibly changed) config."""
    if "=" not in text:
        raise EditError(f"edit {text!r}: expected KEY=VALUE (see `replay whatif --help`)")
    key, value = (s.strip() for s in text.split("=", 1))
    try:
        if key == "deadline":
            if spec.with_deadline is None:
                raise EditError(f"program {spec.id} has no editable deadline")
            return [], spec.with_deadline(config, parse_time(value))
        if key == "latency-scale":
            return [Edit(spec.primary_call, None, scale=float(value), label=text)], config
        if key == "latency-model":
            from ..llm.latency import latency_model

            name, _, seed = value.partition(":")
            model = latency_model(name)
            rng = random.Random(int(seed) if seed else 0)
            n = 4 * max(1, len(_calls_of(trace, spec.primary_call)))
            return [
                Edit(spec.primary_call, k, latency_ns=model.sample_ns(rng), label=text)
                for k in range(n)
            ], config
        field_name, _, at = key.partition("@")
        if not at:
            raise EditError(
                f"edit {text!r}: unknown key {key!r} (deadline, latency-scale, "
                "latency-model, [CALL.]latency@T, [CALL.]reply@T, driver@T)"
            )
        call, _, what = field_name.rpartition(".")
        if field_name == "driver":
            call, what = "driver", "reply"
        call = call or spec.primary_call
        t = parse_time(at)
        recorded = _calls_of(trace, call)
        index = next((k for k, e in enumerate(recorded) if e.time == t), None)
        if index is None:
            near = ", ".join(
                Tag(e.time, e.microstep).__str__()
                for e in recorded
                if abs(e.time - t) <= 500_000_000
            )
            raise EditError(
                f"edit {text!r}: no {call} call at {at} in the trace"
                + (f" (nearby: {near})" if near else "")
            )
        if what == "latency":
            return [Edit(call, index, latency_ns=parse_time(value), label=text)], config
        if what == "reply":
            reply: Any = value
            if call == "driver":
                reply = [int(x) for x in value.split(",")]
            return [Edit(call, index, reply=reply, label=text)], config
        raise EditError(f"edit {text!r}: {what!r} is not latency or reply")
    except ValueError as e:
        raise EditError(f"edit {text!r}: {e}") from None


def run_counterfactual(
    trace: Trace,
    edits: list[Edit],
    config: Mapping[str, Any],
    labels: list[str],
    match: str = "request",
) -> Counterfactual:
    """Re-execute ``trace`` with ``edits`` and ``config``, in memory."""
    m = trace.manifest
    spec = programs.get(m.program.id)
    fill = spec.fill(config) if spec.fill is not None else None
    source = CounterfactualSource(trace.entries, edits, fill, fill_name=spec.fill_name, match=match)
    recorder = MemoryRecorder(spec.log_ports)
    outcome = spec.outcome() if spec.outcome is not None else None
    built = build_from_trace(spec, config, trace.path, "edited")
    observer = Observers(recorder, outcome) if outcome is not None else recorder
    env = Environment(
        built.main,
        timeout=built.timeout,
        keepalive=m.keepalive,
        clock=SimulatedClock(),
        boundary=JournalBoundary(source, recorder.entry),
        observer=observer,
    )
    env.run()
    return Counterfactual(
        recorder,
        outcome.summary() if outcome is not None else {},
        source,
        dict(config),
        edits,
        labels,
    )


def original_outcome(trace: Trace) -> dict[str, Any]:
    """The outcome summary of the recorded run (by replaying it; it must verify)."""
    spec = programs.get(trace.manifest.program.id)
    if spec.outcome is None:
        proven(trace, what="whatif")
        return {}
    outcome = spec.outcome()
    proven(trace, outcome, what="whatif")
    result: dict[str, Any] = outcome.summary()
    return result


def whatif(
    trace: Trace, texts: list[str], out: str, command: str = "", match: str = "request"
) -> WhatIf:
    """Apply the edits, run, save the new trace to ``out`` and compare it with ``trace``."""
    spec = programs.get(trace.manifest.program.id)
    before = original_outcome(trace)  # proves the trace first: nothing from unproven records
    config = dict(trace.manifest.config)
    edits: list[Edit] = []
    for text in texts:
        more, config = parse_edit(text, trace, spec, config)
        edits.extend(more)
    cf = run_counterfactual(trace, edits, config, texts, match)
    cf.save(trace, out, command)
    new = read_trace(out)
    changes = {k: [before.get(k), v] for k, v in cf.outcome.items() if before.get(k) != v}
    return WhatIf(
        out,
        texts,
        cf.source.filled,
        cf.source.fill_name,
        (cf.source.first_change[0], cf.source.first_change[1]) if cf.source.first_change else None,
        diff(trace, new),
        before,
        cf.outcome,
        changes,
    )


# ------------------------------------------------------------------------- sweep


@dataclass
class SweepPoint:
    """One evaluated parameter value."""

    value: float
    verdict: str
    outcome: dict[str, Any]


@dataclass
class Sweep:
    """The result of a bisection."""

    parameter: str
    points: list[SweepPoint]
    critical: tuple[float, float] | None
    below: str | None = None
    above: str | None = None
    first_divergence: tuple[int, int] | None = None
    saved: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "parameter": self.parameter,
            "critical": list(self.critical) if self.critical else None,
            "verdict_below": self.below,
            "verdict_above": self.above,
            "first_divergence": list(self.first_divergence) if self.first_divergence else None,
            "points": [{"value": p.value, "verdict": p.verdict} for p in self.points],
            "saved": self.saved,
        }


def sweep(
    trace: Trace,
    parameter: str,
    lo: float,
    hi: float,
    *,
    tolerance: float,
    save_dir: str | None = None,
    progress: Callable[[int], None] | None = None,
    match: str = "position",
) -> Sweep:
    """Bisect ``parameter`` (``latency-scale`` or ``deadline`` in ns) over [lo, hi]."""
    spec = programs.get(trace.manifest.program.id)
    if spec.verdict is None:
        raise EditError(f"program {spec.id} declares no outcome verdict to sweep on")
    proven(trace, what="sweep")
    verdict = spec.verdict
    base = dict(trace.manifest.config)
    runs: dict[float, Counterfactual] = {}

    def evaluate(p: float) -> SweepPoint:
        if parameter == "latency-scale":
            cf = run_counterfactual(
                trace,
                [Edit(spec.primary_call, None, scale=p)],
                base,
                [f"latency-scale={p:g}"],
                match,
            )
        elif parameter == "deadline":
            if spec.with_deadline is None:
                raise EditError(f"program {spec.id} has no editable deadline")
            cf = run_counterfactual(
                trace, [], spec.with_deadline(base, round(p)), [f"deadline={round(p)}ns"], match
            )
        else:
            raise EditError(f"cannot sweep {parameter!r} (latency-scale or deadline)")
        runs[p] = cf
        if progress is not None:
            progress(len(runs))
        return SweepPoint(p, verdict(cf.outcome), cf.outcome)

    a, b = evaluate(lo), evaluate(hi)
    points = [a, b]
    if a.verdict == b.verdict:
        return Sweep(parameter, points, None, a.verdict, b.verdict)
    for _ in range(60):
        if b.value - a.value <= tolerance:
            break
        mid = evaluate((a.value + b.value) / 2)
        points.append(mid)
        if mid.verdict == a.verdict:
            a = mid
        else:
            b = mid
    result = Sweep(
        parameter, sorted(points, key=lambda p: p.value), (a.value, b.value), a.verdict, b.verdict
    )
    if save_dir is not None:
        os.makedirs(save_dir, exist_ok=True)
        stem = os.path.splitext(os.path.basename(trace.path))[0]
        for side, point in (("below", a), ("above", b)):
            path = os.path.join(save_dir, f"{stem}-{parameter}-{side}-{point.value:.6g}.mcap")
            runs[point.value].save(trace, path)
            result.saved.append(path)
        d = diff(read_trace(result.saved[0]), read_trace(result.saved[1]))
        result.first_divergence = d.first_output
    return result
