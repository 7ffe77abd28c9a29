"""Benchmark: the driving coach end to end.

- a full stop-sign run with the policy backend in fast mode, in process (target <= 5 ms per
  run; the xronos-based coach of embodied-ai-lab takes about 20 ms per replay);
- the same run recorded to MCAP;
- ``replay verify`` of a golden trace in process and end to end from the shell (target
  <= 0.3 s).

    python tools/bench/coach.py [--runs N] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from replaykit.coach.policy import policy_rule
from replaykit.coach.program import PROGRAM_ID, build_program
from replaykit.coach.registration import config
from replaykit.coach.scenario import load_scenario
from replaykit.llm import make_backend
from replaykit.reactor import Environment, SimulatedClock
from replaykit.replay.verify import verify
from replaykit.trace.recording import record

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "traces" / "stop_sign-policy-beginner.mcap"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    sc = load_scenario("stop_sign")

    def run_once(seed: int) -> None:
        backend = make_backend("policy", rule=policy_rule(sc), latency="llama3-8b", seed=seed)
        p = build_program(sc, "beginner", backend)
        Environment(p, timeout=p.timeout, clock=SimulatedClock()).run()

    for i in range(5):
        run_once(i)
    times = []
    for i in range(args.runs):
        t = time.perf_counter()
        run_once(i)
        times.append(time.perf_counter() - t)
    tmp = tempfile.mkdtemp()
    rec = []
    for i in range(max(10, args.runs // 10)):
        backend = make_backend("policy", rule=policy_rule(sc), latency="llama3-8b", seed=i)
        t = time.perf_counter()
        record(PROGRAM_ID, config(sc, "beginner"), f"{tmp}/r.mcap", live=backend)
        rec.append(time.perf_counter() - t)
    ver = []
    for _ in range(10):
        t = time.perf_counter()
        assert verify(str(GOLDEN)).identical
        ver.append(time.perf_counter() - t)
    shell = []
    for _ in range(5):
        t = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "replaykit.cli.main", "verify", str(GOLDEN)],
            check=True,
            capture_output=True,
        )
        shell.append(time.perf_counter() - t)
    rows = {
        "stop-sign run, policy, fast, in process": (statistics.median(times) * 1e3, 5.0),
        "same run, recorded to MCAP": (statistics.median(rec) * 1e3, None),
        "verify golden trace, in process": (statistics.median(ver) * 1e3, None),
        "verify golden trace, from the shell": (statistics.median(shell) * 1e3, 300.0),
    }
    if args.json:
        print(
            json.dumps(
                {k: {"ms": round(v, 2), "target_ms": t} for k, (v, t) in rows.items()}, indent=2
            )
        )
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"coach benchmark (median; {args.runs} runs)")
    for col in ("measure", "ms", "target", ""):
        table.add_column(col)
    for k, (v, target) in rows.items():
        mark = "" if target is None else ("ok" if v <= target else "MISS")
        table.add_row(k, f"{v:.2f}", "" if target is None else f"<= {target:g} ms", mark)
    Console().print(table)
    print(
        "reference: the xronos-based coach of embodied-ai-lab takes about 20 ms per replay "
        "(quoted, not measured here)"
    )


if __name__ == "__main__":
    main()
