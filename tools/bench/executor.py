"""Benchmark the replaykit executor against SimPy and xronos on four workloads.

Run from the repository root::

    python tools/bench/executor.py            # full run (about a minute)
    python tools/bench/executor.py --quick    # reduced sizes, one repeat
    python tools/bench/executor.py --json     # machine-readable results
    python tools/bench/executor.py --cpu      # CPU time instead of wall time

Workloads, each implemented the same way on every backend (bodies do the same arithmetic,
and each run checks its result so a broken port cannot look fast):

a. chain: a timer (100 ms) drives a chain of 5 reactors, source -> 3 stages -> sink;
   100,000 ticks in fast mode. Reactions/s.
b. pingpong: Savina PingPong, 200,000 pings (serve action, ping, pong). Reactions/s.
c. timers: 1,000 timers each triggering one reaction, all in one tag; 100 such tags.
   Reactions/s.
d. build: construct, assemble and run a 10-tick 5-reactor chain, 1,000 times. ms/program.

SimPy has no reactors: a reaction is a process resumption, a port a one-shot event handed
from producer to consumer, a zero-delay action ``timeout(0)``. SimPy always runs in virtual
time, which is what fast mode is. xronos runs its C++ runtime with Python handlers in fast
mode; its figures include its assembly, which happens inside ``execute()``.

A pure-Python heapq loop (pop an event, call it, push its successor) is printed as a floor:
no discrete-event executor in Python can beat it by much.

``--cpu`` times with this process's CPU time rather than the wall clock: on a shared, loaded
machine it is much steadier, since time spent descheduled is not counted (it counts every
thread of the process, which matters only for a peer that computes on several).

``--replaykit PATH`` benchmarks the replaykit found under PATH instead of this checkout (used
to measure a patched copy of the executor without touching the repository).
"""

from __future__ import annotations

import argparse
import datetime
import functools
import gc
import heapq
import importlib
import itertools
import json
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

MS = 1_000_000  # ns

#: What every measurement reads: wall time, or with ``--cpu`` this process's CPU time.
_clock: Callable[[], float] = time.perf_counter


# --------------------------------------------------------------------------- results


@dataclass
class Result:
    """One workload on one backend."""

    workload: str
    backend: str
    value: float | None  # reactions/s, events/s or ms/program
    unit: str
    work: int  # reactions (or events, or programs) performed
    seconds: float
    ok: bool = True
    note: str = ""


@dataclass
class Target:
    """A goal for replaykit: a floor on a rate, a ceiling on a time, a ratio to a peer."""

    workload: str
    text: str
    check: Callable[[dict[str, Result]], bool | None] = field(repr=False)


def best_of(repeats: int, fn: Callable[[], tuple[int, float, bool]]) -> tuple[int, float, bool]:
    """Run ``fn`` (returns work, seconds, ok) ``repeats`` times; keep the fastest."""
    best: tuple[int, float, bool] | None = None
    for _ in range(repeats):
        gc.collect()
        r = fn()
        if best is None or r[1] < best[1]:
            best = r
    assert best is not None
    return best


# -------------------------------------------------------------------------- replaykit


