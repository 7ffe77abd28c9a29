"""``replay whatif`` and ``replay sweep``: counterfactual replay from a recorded trace.

An edit changes one input of the recorded run (the latency or reply of a call, a driver
action), the program's deadline, or the latency of every call (a scale factor, another
model's distribution). The trace is re-executed under a :class:`CounterfactualSource`:
recorded answers are reused wherever the program still asks the same question, the
program's declared model fills in the rest, and the new trace's manifest records every edit
and every filled-in answer. The result is compared with the original: first divergence,
and the change in outcome.

A sweep evaluates a parameter (latency scale or deadline) at both ends of a range and at the
recorded value (which reproduces the recording exactly), bisects every interval whose ends
have different outcome classes (e.g. the car no longer stops in time) and saves the runs on
either side of each change. An interval whose ends agree is reported as unexplored: the
outcome may change and change back inside it.

Both reuse recorded answers in one way by default, :data:`DEFAULT_REUSE`, and say which.
Every builder, fill model and outcome made from the trace's manifest goes through
:func:`~.session.on_trace_data`, so a config the program rejects is exit 2.
"""

from __future__ import annotations

import itertools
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
from ..trace.recording import make_manifest
from .counterfactual import CounterfactualSource, Edit, Filled, check_ended, run_limit
from .diff import DiffReport, diff
from .session import build_from_trace, on_trace_data
from .verify import proven

#: How ``whatif`` and ``sweep`` reuse recorded answers unless told otherwise: the k-th
#: call gets the k-th recorded reply whatever it asks (the same replies arriving at other
#: times: what "the LLM were 30 % slower" means). ``request``: only for the same question,
#: the declared model answering new ones.
DEFAULT_REUSE = "position"

REUSE_MEANING = {
    "position": "the k-th call gets the k-th recorded reply, whatever it asks",
    "request": "a recorded reply only for the same question; the declared model answers new ones",
}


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
    match: str
    #: Every answer the fill model was asked for (``Filled.edited``: what edits replaced).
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
            "reuse": self.match,
            "fill_model": self.fill_model,
            "filled": [f.to_json() for f in self.filled],
            "filled_by_model": sum(f.by_model for f in self.filled),
            "first_input_change": list(self.first_change) if self.first_change else None,
            "diff": self.diff.to_json(),
            "before": self.before,
            "after": self.after,
            "outcome_changes": self.changes,
        }


def _calls_of(trace: Trace, name: str) -> list[Any]:
    calls = [e for e in trace.entries if e.kind == "call" and e.name == name]
    return sorted(calls, key=lambda e: (e.time, e.microstep, e.reaction, e.index))


def _time(text: str, what: str, positive: bool = False) -> int:
    """An LF time (unit required) that makes sense here: never negative, maybe positive."""
    ns = parse_time(text)
    if ns < 0 or (positive and ns == 0):
        raise ValueError(f"{what} must be {'positive' if positive else 'zero or more'}")
    return ns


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
            return [], spec.with_deadline(config, _time(value, "a deadline", positive=True))
        if key == "latency-scale":
            return [Edit(spec.primary_call, None, scale=float(value), label=text)], config
        if key == "latency-model":
            profiles = spec.latency_model
            if profiles is None:
                raise EditError(f"program {spec.id} has no latency models")
            name, _, seed = value.partition(":")
            model = on_trace_data(lambda: profiles(name), trace.path, "latency-model")
            rng = random.Random(int(seed) if seed else 0)
            n = 4 * max(1, len(_calls_of(trace, spec.primary_call)))
            return [
                Edit(spec.primary_call, k, latency_ns=model.sample_ns(rng), label=text)
                for k in range(n)
            ], config
        field_name, _, at = key.partition("@")
        if not at:
            own = "".join(f", {name}@T" for name in spec.reply_edits)
            raise EditError(
                f"edit {text!r}: unknown key {key!r} (deadline, latency-scale, "
                f"latency-model, [CALL.]latency@T, [CALL.]reply@T{own})"
            )
        call, _, what = field_name.rpartition(".")
        if field_name in spec.reply_edits:
            call, what = field_name, "reply"
        call = call or spec.primary_call
        t = _time(at, "a call's time")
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
            return [Edit(call, index, latency_ns=_time(value, "a latency"), label=text)], config
        if what == "reply":
            parse = spec.reply_edits.get(call)
            reply: Any = value if parse is None else parse(value)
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
    built = build_from_trace(spec, config, trace.path, "edited")
    make_fill = spec.fill
    fill = (
        on_trace_data(lambda: make_fill(config), trace.path, f"no fill model for {spec.id}")
        if make_fill is not None
        else None
    )
    source = CounterfactualSource(trace.entries, edits, fill, fill_name=spec.fill_name, match=match)
    recorder = MemoryRecorder(spec.log_ports)
    outcome = _outcome(spec, trace)
    observer = Observers(recorder, outcome) if outcome is not None else recorder
    timeout, capped = run_limit(built.timeout, trace.end_tag.time)
    env = Environment(
        built.main,
        timeout=timeout,
        keepalive=m.keepalive,
        clock=SimulatedClock(),
        boundary=JournalBoundary(source, recorder.entry),
        observer=observer,
    )
    env.run()
    check_ended(env, timeout, capped, trace.path)
    return Counterfactual(
        recorder,
        _summary(outcome, trace),
        source,
        dict(config),
        edits,
        labels,
    )


