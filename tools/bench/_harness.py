"""What every benchmark here measures the same way (issue 16, "measure honestly").

- Each figure is timed twice, by the wall clock (``time.perf_counter``) and by this
  process's CPU time (``time.process_time``): on a shared machine the wall clock counts the
  time a run spent descheduled, the CPU time does not.
- Each workload runs ``rounds`` times (at least 5) and reports the minimum and the median of
  both clocks; the median is the figure to quote, the minimum the least disturbed run.
- Engines compared on one workload alternate round by round (A B C, B C A, C A B, ...), and
  their ratio is the median of the per-round ratios of CPU time, so a ratio comes from the
  same conditions even while the machine's load drifts.
- The load average is read at the start and at the end, and printed with every table: an
  absolute figure means something only with the load it was taken under.

Imported by the scripts beside it (``python tools/bench/X.py`` puts this folder on
``sys.path``); it is not a benchmark itself.
"""

from __future__ import annotations

import gc
import json
import os
import platform
import resource
import statistics
import subprocess
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

#: The fewest rounds any figure is taken from.
MIN_ROUNDS = 5


class Stopwatch:
    """Times a block by both clocks: ``with Stopwatch() as sw: ...``; then ``sw.wall``,
    ``sw.cpu`` (seconds)."""

    __slots__ = ("_c0", "_w0", "children", "cpu", "wall")

    def __init__(self, children: bool = False) -> None:
        #: Also count the CPU time of child processes waited for inside the block (workers).
        self.children = children
        self.wall = self.cpu = 0.0
        self._w0 = self._c0 = 0.0

    def _cpu(self) -> float:
        t = time.process_time()
        if self.children:
            ru = resource.getrusage(resource.RUSAGE_CHILDREN)
            t += ru.ru_utime + ru.ru_stime
        return t

    def __enter__(self) -> Stopwatch:
        self._w0 = time.perf_counter()
        self._c0 = self._cpu()
        return self

    def __exit__(self, *exc: object) -> None:
        self.cpu = self._cpu() - self._c0
        self.wall = time.perf_counter() - self._w0


@dataclass
class Sample:
    """One round of one workload: the work done (reactions, messages, runs) and its time."""

    work: float
    wall: float
    cpu: float
    ok: bool = True


#: A workload: one round, returning its sample (it times only what it means to measure).
Workload = Callable[[], Sample]


def timed(fn: Callable[[], Any], work: float = 1) -> Sample:
    """A sample of one call of ``fn`` (its whole duration)."""
    with Stopwatch() as sw:
        fn()
    return Sample(work, sw.wall, sw.cpu)


def shell(argv: list[str], work: float = 1, env: Mapping[str, str] | None = None) -> Sample:
    """A sample of one command run to completion (in ``env``, default this process's): the
    wall clock, and the CPU time of the child (``RUSAGE_CHILDREN``; this process only
    waits). It must exit 0."""
    with Stopwatch(children=True) as sw:
        done = subprocess.run(argv, capture_output=True, check=False, env=env)
    return Sample(work, sw.wall, sw.cpu, done.returncode == 0)


def repeat(fn: Callable[[], Sample], rounds: int) -> Figure:
    """One workload with no peer, ``rounds`` times (at least :data:`MIN_ROUNDS`)."""
    return alternate({"_": fn}, max(rounds, MIN_ROUNDS))["_"]


@dataclass
class Figure:
    """Every round of one workload on one engine."""

    name: str
    samples: list[Sample] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.samples)

    def seconds(self, clock: str, stat: str) -> float:
        """``clock`` "cpu" or "wall", ``stat`` "min" or "median": seconds per round."""
        values = [getattr(s, clock) for s in self.samples]
        return min(values) if stat == "min" else statistics.median(values)

    def per_work(self, clock: str = "cpu", stat: str = "median") -> float:
        """Seconds per unit of work."""
        work = self.samples[0].work
        return self.seconds(clock, stat) / work if work else float("nan")

    def rate(self, clock: str = "cpu", stat: str = "median") -> float:
        """Work per second (the minimum time gives the best rate)."""
        t = self.seconds(clock, stat)
        return self.samples[0].work / t if t > 0 else float("inf")

    def to_json(self) -> dict[str, Any]:
        return {
            "work": self.samples[0].work if self.samples else 0,
            "rounds": len(self.samples),
            "ok": self.ok,
            **{
                f"{clock}_{stat}_s": self.seconds(clock, stat)
                for clock in ("cpu", "wall")
                for stat in ("min", "median")
            },
        }