def replaykit_workloads(rk: ModuleType) -> dict[str, Callable[..., tuple[int, float, bool]]]:
    """The four workloads on replaykit's executor (``rk`` is ``replaykit.reactor``)."""
    Reactor = rk.Reactor
    Environment = rk.Environment

    class Source(Reactor):  # type: ignore[misc, valid-type]
        def __init__(self, name: str, parent: Any) -> None:
            super().__init__(name, parent)
            self.n = 0
            self.tick = self.timer("tick", 0, 100 * MS)
            self.out = self.output("out")
            self.reaction(self.on_tick, triggers=[self.tick], effects=[self.out])

        def on_tick(self) -> None:
            self.n += 1
            self.out.set(self.n)

    class Stage(Reactor):  # type: ignore[misc, valid-type]
        def __init__(self, name: str, parent: Any) -> None:
            super().__init__(name, parent)
            self.inp = self.input("inp")
            self.out = self.output("out")
            self.reaction(self.on_input, triggers=[self.inp], effects=[self.out])

        def on_input(self) -> None:
            self.out.set(self.inp.value + 1)

    class Sink(Reactor):  # type: ignore[misc, valid-type]
        def __init__(self, name: str, parent: Any) -> None:
            super().__init__(name, parent)
            self.last = None
            self.inp = self.input("inp")
            self.reaction(self.on_input, triggers=[self.inp])

        def on_input(self) -> None:
            self.last = self.inp.value

    class Chain(Reactor):  # type: ignore[misc, valid-type]
        def __init__(self) -> None:
            super().__init__("main")
            self.source = Source("source", self)
            stages = [Stage(f"stage{i}", self) for i in range(3)]
            self.sink = Sink("sink", self)
            links: list[Any] = [self.source, *stages, self.sink]
            for a, b in itertools.pairwise(links):
                self.connect(a.out, b.inp)

    def chain(ticks: int) -> tuple[int, float, bool]:
        main = Chain()
        env = Environment(main, timeout=100 * MS * (ticks - 1), fast=True)
        t0 = _clock()
        env.run()
        dt = _clock() - t0
        return env.reactions_executed, dt, main.sink.last == ticks + 3

    class Ping(Reactor):  # type: ignore[misc, valid-type]
        def __init__(self, name: str, parent: Any, count: int) -> None:
            super().__init__(name, parent)
            self.pings_left = count
            self.serve = self.logical_action("serve")
            self.send = self.output("send")
            self.receive = self.input("receive")
            self.reaction(self.on_startup, triggers=[self.startup], effects=[self.serve])
            self.reaction(self.on_serve, triggers=[self.serve], effects=[self.send])
            self.reaction(self.on_receive, triggers=[self.receive], effects=[self.serve])

        def on_startup(self) -> None:
            self.serve.schedule()

        def on_serve(self) -> None:
            self.send.set(self.pings_left)
            self.pings_left -= 1

        def on_receive(self) -> None:
            if self.pings_left > 0:
                self.serve.schedule()
            else:
                self.request_stop()

    class Pong(Reactor):  # type: ignore[misc, valid-type]
        def __init__(self, name: str, parent: Any) -> None:
            super().__init__(name, parent)
            self.count = 0
            self.receive = self.input("receive")
            self.send = self.output("send")
            self.reaction(self.on_receive, triggers=[self.receive], effects=[self.send])

        def on_receive(self) -> None:
            self.count += 1
            self.send.set(self.receive.value)

    class PingPong(Reactor):  # type: ignore[misc, valid-type]
        def __init__(self, count: int) -> None:
            super().__init__("main")
            self.ping = Ping("ping", self, count)
            self.pong = Pong("pong", self)
            self.connect(self.ping.send, self.pong.receive)
            self.connect(self.pong.send, self.ping.receive)

    def pingpong(pings: int) -> tuple[int, float, bool]:
        main = PingPong(pings)
        env = Environment(main, fast=True)
        t0 = _clock()
        env.run()
        dt = _clock() - t0
        return env.reactions_executed, dt, main.pong.count == pings

    class Leaf(Reactor):  # type: ignore[misc, valid-type]
        def __init__(self, name: str, parent: Any) -> None:
            super().__init__(name, parent)
            self.count = 0
            self.tick = self.timer("tick", 0, 100 * MS)
            self.reaction(self.on_tick, triggers=[self.tick])

        def on_tick(self) -> None:
            self.count += 1

    class Timers(Reactor):  # type: ignore[misc, valid-type]
        def __init__(self, n: int) -> None:
            super().__init__("main")
            self.leaves = [Leaf(f"leaf{i}", self) for i in range(n)]

    def timers(n: int, tags: int) -> tuple[int, float, bool]:
        main = Timers(n)
        env = Environment(main, timeout=100 * MS * (tags - 1), fast=True)
        t0 = _clock()
        env.run()
        dt = _clock() - t0
        ok = env.reactions_executed == n * tags and all(x.count == tags for x in main.leaves)
        return env.reactions_executed, dt, ok

    def build(programs: int) -> tuple[int, float, bool]:
        ok = True
        t0 = _clock()
        for _ in range(programs):
            main = Chain()
            Environment(main, timeout=100 * MS * 9, fast=True).run()
            ok = ok and main.sink.last == 13
        return programs, _clock() - t0, ok

    return {"chain": chain, "pingpong": pingpong, "timers": timers, "build": build}


# ---------------------------------------------------------------------------- xronos


