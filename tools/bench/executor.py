"""Benchmark the replaykit executor against xronos and SimPy on four workloads.

Run from anywhere::

    python tools/bench/executor.py            # full run (a few minutes)
    python tools/bench/executor.py --quick    # reduced sizes, 5 rounds
    python tools/bench/executor.py --json     # machine-readable results

Workloads, each implemented the same way on every engine (bodies do the same arithmetic,
and each run checks its result so a broken port cannot look fast):

a. chain: a timer (100 ms) drives a chain of 5 reactors, source -> 3 stages -> sink;
   100,000 ticks in fast mode. Reactions/s.
b. pingpong: Savina PingPong, 200,000 pings (serve action, ping, pong). Reactions/s.
c. timers: 1,000 timers each triggering one reaction, all in one tag; 100 such tags.
   Reactions/s.
d. build: construct, assemble and run a 10-tick 5-reactor chain, 1,000 times. ms/program.

How it measures (``_harness.py``): every round is timed by CPU time and by the wall clock;
the engines alternate round by round on each workload (at least 5 rounds); the figures are
the median and the minimum; a ratio is the median of the per-round ratios of CPU time; the
load average is printed at the start and the end.

Engines: ``replaykit`` is the build this checkout imports (mypyc-compiled if it was built
so, see ``setup.py``); when that is the compiled build, ``replaykit-py`` is the same
sources run as pure Python, loaded beside it in this process, so the two builds are
compared under the same conditions. SimPy has no reactors: a reaction is a process
resumption, a port a one-shot event handed from producer to consumer, a zero-delay action
``timeout(0)``; it always runs in virtual time, which is what fast mode is. xronos runs its
C++ runtime with Python handlers in fast mode; its figures include its assembly, which
happens inside ``execute()``.

A pure-Python heapq loop (pop an event, call it, push its successor) is printed as a floor.

``--replaykit PATH`` benchmarks the replaykit found under PATH instead of this checkout.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import heapq
import importlib
import itertools
import json
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from _harness import (
    MIN_ROUNDS,
    Figure,
    Load,
    Sample,
    Stopwatch,
    alternate,
    paired_ratio,
    table,
)

MS = 1_000_000  # ns


# -------------------------------------------------------------------------- replaykit


def replaykit_workloads(rk: ModuleType) -> dict[str, Callable[..., Sample]]:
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

    def chain(ticks: int) -> Sample:
        main = Chain()
        env = Environment(main, timeout=100 * MS * (ticks - 1), fast=True)
        with Stopwatch() as sw:
            env.run()
        return Sample(env.reactions_executed, sw.wall, sw.cpu, main.sink.last == ticks + 3)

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

    def pingpong(pings: int) -> Sample:
        main = PingPong(pings)
        env = Environment(main, fast=True)
        with Stopwatch() as sw:
            env.run()
        return Sample(env.reactions_executed, sw.wall, sw.cpu, main.pong.count == pings)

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

    def timers(n: int, tags: int) -> Sample:
        main = Timers(n)
        env = Environment(main, timeout=100 * MS * (tags - 1), fast=True)
        with Stopwatch() as sw:
            env.run()
        ok = env.reactions_executed == n * tags and all(x.count == tags for x in main.leaves)
        return Sample(env.reactions_executed, sw.wall, sw.cpu, ok)

    def build(programs: int) -> Sample:
        ok = True
        with Stopwatch() as sw:
            for _ in range(programs):
                main = Chain()
                Environment(main, timeout=100 * MS * 9, fast=True).run()
                ok = ok and main.sink.last == 13
        return Sample(programs, sw.wall, sw.cpu, ok)

    return {"chain": chain, "pingpong": pingpong, "timers": timers, "build": build}


# ---------------------------------------------------------------------------- xronos


def xronos_workloads(xronos: ModuleType) -> dict[str, Callable[..., Sample]]:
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

    def chain(ticks: int) -> Sample:
        env, sink = make_chain(ticks)
        with Stopwatch() as sw:
            env.execute()
        return Sample(5 * ticks, sw.wall, sw.cpu, sink.last == ticks + 3)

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

    def pingpong(pings: int) -> Sample:
        env = xronos.Environment(fast=True)
        ping = env.create_reactor("ping", Ping, pings)
        pong = env.create_reactor("pong", Pong)
        env.connect(ping.send, pong.receive)
        env.connect(pong.send, ping.receive)
        counter["reactions"] = 0
        with Stopwatch() as sw:
            env.execute()
        return Sample(3 * pings + counter["reactions"], sw.wall, sw.cpu, pong.count == pings)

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

    def timers(n: int, tags: int) -> Sample:
        env = xronos.Environment(fast=True, timeout=td(milliseconds=100 * (tags - 1)))
        leaves = [env.create_reactor(f"leaf{i}", Leaf) for i in range(n)]
        with Stopwatch() as sw:
            env.execute()
        return Sample(n * tags, sw.wall, sw.cpu, all(x.count == tags for x in leaves))

    def build(programs: int) -> Sample:
        ok = True
        with Stopwatch() as sw:
            for _ in range(programs):
                env, sink = make_chain(10)
                env.execute()
                ok = ok and sink.last == 13
        return Sample(programs, sw.wall, sw.cpu, ok)

    return {"chain": chain, "pingpong": pingpong, "timers": timers, "build": build}


# ----------------------------------------------------------------------------- simpy


def simpy_workloads(simpy: ModuleType) -> dict[str, Callable[..., Sample]]:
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

    def chain(ticks: int) -> Sample:
        env, sink = build_chain(ticks)
        with Stopwatch() as sw:
            env.run()
        return Sample(5 * ticks, sw.wall, sw.cpu, sink["last"] == ticks + 3)

    def pingpong(pings: int) -> Sample:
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
        with Stopwatch() as sw:
            env.run(until=done)
        return Sample(3 * pings, sw.wall, sw.cpu, state["pongs"] == pings)

    def timers(n: int, tags: int) -> Sample:
        env = simpy.Environment()
        counts = [0] * n

        def leaf(i: int) -> Any:
            while True:
                counts[i] += 1
                yield env.timeout(100)

        for i in range(n):
            env.process(leaf(i))
        with Stopwatch() as sw:
            env.run(until=100 * (tags - 1) + 1)
        return Sample(n * tags, sw.wall, sw.cpu, all(c == tags for c in counts))

    def build(programs: int) -> Sample:
        ok = True
        with Stopwatch() as sw:
            for _ in range(programs):
                env, sink = build_chain(10)
                env.run()
                ok = ok and sink["last"] == 13
        return Sample(programs, sw.wall, sw.cpu, ok)

    return {"chain": chain, "pingpong": pingpong, "timers": timers, "build": build}


# ----------------------------------------------------------------------------- floor


def heapq_floor(events: int) -> Sample:
    """The cheapest discrete-event loop in Python: pop, call, push the successor."""
    count = [0]

    def callback() -> None:
        count[0] += 1

    heap: list[tuple[int, int, Callable[[], None]]] = [(i, i, callback) for i in range(5)]
    heapq.heapify(heap)
    pop, push = heapq.heappop, heapq.heappush
    with Stopwatch() as sw:
        for seq in range(5, events + 5):
            t, _, fn = pop(heap)
            fn()
            push(heap, (t + 5, seq, fn))
    return Sample(events, sw.wall, sw.cpu, count[0] == events)


# ---------------------------------------------------------------------------- driver

SIZES = {
    "full": {
        "chain": 100_000,
        "pings": 200_000,
        "timers": 1_000,
        "tags": 100,
        "programs": 1_000,
        "floor": 1_000_000,
        "rounds": 7,
    },
    "quick": {
        "chain": 10_000,
        "pings": 20_000,
        "timers": 1_000,
        "tags": 10,
        "programs": 100,
        "floor": 200_000,
        "rounds": MIN_ROUNDS,
    },
}

WORKLOADS = {
    "chain": "a. 5-reactor chain, 100 ms timer",
    "pingpong": "b. Savina PingPong",
    "timers": "c. 1,000 timers in one tag",
    "build": "d. build + run 10-tick chain",
}

#: The issue's targets: (workload, text, check of (replaykit's figure, its speed-ups)).
TARGETS: list[tuple[str, str, Callable[[Figure, dict[str, float]], bool | None]]] = [
    ("chain", ">= 2.0 M reactions/s CPU", lambda f, x: f.rate() >= 2.0e6),
    ("chain", ">= 1.5x xronos", lambda f, x: x["xronos"] >= 1.5 if "xronos" in x else None),
    ("pingpong", ">= 1.5x xronos", lambda f, x: x["xronos"] >= 1.5 if "xronos" in x else None),
    ("timers", ">= 1.0 M reactions/s CPU", lambda f, x: f.rate() >= 1.0e6),
    ("build", "<= 0.3 ms/program CPU", lambda f, x: f.per_work() <= 0.3e-3),
]


def load_peer(name: str) -> tuple[ModuleType | None, str]:
    try:
        module = importlib.import_module(name)
    except Exception as e:  # an installed but broken peer is skipped, not fatal
        return None, f"{name} not importable ({type(e).__name__}: {e})"
    from importlib.metadata import PackageNotFoundError, version

    try:
        return module, version(name)
    except PackageNotFoundError:
        return module, str(getattr(module, "__version__", "?"))


def compiled(rk: ModuleType) -> bool:
    """Whether ``rk`` (``replaykit.reactor``) runs mypyc-compiled modules."""
    scheduler = sys.modules[rk.Environment.__module__]
    return Path(str(scheduler.__file__)).suffix in (".so", ".pyd")


def pure_copy(rk: ModuleType) -> ModuleType:
    """The executor's ``.py`` sources as pure Python, as a package of another name
    (``replaykit.errors`` comes along: the executor imports nothing else)."""
    src = Path(str(rk.__file__)).parent
    root = Path(tempfile.mkdtemp(prefix="rk-py-"))
    pkg = root / "replaykit_py"
    (pkg / "reactor").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    shutil.copy(src.parent / "errors.py", pkg / "errors.py")
    for f in src.glob("*.py"):
        shutil.copy(f, pkg / "reactor" / f.name)
    sys.path.insert(0, str(root))
    module = importlib.import_module("replaykit_py.reactor")
    assert not compiled(module)
    return module


def engines(rk: ModuleType) -> tuple[dict[str, dict[str, Callable[..., Sample]]], list[str]]:
    """Every engine's workloads, and notes on the engines that are missing."""
    out: dict[str, dict[str, Callable[..., Sample]]] = {"replaykit": replaykit_workloads(rk)}
    notes: list[str] = []
    if compiled(rk):
        out["replaykit-py"] = replaykit_workloads(pure_copy(rk))
    for name, make in (("xronos", xronos_workloads), ("simpy", simpy_workloads)):
        module, note = load_peer(name)
        if module is None:
            notes.append(note)
        else:
            out[name] = make(module)
            notes.append(f"{name} {note}")
    return out, notes


