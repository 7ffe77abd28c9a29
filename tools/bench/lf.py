"""Benchmark: the paper authors' StopSign.lf on replaykit, beside the built-in coach.

- parsing and building StopSign.lf (target <= 50 ms): the first time in the process (the
  LF parser's tables loaded from lark's cache) and then the median of later builds;
- a full stop-sign run, fast mode (simulated clock), policy backend, in process, of the LF
  program and of replaykit's built-in coach with the same driver, deadline, latency model
  and horizon, in one run of this script (target: LF <= 2x the built-in coach);
- the same LF run recorded to MCAP, and ``verify`` of that trace.

The LF program prints what the authors' program prints (to a null stream here): that is
part of its cost.

    python tools/bench/lf.py [--runs N] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "lf" / "agentic-driving-coach" / "src"
STOP = DATA / "StopSign.lf"
AUTHORS_DIR = "/home/asurite.ad.asu.edu/dprahlad/agentic-driving-coach/src"


class _Null(io.TextIOBase):
    def write(self, s: str) -> int:
        return len(s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    started = time.perf_counter()
    from replaykit.lf.builder import build
    from replaykit.lf.program import load
    from replaykit.lf.runtime import Context
    from replaykit.lf.syntax import parser

    parser()
    parser_load = time.perf_counter() - started

    from replaykit.coach.policy import policy_rule
    from replaykit.coach.program import build_program
    from replaykit.coach.scenario import load_scenario
    from replaykit.lf.registration import config, register_source
    from replaykit.lf.world import LiveWorld, make_backend
    from replaykit.llm import make_backend as make_coach_backend
    from replaykit.reactor import Environment, SimulatedClock
    from replaykit.replay.session import record
    from replaykit.replay.verify import verify

    sc = load_scenario("stop_sign")
    horizon = sc.timeout("beginner")
    world = LiveWorld(None, [(AUTHORS_DIR, str(DATA))])

    def lf_build() -> tuple[Any, Any]:
        program = load(str(STOP))
        ctx = Context(program.path, program.package_dir, world)
        return build(program, ctx), ctx

    t = time.perf_counter()
    lf_build()
    first_build = time.perf_counter() - t
    builds = []
    for _ in range(max(10, args.runs // 5)):
        t = time.perf_counter()
        lf_build()
        builds.append(time.perf_counter() - t)

    loaded = load(str(STOP))

    def lf_run(seed: int) -> None:
        # A build from the loaded program (its code compiled once) and a run.
        world.backend = make_backend("policy", seed=seed)
        main = build(loaded, Context(loaded.path, loaded.package_dir, world))
        Environment(main, timeout=horizon, clock=SimulatedClock()).run()

    def coach_run(seed: int) -> None:
        backend = make_coach_backend("policy", rule=policy_rule(sc), latency="llama3-8b", seed=seed)
        p = build_program(sc, "beginner", backend)
        Environment(p, timeout=p.timeout, clock=SimulatedClock()).run()

    lf_times, coach_times = [], []
    with contextlib.redirect_stdout(_Null()):
        for i in range(5):
            lf_run(i)
            coach_run(i)
        for i in range(args.runs):  # interleaved, so both see the same machine
            t = time.perf_counter()
            lf_run(i)
            lf_times.append(time.perf_counter() - t)
            t = time.perf_counter()
            coach_run(i)
            coach_times.append(time.perf_counter() - t)
        spec = register_source(str(STOP))
        tmp = tempfile.mkdtemp()
        trace = os.path.join(tmp, "stop.mcap")
        rec = []
        for i in range(10):
            world.backend = make_backend("policy", seed=i)
            t = time.perf_counter()
            record(spec.id, {**config(load(str(STOP)), horizon)}, trace, live=world, guard=True)
            rec.append(time.perf_counter() - t)
    ver = []
    for _ in range(10):
        t = time.perf_counter()
        assert verify(trace).identical
        ver.append(time.perf_counter() - t)
    lf_ms = statistics.median(lf_times) * 1e3
    coach_ms = statistics.median(coach_times) * 1e3
    rows = {
        "imports and LF parser tables (first use in a process)": (parser_load * 1e3, None),
        "parse + build StopSign.lf, first in process": (first_build * 1e3, 50.0),
        "parse + build StopSign.lf, median": (statistics.median(builds) * 1e3, 50.0),
        "StopSign.lf build + run, policy, fast, in process": (lf_ms, None),
        "built-in coach build + same run": (coach_ms, None),
        "StopSign.lf recorded (guarded), median": (statistics.median(rec) * 1e3, None),
        "verify of that trace, in process": (statistics.median(ver) * 1e3, None),
    }
    ratio = lf_ms / coach_ms
    load_avg = os.getloadavg()
    if args.json:
        print(
            json.dumps(
                {
                    "ms": {k: round(v, 3) for k, (v, _) in rows.items()},
                    "lf_over_coach": round(ratio, 3),
                    "load_average": load_avg,
                }
            )
        )
        return
    print(f"load average {load_avg[0]:.2f} {load_avg[1]:.2f} {load_avg[2]:.2f}, {args.runs} runs")
    for name, (ms, target) in rows.items():
        verdict = "" if target is None else (" pass" if ms <= target else " MISS")
        goal = "" if target is None else f" (target <= {target:g} ms){verdict}"
        print(f"{name:52} {ms:9.2f} ms{goal}")
    verdict = "pass" if ratio <= 2.0 else "MISS"
    print(f"{'LF run / built-in coach run':52} {ratio:9.2f} x  (target <= 2x) {verdict}")


if __name__ == "__main__":
    sys.exit(main())