def xronos_workloads(xronos: ModuleType) -> dict[str, Callable[..., tuple[int, float, bool]]]:
    """The four workloads on xronos (a reaction returns its handler; see its docs)."""
    td = datetime.timedelta
    counter = {"reactions": 0}
    Reactor: Any = xronos.Reactor

    class Source(Reactor):
        tick = xronos.PeriodicTimerDeclaration(period=td(milliseconds=100))
        out = xronos.OutputPortDeclaration()

        def __init__(self) -> None:
            super().__init__()
            self.n = 0

        @xronos.reaction
        def on_tick(self, ctx: Any) -> Callable[[], None]:
            ctx.add_trigger(self.tick)
            out = ctx.add_effect(self.out)

            def handler() -> None:
                self.n += 1
                out.set(self.n)

            return handler

    class Stage(Reactor):
        inp = xronos.InputPortDeclaration()
        out = xronos.OutputPortDeclaration()

        @xronos.reaction
        def on_input(self, ctx: Any) -> Callable[[], None]:
            inp = ctx.add_trigger(self.inp)
            out = ctx.add_effect(self.out)

            def handler() -> None:
                out.set(inp.get() + 1)

            return handler

    class Sink(Reactor):
        inp = xronos.InputPortDeclaration()

        def __init__(self) -> None:
            super().__init__()
            self.last = None

        @xronos.reaction
        def on_input(self, ctx: Any) -> Callable[[], None]:
            inp = ctx.add_trigger(self.inp)

            def handler() -> None:
                self.last = inp.get()

            return handler

    def make_chain(ticks: int) -> tuple[Any, Any]:
        env = xronos.Environment(fast=True, timeout=td(milliseconds=100 * (ticks - 1)))
        links: list[Any] = [env.create_reactor("source", Source)]
        links += [env.create_reactor(f"stage{i}", Stage) for i in range(3)]
        links.append(env.create_reactor("sink", Sink))
        for a, b in itertools.pairwise(links):
            env.connect(a.out, b.inp)
        return env, links[-1]

    def chain(ticks: int) -> tuple[int, float, bool]:
        env, sink = make_chain(ticks)
        t0 = _clock()
        env.execute()
        dt = _clock() - t0
        return 5 * ticks, dt, sink.last == ticks + 3

    class Ping(Reactor):
        serve = xronos.ProgrammableTimerDeclaration()
        send = xronos.OutputPortDeclaration()
        receive = xronos.InputPortDeclaration()

        def __init__(self, count: int) -> None:
            super().__init__()
            self.pings_left = count

        @xronos.reaction
        def on_startup(self, ctx: Any) -> Callable[[], None]:
            ctx.add_trigger(self.startup)
            serve = ctx.add_effect(self.serve)

            def handler() -> None:
                counter["reactions"] += 1
                serve.schedule(None)

            return handler

        @xronos.reaction
        def on_serve(self, ctx: Any) -> Callable[[], None]:
            ctx.add_trigger(self.serve)
            send = ctx.add_effect(self.send)

            def handler() -> None:
                send.set(self.pings_left)
                self.pings_left -= 1

            return handler

        @xronos.reaction
        def on_receive(self, ctx: Any) -> Callable[[], None]:
            ctx.add_trigger(self.receive)
            serve = ctx.add_effect(self.serve)
            stop = ctx.add_effect(self.shutdown)

            def handler() -> None:
                if self.pings_left > 0:
                    serve.schedule(None)
                else:
                    stop.trigger_shutdown()

            return handler

    class Pong(Reactor):
        receive = xronos.InputPortDeclaration()
        send = xronos.OutputPortDeclaration()

        def __init__(self) -> None:
            super().__init__()
            self.count = 0

        @xronos.reaction
        def on_receive(self, ctx: Any) -> Callable[[], None]:
            receive = ctx.add_trigger(self.receive)
            send = ctx.add_effect(self.send)

            def handler() -> None:
                self.count += 1
                send.set(receive.get())

            return handler

    def pingpong(pings: int) -> tuple[int, float, bool]:
        env = xronos.Environment(fast=True)
        ping = env.create_reactor("ping", Ping, pings)
        pong = env.create_reactor("pong", Pong)
        env.connect(ping.send, pong.receive)
        env.connect(pong.send, ping.receive)
        counter["reactions"] = 0
        t0 = _clock()
        env.execute()
        dt = _clock() - t0
        return 3 * pings + counter["reactions"], dt, pong.count == pings

    class Leaf(Reactor):
        tick = xronos.PeriodicTimerDeclaration(period=td(milliseconds=100))

        def __init__(self) -> None:
            super().__init__()
            self.count = 0

        @xronos.reaction
        def on_tick(self, ctx: Any) -> Callable[[], None]:
            ctx.add_trigger(self.tick)

            def handler() -> None:
                self.count += 1

            return handler

    def timers(n: int, tags: int) -> tuple[int, float, bool]:
        env = xronos.Environment(fast=True, timeout=td(milliseconds=100 * (tags - 1)))
        leaves = [env.create_reactor(f"leaf{i}", Leaf) for i in range(n)]
        t0 = _clock()
        env.execute()
        dt = _clock() - t0
        return n * tags, dt, all(x.count == tags for x in leaves)

    def build(programs: int) -> tuple[int, float, bool]:
        ok = True
        t0 = _clock()
        for _ in range(programs):
            env, sink = make_chain(10)
            env.execute()
            ok = ok and sink.last == 13
        return programs, _clock() - t0, ok

    return {"chain": chain, "pingpong": pingpong, "timers": timers, "build": build}


