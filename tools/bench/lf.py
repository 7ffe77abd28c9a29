"""Benchmark: the paper authors' StopSign.lf on replaykit, beside the built-in coach.

- parsing and building StopSign.lf (target <= 50 ms): the first time in the process (the
  LF parser's tables loaded from lark's cache) and then the median of later builds;
- a full stop-sign run, fast mode (simulated clock), policy backend, in process, of the LF
  program and of replaykit's built-in coach with the same driver, deadline, latency model
  and horizon, in one run of this script (target: LF <= 2x the built-in coach);
- the same LF run recorded to MCAP, and ``verify`` of that trace.

The LF program prints what the authors' program prints (to a null stream here): that is
part of its cost. How it measures: ``_harness.py`` (CPU and wall, median and min of >= 5
rounds, load); the first build in a process is one sample by nature.

    python tools/bench/lf.py [--runs N] [--rounds R] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from _harness import (
    MIN_ROUNDS,
    Figure,
    Load,
    Sample,
    Stopwatch,
    alternate,
    paired_ratio,
    repeat,
    report,
    timed,
)

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "lf" / "agentic-driving-coach" / "src"
STOP = DATA / "StopSign.lf"
AUTHORS_DIR = "/home/asurite.ad.asu.edu/dprahlad/agentic-driving-coach/src"


class _Null(io.TextIOBase):
    def write(self, s: str) -> int:
        return len(s)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20, help="runs per round")
    ap.add_argument("--rounds", type=int, default=MIN_ROUNDS, help="rounds (at least 5)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rounds = max(args.rounds, MIN_ROUNDS)
    load = Load()

    with Stopwatch() as first_use:
        from replaykit.lf.builder import build
        from replaykit.lf.program import load as load_lf
        from replaykit.lf.runtime import Context
        from replaykit.lf.syntax import parser

        parser()

    from replaykit.coach.policy import policy_rule
    from replaykit.coach.program import build_program
    from replaykit.coach.scenario import load_scenario
    from replaykit.lf.registration import config, register_source
    from replaykit.lf.world import LiveWorld, make_backend
    from replaykit.llm import make_backend as make_coach_backend
    from replaykit.reactor import Environment, SimulatedClock
    from replaykit.reactor.native import build_name
    from replaykit.replay.verify import verify
    from replaykit.trace.recording import record

    sc = load_scenario("stop_sign")
    horizon = sc.timeout("beginner")
    world = LiveWorld(None, [(AUTHORS_DIR, str(DATA))])

    def lf_build() -> tuple[Any, Any]:
        program = load_lf(str(STOP))
        ctx = Context(program.path, program.package_dir, world)
        return build(program, ctx), ctx

    first_build = timed(lf_build)
    builds = repeat(lambda: timed(lf_build), rounds)
    loaded = load_lf(str(STOP))

    def lf_run(seed: int) -> None:
        # A build from the loaded program (its code compiled once) and a run.
        world.backend = make_backend("policy", seed=seed)
        main = build(loaded, Context(loaded.path, loaded.package_dir, world))
        Environment(main, timeout=horizon, clock=SimulatedClock()).run()

    def coach_run(seed: int) -> None:
        backend = make_coach_backend("policy", rule=policy_rule(sc), latency="llama3-8b", seed=seed)
        p = build_program(sc, "beginner", backend)
        Environment(p, timeout=p.timeout, clock=SimulatedClock()).run()

    def batch(fn: Any) -> Sample:
        with Stopwatch() as sw:
            for i in range(args.runs):
                fn(i)
        return Sample(args.runs, sw.wall, sw.cpu)

    spec = register_source(str(STOP))
    trace = os.path.join(tempfile.mkdtemp(), "stop.mcap")
    seeds = iter(range(1_000_000))

    def record_once() -> Sample:
        world.backend = make_backend("policy", seed=next(seeds))
        return timed(
            lambda: record(
                spec.id, {**config(load_lf(str(STOP)), horizon)}, trace, live=world, guard=True
            )
        )

    with contextlib.redirect_stdout(_Null()):
        for i in range(5):  # warm up
            lf_run(i)
            coach_run(i)
        runs = alternate({"lf": lambda: batch(lf_run), "coach": lambda: batch(coach_run)}, rounds)
        recorded = repeat(record_once, rounds)
    verified = repeat(lambda: Sample(1, *_wall_cpu(lambda: verify(trace).identical)), rounds)
    ratio = paired_ratio(runs["lf"], runs["coach"])
    build_ms = builds.seconds("cpu", "median") * 1e3
    rows = {
        "imports and LF parser tables (first use in a process)": _one(first_use),
        "parse + build StopSign.lf, first in process": first_build,
        "parse + build StopSign.lf": builds,
        "StopSign.lf build + run, policy, fast, in process": runs["lf"],
        "built-in coach build + same run": runs["coach"],
        "StopSign.lf recorded (guarded)": recorded,
        "verify of that trace, in process": verified,
    }
    notes = {
        "imports and LF parser tables (first use in a process)": "1 sample (first use)",
        "parse + build StopSign.lf, first in process": "1 sample; target <= 50 ms: "
        + ("PASS" if first_build.cpu <= 0.05 else "MISS"),
        "parse + build StopSign.lf": "target <= 50 ms CPU: "
        + ("PASS" if build_ms <= 50 else "MISS"),
        "StopSign.lf build + run, policy, fast, in process": f"{ratio:.2f}x the built-in coach "
        "(target <= 2x): " + ("PASS" if ratio <= 2.0 else "MISS"),
    }
    shown = {k: (v if isinstance(v, Figure) else Figure(k, [v])) for k, v in rows.items()}
    report(
        f"LF benchmark ({build_name()} executor; {args.runs} runs a round)",
        load.end(),
        shown,
        notes,
        args.json,
        {"lf_over_coach": ratio, "executor": build_name()},
        per={k: "run" for k in list(rows)[3:5]},
    )
    return 0 if all(f.ok for f in shown.values()) else 1


def _one(sw: Stopwatch) -> Sample:
    return Sample(1, sw.wall, sw.cpu)


def _wall_cpu(fn: Any) -> tuple[float, float, bool]:
    with Stopwatch() as sw:
        ok = bool(fn())
    return sw.wall, sw.cpu, ok


if __name__ == "__main__":
    sys.exit(main())
