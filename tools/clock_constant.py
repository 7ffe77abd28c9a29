"""Which per-call constant lets the simulated clock reproduce each of the authors' runs.

    python tools/clock_constant.py [--step-us 10] [--max-us 3000]

The simulated clock charges physical time only to calls. Each logged run is replayed on its
LLM latencies alone, each plus a constant overhead, with every clock reading simulated, and
compared with the log (every printed distance and speed, every call and [DEADLINE] at its
tag). It prints, per run, the range of constants that reproduce it: the windows do not
overlap, so no constant fits all runs; `replay import lf-log` uses the log's own physical
times instead and needs none. It also prints the time the authors' runtime spent between a
call's end (its printed start plus its latency) and the next printed start, where the
runtime was behind (that next reaction's tag had already come): what the constant stands in
for.
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

from replaykit.importers.lflog import Log, parse_log, run_config, simulate

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "agentic-driving-coach"


def between_calls_ms(log: Log) -> list[float]:
    """Runtime time between a call's end and the next printed start, when behind."""
    gaps = []
    end = None
    for r in log.reactions:
        first = r.blocks[0]
        if end is not None and first.logical_ns < end <= first.physical_ns:
            gaps.append((first.physical_ns - end) / 1e6)
        last = r.blocks[-1].physical_ns
        end = r.start.physical_ns + r.llm.latency_ns if r.start and r.llm else last
    return gaps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step-us", type=int, default=10, help="grid step, microseconds")
    ap.add_argument("--max-us", type=int, default=3000, help="largest constant tried")
    args = ap.parse_args()
    runs = tomllib.loads((DATA / "runs.toml").read_text())["run"]
    print(f"{'run':30} {'constants that reproduce it (ms)':>34} {'between calls (ms)':>20}")
    common: set[int] | None = None
    for run in runs:
        log = parse_log(str(DATA / run["log"]))
        cfg = run_config(run["scenario"], str(DATA / run["driver"]), run["model"])
        fits = {
            us
            for us in range(0, args.max_us + 1, args.step_us)
            if simulate(log, cfg, us * 1000).reproduced
        }
        common = fits if common is None else common & fits
        window = f"{min(fits) / 1000:.2f} - {max(fits) / 1000:.2f}" if fits else "none"
        if fits and len(fits) != (max(fits) - min(fits)) // args.step_us + 1:
            window += " (holes)"
        between = between_calls_ms(log)
        spread = f"{min(between):.2f} - {max(between):.2f}"
        print(f"{Path(run['log']).stem:30} {window:>34} {spread:>20}")
    shared = sorted(common or ())
    print(f"constants that reproduce every run: {len(shared)}")


if __name__ == "__main__":
    main()