# ----------------------------------------------------------------------------- simpy


def simpy_workloads(simpy: ModuleType) -> dict[str, Callable[..., tuple[int, float, bool]]]:
    """The four workloads on SimPy; time unit 1 ms, a reaction is a process resumption."""

    class Link:
        """A port: the producer succeeds the pending event and arms a fresh one."""

        __slots__ = ("env", "event")

        def __init__(self, env: Any) -> None:
            self.env = env
            self.event = env.event()

        def send(self, value: Any) -> None:
            event, self.event = self.event, self.env.event()
            event.succeed(value)

    def stage(link_in: Link, link_out: Link) -> Any:
        while True:
            value = yield link_in.event
            link_out.send(value + 1)

    def build_chain(ticks: int) -> tuple[Any, dict[str, Any]]:
        env = simpy.Environment()
        links = [Link(env) for _ in range(4)]
        sink: dict[str, Any] = {"last": None}

        def source() -> Any:
            n = 0
            while True:
                n += 1
                links[0].send(n)
                if n == ticks:
                    return
                yield env.timeout(100)

        def consume() -> Any:
            while True:
                sink["last"] = yield links[3].event

        for a, b in itertools.pairwise(links):
            env.process(stage(a, b))
        env.process(consume())
        env.process(source())
        return env, sink

    def chain(ticks: int) -> tuple[int, float, bool]:
        env, sink = build_chain(ticks)
        t0 = _clock()
        env.run()
        dt = _clock() - t0
        return 5 * ticks, dt, sink["last"] == ticks + 3

    def pingpong(pings: int) -> tuple[int, float, bool]:
        env = simpy.Environment()
        to_pong, to_ping = Link(env), Link(env)
        state = {"pongs": 0}

        def ping() -> Any:
            left = pings
            while left > 0:
                yield env.timeout(0)  # the serve action: next microstep
                to_pong.send(left)
                left -= 1
                yield to_ping.event

        def pong() -> Any:
            while True:
                value = yield to_pong.event
                state["pongs"] += 1
                to_ping.send(value)

        env.process(pong())
        done = env.process(ping())
        t0 = _clock()
        env.run(until=done)
        dt = _clock() - t0
        return 3 * pings, dt, state["pongs"] == pings

    def timers(n: int, tags: int) -> tuple[int, float, bool]:
        env = simpy.Environment()
        counts = [0] * n

        def leaf(i: int) -> Any:
            while True:
                counts[i] += 1
                yield env.timeout(100)

        for i in range(n):
            env.process(leaf(i))
        t0 = _clock()
        env.run(until=100 * (tags - 1) + 1)
        dt = _clock() - t0
        return n * tags, dt, all(c == tags for c in counts)

    def build(programs: int) -> tuple[int, float, bool]:
        ok = True
        t0 = _clock()
        for _ in range(programs):
            env, sink = build_chain(10)
            env.run()
            ok = ok and sink["last"] == 13
        return programs, _clock() - t0, ok

    return {"chain": chain, "pingpong": pingpong, "timers": timers, "build": build}


# ----------------------------------------------------------------------------- floor


def heapq_floor(events: int) -> tuple[int, float, bool]:
    """The cheapest discrete-event loop in Python: pop, call, push the successor."""
    count = [0]

    def callback() -> None:
        count[0] += 1

    heap: list[tuple[int, int, Callable[[], None]]] = [(i, i, callback) for i in range(5)]
    heapq.heapify(heap)
    pop, push = heapq.heappop, heapq.heappush
    t0 = _clock()
    for seq in range(5, events + 5):
        t, _, fn = pop(heap)
        fn()
        push(heap, (t + 5, seq, fn))
    dt = _clock() - t0
    return events, dt, count[0] == events