def _outcome(spec: ProgramSpec, trace: Trace) -> Any:
    make = spec.outcome
    if make is None:
        return None
    return on_trace_data(make, trace.path, f"no outcome for {spec.id}")


def _summary(outcome: Any, trace: Trace) -> dict[str, Any]:
    if outcome is None:
        return {}
    result: dict[str, Any] = on_trace_data(outcome.summary, trace.path, "no outcome summary")
    return result


def original_outcome(trace: Trace) -> dict[str, Any]:
    """The outcome summary of the recorded run (by replaying it; it must verify)."""
    spec = programs.get(trace.manifest.program.id)
    outcome = _outcome(spec, trace)
    proven(trace, outcome, what="whatif")
    return _summary(outcome, trace)


def parse_edits(trace: Trace, texts: list[str]) -> tuple[list[Edit], dict[str, Any]]:
    """Every ``--set`` edit, validated before anything runs: (call edits, config)."""
    spec = programs.get(trace.manifest.program.id)
    config = dict(trace.manifest.config)
    edits: list[Edit] = []
    for text in texts:
        more, config = parse_edit(text, trace, spec, config)
        edits.extend(more)
    return edits, config


def whatif(
    trace: Trace, texts: list[str], out: str, command: str = "", match: str = DEFAULT_REUSE
) -> WhatIf:
    """Apply the edits, run, save the new trace to ``out`` and compare it with ``trace``."""
    edits, config = parse_edits(trace, texts)
    before = original_outcome(trace)  # proves the trace first: nothing from unproven records
    cf = run_counterfactual(trace, edits, config, texts, match)
    cf.save(trace, out, command)
    new = read_trace(out)
    changes = {k: [before.get(k), v] for k, v in cf.outcome.items() if before.get(k) != v}
    return WhatIf(
        out,
        texts,
        match,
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
    """One evaluated parameter value (``recorded``: the value the trace ran with)."""

    value: float
    verdict: str
    outcome: dict[str, Any]
    recorded: bool = False


@dataclass
class Crossing:
    """Where the outcome class changes: between ``below`` and ``above`` (bisected)."""

    below: SweepPoint
    above: SweepPoint
    first_divergence: tuple[int, int] | None = None
    saved: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "between": [self.below.value, self.above.value],
            "verdicts": [self.below.verdict, self.above.verdict],
            "first_divergence": list(self.first_divergence) if self.first_divergence else None,
            "saved": self.saved,
        }


@dataclass
class Sweep:
    """The result of a sweep: the evaluated points, every change, the unexplored intervals."""

    parameter: str
    match: str
    points: list[SweepPoint]
    crossings: list[Crossing]
    #: Intervals whose two ends have the same outcome: nothing inside them was evaluated.
    unexplored: list[tuple[float, float]]
    recorded: float | None = None

    @property
    def critical(self) -> tuple[float, float] | None:
        """The first change (lowest values), or None."""
        c = self.crossings[0] if self.crossings else None
        return (c.below.value, c.above.value) if c else None

    @property
    def saved(self) -> list[str]:
        """Every trace written (the runs on either side of each change)."""
        return [p for c in self.crossings for p in c.saved]

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        first = self.crossings[0] if self.crossings else None
        return {
            "parameter": self.parameter,
            "reuse": self.match,
            "recorded": self.recorded,
            "critical": list(self.critical) if self.critical else None,
            "verdict_below": first.below.verdict if first else None,
            "verdict_above": first.above.verdict if first else None,
            "first_divergence": (
                list(first.first_divergence) if first and first.first_divergence else None
            ),
            "crossings": [c.to_json() for c in self.crossings],
            "unexplored": [list(u) for u in self.unexplored],
            "points": [
                {"value": p.value, "verdict": p.verdict, "recorded": p.recorded}
                for p in self.points
            ],
            "saved": self.saved,
        }


