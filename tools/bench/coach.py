"""Benchmark: the driving coach end to end.

- a full stop-sign run with the policy backend in fast mode, in process (target <= 2.5 ms
  per run; the xronos-based coach of embodied-ai-lab takes about 20 ms per replay, quoted);
- the same run recorded to MCAP, alternating round by round with the unrecorded run
  (target: <= 1.3x the unrecorded run, the median of per-round CPU-time ratios), its
  overhead split into fixed costs per recording (an empty recording of the program: its
  manifest and source digest, the file, header, schemas, summary and index; and building
  the program from the manifest's config, which ``record`` does and the unrecorded run,
  given the loaded scenario, does not) and the cost per message (the rest, over the
  trace's messages);
- ``replay verify`` of a golden trace in process, and end to end from the shell (target
  <= 0.3 s wall, <= 0.2 s CPU: the child's CPU time; the child starts from bytecode
  caches, as an installed package does).

How it measures: ``_harness.py`` (CPU and wall, median and min of >= 5 rounds, load).

    python tools/bench/coach.py [--runs N] [--rounds R] [--json]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from _harness import MIN_ROUNDS, Load, Sample, Stopwatch, alternate, paired_ratio, report, shell
from mcap.reader import make_reader

from replaykit import programs
from replaykit.coach.policy import policy_rule
from replaykit.coach.program import PROGRAM_ID, build_program
from replaykit.coach.registration import config
from replaykit.coach.scenario import load_scenario
from replaykit.llm import make_backend
from replaykit.reactor import Environment, SimulatedClock
from replaykit.reactor.native import build_name
from replaykit.replay.verify import verify
from replaykit.trace.recorder import Recorder
from replaykit.trace.recording import make_manifest, record

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "traces" / "stop_sign-policy-beginner.mcap"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40, help="stop-sign runs per round")
    ap.add_argument("--rounds", type=int, default=MIN_ROUNDS, help="rounds (at least 5)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rounds = max(args.rounds, MIN_ROUNDS)
    load = Load()
    sc = load_scenario("stop_sign")
    tmp = tempfile.mkdtemp()

    def run_once(seed: int) -> None:
        backend = make_backend("policy", rule=policy_rule(sc), latency="llama3-8b", seed=seed)
        p = build_program(sc, "beginner", backend)
        Environment(p, timeout=p.timeout, clock=SimulatedClock()).run()

    def record_once(seed: int) -> None:
        backend = make_backend("policy", rule=policy_rule(sc), latency="llama3-8b", seed=seed)
        record(PROGRAM_ID, config(sc, "beginner"), f"{tmp}/r.mcap", live=backend)

    spec = programs.get(PROGRAM_ID)
    cfg = config(sc, "beginner")

    def empty_once(seed: int) -> None:
        # What a recording costs whatever the run: manifest, file, header, schemas, summary.
        rec = Recorder(f"{tmp}/e.mcap", make_manifest(PROGRAM_ID, cfg))
        rec.finish()

    def build_config_once(seed: int) -> None:
        spec.build(cfg, None)

    def build_scenario_once(seed: int) -> None:
        build_program(sc, "beginner", None)

    def batch(fn: object) -> Sample:
        with Stopwatch() as sw:
            for i in range(args.runs):
                fn(i)  # type: ignore[operator]
        return Sample(args.runs, sw.wall, sw.cpu)

    for i in range(5):  # warm up: imports, caches
        run_once(i)
        record_once(i)
    runs = alternate(
        {
            "unrecorded": lambda: batch(run_once),
            "recorded": lambda: batch(record_once),
            "empty": lambda: batch(empty_once),
            "build config": lambda: batch(build_config_once),
            "build scenario": lambda: batch(build_scenario_once),
        },
        rounds,
    )
    with open(f"{tmp}/r.mcap", "rb") as f:
        messages = sum(1 for _ in make_reader(f).iter_messages())
    fixed = runs["empty"].per_work() + (
        runs["build config"].per_work() - runs["build scenario"].per_work()
    )
    overhead = runs["recorded"].per_work() - runs["unrecorded"].per_work()
    per_msg = (overhead - fixed) / messages

    def verify_once() -> Sample:
        with Stopwatch() as sw:
            ok = verify(str(GOLDEN)).identical
        return Sample(1, sw.wall, sw.cpu, ok)

    argv = [sys.executable, "-m", "replaykit.cli.main", "verify", str(GOLDEN)]
    # As an installed package starts: from its bytecode caches. With PYTHONDONTWRITEBYTECODE
    # (this workplace sets it) every module edited since its cache was written would be
    # compiled again in every process; one untimed run writes the caches.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    shell(argv, env=env)
    checks = alternate({"in process": verify_once, "shell": lambda: shell(argv, env=env)}, rounds)
    ratio = paired_ratio(runs["recorded"], runs["unrecorded"])
    run_ms = runs["unrecorded"].per_work() * 1e3
    sh = checks["shell"]
    rows = {
        "stop-sign run, policy, fast, in process": runs["unrecorded"],
        "same run, recorded to MCAP": runs["recorded"],
        "empty recording of the program": runs["empty"],
        "building from the config, as record does": runs["build config"],
        "building from the loaded scenario": runs["build scenario"],
        "verify golden trace, in process": checks["in process"],
        "verify golden trace, from the shell": sh,
    }
    notes = {
        "stop-sign run, policy, fast, in process": "target <= 2.5 ms CPU: "
        + ("PASS" if run_ms <= 2.5 else "MISS"),
        "same run, recorded to MCAP": f"{ratio:.2f}x unrecorded (target <= 1.3x): "
        + ("PASS" if ratio <= 1.3 else "MISS"),
        "empty recording of the program": f"fixed cost of a recording {fixed * 1e3:.2f} ms "
        "(this and the difference of the two builds); "
        f"per message {per_msg * 1e6:.2f} us ({messages} messages)",
        "verify golden trace, from the shell": "target <= 0.3 s wall, <= 0.2 s CPU: "
        + (
            "PASS"
            if sh.seconds("wall", "median") <= 0.3 and sh.seconds("cpu", "median") <= 0.2
            else "MISS"
        ),
    }
    report(
        f"coach benchmark ({build_name()} executor; {args.runs} runs a round)",
        load.end(),
        rows,
        notes,
        args.json,
        {
            "recorded_over_unrecorded": ratio,
            "recording_fixed_seconds": fixed,
            "recording_per_message_seconds": per_msg,
            "messages": messages,
            "executor": build_name(),
        },
        per={k: "run" for k in list(rows)[:5]},
    )
    return 0 if all(f.ok for f in rows.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