# ---------------------------------------------------------------------------- driver

SIZES = {
    "full": {
        "chain": 100_000,
        "pings": 200_000,
        "timers": 1_000,
        "tags": 100,
        "programs": 1_000,
        "floor": 1_000_000,
        "repeats": 3,
    },
    "quick": {
        "chain": 10_000,
        "pings": 20_000,
        "timers": 1_000,
        "tags": 10,
        "programs": 100,
        "floor": 200_000,
        "repeats": 1,
    },
}

WORKLOADS = {
    "chain": "a. 5-reactor chain, 100 ms timer",
    "pingpong": "b. Savina PingPong",
    "timers": "c. 1,000 timers in one tag",
    "build": "d. build + run 10-tick chain",
    "floor": "heapq loop (floor)",
}


def load_peer(name: str) -> tuple[ModuleType | None, str]:
    try:
        module = importlib.import_module(name)
    except Exception as e:  # an installed but broken peer is skipped, not fatal
        return None, f"{name} not importable ({type(e).__name__}: {e})"
    return module, str(getattr(module, "__version__", ""))


def run_all(sizes: dict[str, int], rk: ModuleType, log: Callable[[str], None]) -> list[Result]:
    backends: dict[str, dict[str, Callable[..., tuple[int, float, bool]]] | str] = {
        "replaykit": replaykit_workloads(rk)
    }
    xr, xr_note = load_peer("xronos")
    backends["xronos"] = xronos_workloads(xr) if xr is not None else xr_note
    sp, sp_note = load_peer("simpy")
    backends["simpy"] = simpy_workloads(sp) if sp is not None else sp_note
    args: dict[str, tuple[int, ...]] = {
        "chain": (sizes["chain"],),
        "pingpong": (sizes["pings"],),
        "timers": (sizes["timers"], sizes["tags"]),
        "build": (sizes["programs"],),
    }
    results: list[Result] = []
    for workload, wargs in args.items():
        for backend, impl in backends.items():
            if isinstance(impl, str):
                results.append(Result(workload, backend, None, "", 0, 0.0, False, impl))
                continue
            log(f"{workload} on {backend} ...")
            work, dt, ok = best_of(sizes["repeats"], functools.partial(impl[workload], *wargs))
            if workload == "build":
                results.append(
                    Result(workload, backend, 1000 * dt / work, "ms/program", work, dt, ok)
                )
            else:
                results.append(Result(workload, backend, work / dt, "reactions/s", work, dt, ok))
    log("heapq floor ...")
    work, dt, ok = best_of(sizes["repeats"], functools.partial(heapq_floor, sizes["floor"]))
    results.append(Result("floor", "python heapq", work / dt, "events/s", work, dt, ok))
    return results


def targets() -> list[Target]:
    def rate(workload: str, floor: float) -> Callable[[dict[str, Result]], bool | None]:
        def check(r: dict[str, Result]) -> bool | None:
            v = r[f"{workload}/replaykit"].value
            return None if v is None else v >= floor

        return check

    def vs(workload: str, peer: str, factor: float) -> Callable[[dict[str, Result]], bool | None]:
        def check(r: dict[str, Result]) -> bool | None:
            ours, theirs = r[f"{workload}/replaykit"].value, r[f"{workload}/{peer}"].value
            return None if ours is None or theirs is None else ours >= factor * theirs

        return check

    def at_most(workload: str, ceiling: float) -> Callable[[dict[str, Result]], bool | None]:
        def check(r: dict[str, Result]) -> bool | None:
            v = r[f"{workload}/replaykit"].value
            return None if v is None else v <= ceiling

        return check

    return [
        Target("chain", ">= 2.0 M reactions/s", rate("chain", 2.0e6)),
        Target("chain", ">= 1.5x xronos", vs("chain", "xronos", 1.5)),
        Target("pingpong", ">= 2.0 M reactions/s", rate("pingpong", 2.0e6)),
        Target("timers", ">= 1.0 M reactions/s", rate("timers", 1.0e6)),
        Target("build", "<= 0.3 ms/program", at_most("build", 0.3)),
    ]