def recorded_value(trace: Trace, parameter: str) -> float:
    """The value of ``parameter`` the trace ran with (1 for a latency scale)."""
    if parameter == "latency-scale":
        return 1.0
    if parameter != "deadline":
        raise EditError(f"cannot sweep {parameter!r} (latency-scale or deadline)")
    spec = programs.get(trace.manifest.program.id)
    built = build_from_trace(spec, trace.manifest.config, trace.path)
    deadline = getattr(built.main, "deadline", None)
    if not isinstance(deadline, int):
        raise EditError(f"program {spec.id} has no deadline to sweep")
    return float(deadline)


def sweep(
    trace: Trace,
    parameter: str,
    lo: float,
    hi: float,
    *,
    tolerance: float,
    save_dir: str | None = None,
    progress: Callable[[int], None] | None = None,
    match: str = DEFAULT_REUSE,
    save: Callable[[Counterfactual, str], None] | None = None,
) -> Sweep:
    """Sweep ``parameter`` (``latency-scale`` or ``deadline`` in ns) over [lo, hi].

    ``save(run, path)`` writes a boundary run (default: :meth:`Counterfactual.save`).
    """
    spec = programs.get(trace.manifest.program.id)
    if spec.verdict is None:
        raise EditError(f"program {spec.id} declares no outcome verdict to sweep on")
    if not (lo < hi and tolerance > 0):
        raise EditError(f"a sweep needs lo < hi and a positive tolerance, got {lo:g}..{hi:g}")
    proven(trace, what="sweep")
    verdict = spec.verdict
    base = dict(trace.manifest.config)
    recorded = recorded_value(trace, parameter)
    if parameter == "deadline" and spec.with_deadline is None:
        raise EditError(f"program {spec.id} has no editable deadline")
    runs: dict[float, Counterfactual] = {}

    def evaluate(p: float) -> SweepPoint:
        if p == recorded:  # no edit at all: the recording itself, bit for bit
            cf = run_counterfactual(trace, [], base, [], match)
        elif parameter == "latency-scale":
            cf = run_counterfactual(
                trace,
                [Edit(spec.primary_call, None, scale=p)],
                base,
                [f"latency-scale={p:g}"],
                match,
            )
        else:
            assert spec.with_deadline is not None
            config = spec.with_deadline(base, round(p))
            cf = run_counterfactual(trace, [], config, [f"deadline={round(p)}ns"], match)
        runs[p] = cf
        if progress is not None:
            progress(len(runs))
        v = on_trace_data(lambda: verdict(cf.outcome), trace.path, "no outcome verdict")
        return SweepPoint(p, v, cf.outcome, recorded=p == recorded)

    ends = [lo, recorded, hi] if lo < recorded < hi else [lo, hi]
    anchors = [evaluate(v) for v in ends]
    points = list(anchors)
    crossings: list[Crossing] = []
    unexplored: list[tuple[float, float]] = []
    for a, b in itertools.pairwise(anchors):
        if a.verdict == b.verdict:
            unexplored.append((a.value, b.value))
            continue
        for _ in range(60):
            if b.value - a.value <= tolerance:
                break
            mid = evaluate((a.value + b.value) / 2)
            points.append(mid)
            if mid.verdict == a.verdict:
                a = mid
            else:
                b = mid
        crossings.append(Crossing(a, b))
    result = Sweep(
        parameter, match, sorted(points, key=lambda p: p.value), crossings, unexplored, recorded
    )
    if save_dir is not None and crossings:
        write = save or (lambda run, path: run.save(trace, path))
        os.makedirs(save_dir, exist_ok=True)
        stem = os.path.splitext(os.path.basename(trace.path))[0]
        for c in crossings:
            for side, point in (("below", c.below), ("above", c.above)):
                path = os.path.join(save_dir, f"{stem}-{parameter}-{side}-{point.value:.6g}.mcap")
                write(runs[point.value], path)
                c.saved.append(path)
            d = diff(read_trace(c.saved[0]), read_trace(c.saved[1]))
            c.first_divergence = d.first_output
    return result