def run_all(
    sizes: dict[str, int], rk: ModuleType, log: Callable[[str], None]
) -> tuple[dict[str, dict[str, Figure]], Figure, list[str]]:
    impls, notes = engines(rk)
    args: dict[str, tuple[int, ...]] = {
        "chain": (sizes["chain"],),
        "pingpong": (sizes["pings"],),
        "timers": (sizes["timers"], sizes["tags"]),
        "build": (sizes["programs"],),
    }
    results: dict[str, dict[str, Figure]] = {}
    for workload, wargs in args.items():
        log(f"{workload}:")
        results[workload] = alternate(
            {name: functools.partial(impl[workload], *wargs) for name, impl in impls.items()},
            sizes["rounds"],
            log,
        )
    log("heapq floor")
    floor = alternate({"floor": functools.partial(heapq_floor, sizes["floor"])}, sizes["rounds"])
    return results, floor["floor"], notes


def speedups(figures: dict[str, Figure]) -> dict[str, float]:
    """replaykit's speed-up over every other engine (>1: replaykit is faster), paired."""
    ours = figures["replaykit"]
    return {name: paired_ratio(f, ours) for name, f in figures.items() if name != "replaykit"}


def rate_text(f: Figure, workload: str, clock: str, stat: str) -> str:
    if workload == "build":
        return f"{f.per_work(clock, stat) * 1e3:.3f} ms"
    return f"{f.rate(clock, stat) / 1e6:.3f} M/s"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="reduced sizes, 5 rounds")
    parser.add_argument("--rounds", type=int, help=f"rounds per workload (at least {MIN_ROUNDS})")
    parser.add_argument("--json", action="store_true", help="print results as JSON")
    parser.add_argument("--replaykit", metavar="PATH", help="benchmark the replaykit under PATH")
    args = parser.parse_args(argv)
    if args.replaykit:
        sys.path.insert(0, str(Path(args.replaykit)))
    rk = importlib.import_module("replaykit.reactor")
    sizes = dict(SIZES["quick" if args.quick else "full"])
    if args.rounds:
        sizes["rounds"] = max(args.rounds, MIN_ROUNDS)

    def log(message: str) -> None:
        if not args.json:
            print(message, file=sys.stderr, flush=True)

    load = Load()
    results, floor, notes = run_all(sizes, rk, log)
    load.end()
    build = "mypyc-compiled" if compiled(rk) else "pure Python"
    header = (
        f"replaykit executor ({Path(str(rk.__file__)).parent}, {build}) vs peers; "
        f"{'quick' if args.quick else 'full'} run, {sizes['rounds']} alternating rounds; "
        f"{load.text()}"
    )
    ok = floor.ok and all(f.ok for fs in results.values() for f in fs.values())
    verdicts = []
    for workload, text, check in TARGETS:
        figs = results[workload]
        verdicts.append((workload, text, check(figs["replaykit"], speedups(figs))))
    if args.json:
        print(
            json.dumps(
                {
                    "header": header,
                    "load": load.to_json(),
                    "build": build,
                    "sizes": sizes,
                    "notes": notes,
                    "results": {
                        w: {name: f.to_json() for name, f in figs.items()}
                        for w, figs in results.items()
                    },
                    "speedups_cpu": {w: speedups(figs) for w, figs in results.items()},
                    "floor": floor.to_json(),
                    "targets": [{"workload": w, "target": t, "pass": v} for w, t, v in verdicts],
                },
                indent=2,
            )
        )
        return 0 if ok else 1
    rows: list[list[str]] = []
    for workload, figs in results.items():
        ups = speedups(figs)
        marks = "; ".join(
            f"{t}: {dict([(True, 'PASS'), (False, 'MISS'), (None, 'n/a')])[v]}"
            for w, t, v in verdicts
            if w == workload
        )
        for name, f in figs.items():
            rows.append(
                [
                    WORKLOADS[workload] if name == "replaykit" else "",
                    name,
                    *(
                        rate_text(f, workload, c, s)
                        for c, s in (("cpu", "median"), ("cpu", "min"), ("wall", "median"))
                    ),
                    "" if name != "replaykit" else f"{ups.get('xronos', float('nan')):.2f}x",
                    "" if name != "replaykit" else f"{ups.get('simpy', float('nan')):.2f}x",
                    ("" if f.ok else "WRONG RESULT ") + (marks if name == "replaykit" else ""),
                ]
            )
        if "replaykit-py" in figs:
            rows.append(
                ["", "  compiled vs pure", "", "", "", f"{ups['replaykit-py']:.2f}x", "", ""]
            )
    rows.append(
        [
            "heapq loop (floor)",
            "python",
            f"{floor.rate() / 1e6:.3f} M ev/s",
            f"{floor.rate('cpu', 'min') / 1e6:.3f} M ev/s",
            f"{floor.rate('wall') / 1e6:.3f} M ev/s",
            "",
            "",
            "",
        ]
    )
    table(
        header,
        [
            "workload",
            "engine",
            "cpu median",
            "cpu best",
            "wall median",
            "vs xronos",
            "vs simpy",
            "target",
        ],
        rows,
        "speed-ups are medians of per-round CPU-time ratios (>1: replaykit faster); "
        + "; ".join(notes),
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