def ratio(results: dict[str, Result], workload: str, peer: str) -> float | None:
    """How many times better replaykit is than ``peer`` (>1: replaykit is faster)."""
    ours = results.get(f"{workload}/replaykit")
    theirs = results.get(f"{workload}/{peer}")
    if ours is None or theirs is None or ours.value is None or theirs.value is None:
        return None
    if workload == "build":  # a time: smaller is better
        return theirs.value / ours.value
    return ours.value / theirs.value


def fmt_value(r: Result) -> str:
    if r.value is None:
        return "skipped"
    if r.unit == "ms/program":
        return f"{r.value:.3f} ms/program"
    return f"{r.value / 1e6:.3f} M {r.unit}"


def render(results: list[Result], tgts: list[Target], header: str) -> None:
    by_key = {f"{r.workload}/{r.backend}": r for r in results}
    marks: dict[str, list[str]] = {}
    verdicts: dict[str, bool | None] = {}
    for t in tgts:
        verdict = t.check(by_key)
        verdicts[t.text + t.workload] = verdict
        mark = {True: "PASS", False: "MISS", None: "n/a"}[verdict]
        marks.setdefault(t.workload, []).append(f"{t.text}: {mark}")
    rows: list[list[str]] = []
    for r in results:
        x = ratio(by_key, r.workload, "xronos") if r.backend == "replaykit" else None
        s = ratio(by_key, r.workload, "simpy") if r.backend == "replaykit" else None
        rows.append(
            [
                WORKLOADS[r.workload] if r.backend in ("replaykit", "python heapq") else "",
                r.backend,
                fmt_value(r) if r.ok else f"{fmt_value(r)} (WRONG RESULT)",
                "" if x is None else f"{x:.2f}x",
                "" if s is None else f"{s:.2f}x",
                "; ".join(marks.get(r.workload, [])) if r.backend == "replaykit" else r.note,
            ]
        )
    columns = ["workload", "backend", "measured", "vs xronos", "vs simpy", "target / note"]
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        print(header)
        widths = [max(len(c), *(len(row[i]) for row in rows)) for i, c in enumerate(columns)]
        print("  ".join(c.ljust(w) for c, w in zip(columns, widths)))
        for row in rows:
            print("  ".join(v.ljust(w) for v, w in zip(row, widths)))
        return
    table = Table(title=header, title_justify="left")
    for c in columns:
        table.add_column(c, justify="right" if c.startswith(("measured", "vs")) else "left")
    for row in rows:
        row[-1] = row[-1].replace("PASS", "[green]PASS[/]").replace("MISS", "[red]MISS[/]")
        table.add_row(*row)
    Console(width=160).print(table)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="reduced sizes, one repeat")
    parser.add_argument("--json", action="store_true", help="print results as JSON")
    parser.add_argument("--replaykit", metavar="PATH", help="benchmark the replaykit under PATH")
    parser.add_argument("--cpu", action="store_true", help="time with process CPU time")
    args = parser.parse_args(argv)
    if args.cpu:
        global _clock
        _clock = time.process_time
    root = Path(args.replaykit) if args.replaykit else Path(__file__).resolve().parents[2]
    sys.path.insert(0, str(root))
    rk = importlib.import_module("replaykit.reactor")
    sizes = SIZES["quick" if args.quick else "full"]

    def log(message: str) -> None:
        if not args.json:
            print(message, file=sys.stderr, flush=True)

    results = run_all(sizes, rk, log)
    tgts = targets()
    by_key = {f"{r.workload}/{r.backend}": r for r in results}
    header = (
        f"replaykit executor ({Path(str(rk.__file__)).parent}) vs peers; "
        f"{'quick' if args.quick else 'full'} run, best of {sizes['repeats']}"
        f"{', CPU time' if args.cpu else ''}; "
        f"Python {platform.python_version()} on {platform.machine()}"
    )
    if args.json:
        print(
            json.dumps(
                {
                    "header": header,
                    "sizes": sizes,
                    "results": [asdict(r) for r in results],
                    "ratios": {
                        w: {p: ratio(by_key, w, p) for p in ("xronos", "simpy")}
                        for w in ("chain", "pingpong", "timers", "build")
                    },
                    "targets": [
                        {"workload": t.workload, "target": t.text, "pass": t.check(by_key)}
                        for t in tgts
                    ],
                },
                indent=2,
            )
        )
    else:
        render(results, tgts, header)
    return 0 if all(r.ok for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