def alternate(
    engines: Mapping[str, Workload], rounds: int, log: Callable[[str], None] | None = None
) -> dict[str, Figure]:
    """Run every engine's workload ``rounds`` times, rotating the order each round."""
    rounds = max(rounds, 1)
    names = list(engines)
    out = {n: Figure(n) for n in names}
    for r in range(rounds):
        order = names[r % len(names) :] + names[: r % len(names)] if names else []
        for name in order:
            if log is not None:
                log(f"  round {r + 1}/{rounds}: {name}")
            gc.collect()
            out[name].samples.append(engines[name]())
    return out


def paired_ratio(a: Figure, b: Figure, clock: str = "cpu") -> float:
    """How many times more ``a`` costs per unit of work than ``b``: the median of the
    per-round ratios (round i of ``a`` against round i of ``b``, run side by side)."""
    ratios = []
    for sa, sb in zip(a.samples, b.samples):
        ta, tb = getattr(sa, clock) / sa.work, getattr(sb, clock) / sb.work
        if tb > 0:
            ratios.append(ta / tb)
    return statistics.median(ratios) if ratios else float("nan")


class Load:
    """The machine's load average at the start of a benchmark and, on :meth:`end`, at its end."""

    def __init__(self) -> None:
        self.start = _loadavg()
        self.stop: tuple[float, float, float] | None = None

    def end(self) -> Load:
        self.stop = _loadavg()
        return self

    def text(self) -> str:
        end = self.stop if self.stop is not None else _loadavg()
        return (
            f"load average {_fmt(self.start)} at start, {_fmt(end)} at end "
            f"({os.cpu_count()} cores; Python {platform.python_version()})"
        )

    def to_json(self) -> dict[str, Any]:
        return {"start": list(self.start), "end": list(self.stop or _loadavg())}


def _loadavg() -> tuple[float, float, float]:
    try:
        return os.getloadavg()
    except OSError:  # not on this platform
        return (float("nan"),) * 3


def _fmt(load: tuple[float, float, float]) -> str:
    return "/".join(f"{x:.2f}" for x in load)


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3g} ms" if seconds < 1 else f"{seconds:.3g} s"


def report(
    title: str,
    load: Load,
    rows: Mapping[str, Figure],
    notes: Mapping[str, str],
    as_json: bool,
    extra: Mapping[str, Any] | None = None,
    per: Mapping[str, str] | None = None,
) -> None:
    """Print ``rows`` (a figure per measure, ms per round by both clocks) with a note each
    (a target, a ratio, a throughput), or the same as JSON; the load average either way.
    ``per`` names the unit of work of a measure whose rounds each do several (ms/run)."""
    per = per or {}
    if as_json:
        out = {
            "load_average": load.to_json(),
            "measures": {k: {**f.to_json(), "note": notes.get(k, "")} for k, f in rows.items()},
            **(extra or {}),
        }
        print(json.dumps(out, indent=2))
        return
    table(
        f"{title}; {load.text()}",
        ["measure", *timing_columns(), "rounds", "note"],
        [
            [
                k,
                *timing_cells(f, per.get(k, "")),
                str(len(f.samples)),
                ("" if f.ok else "FAILED ") + notes.get(k, ""),
            ]
            for k, f in rows.items()
        ],
    )


def table(title: str, columns: list[str], rows: list[list[str]], footer: str = "") -> None:
    """Print a plain table (benchmarks print to terminals and logs alike)."""
    widths = [max(len(c), *(len(r[i]) for r in rows)) for i, c in enumerate(columns)]
    print(title)
    print("  ".join(c.ljust(w) for c, w in zip(columns, widths)).rstrip())
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip())
    if footer:
        print(footer)


def timing_columns() -> list[str]:
    return ["cpu median", "cpu min", "wall median", "wall min"]


def timing_cells(f: Figure, per: str = "") -> list[str]:
    """CPU and wall, median and min, per round (or per unit of work with ``per``)."""
    cells = []
    for clock in ("cpu", "wall"):
        for stat in ("median", "min"):
            t = f.seconds(clock, stat)
            if per:
                t /= f.samples[0].work
                unit, scale = ("ms", 1e3) if t >= 1e-3 else ("us", 1e6)
                cells.append(f"{t * scale:.3g} {unit}/{per}")
            else:
                cells.append(ms(t))
    return cells
