"""Regenerate the golden traces in traces/.

For each scenario: one live run with the embedded LLM (SmolLM2-135M on llama.cpp) and one
run with the policy backend for each driver profile, all on the simulated clock (the
measured latency of the real LLM advances virtual time). CI verifies every one of them.
They are written in the current trace format; after a format change, rerun this. Traces
that cannot be re-recorded (``traces/regressions``, found by fuzzing) are converted with
``replay upgrade OLD -o NEW``, which proves them by their own format's rules first.

    python tools/make_golden.py [--only policy|embedded]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("stop_sign", "speed_change", "lane_change")
DRIVERS = ("beginner", "intermediate", "advanced")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["policy", "embedded"])
    args = ap.parse_args()
    jobs = []
    for scenario in SCENARIOS:
        if args.only != "embedded":
            for driver in DRIVERS:
                jobs.append((scenario, "policy", driver))
        if args.only != "policy":
            jobs.append((scenario, "embedded", "beginner"))
    for scenario, llm, driver in jobs:
        out = ROOT / "traces" / f"{scenario}-{llm}-{driver}.mcap"
        cmd = [
            sys.executable,
            "-m",
            "replaykit.cli.main",
            "run",
            scenario,
            "--llm",
            llm,
            "--driver",
            driver,
            "--seed",
            "1",
            "-o",
            str(out),
        ]
        print(" ".join(cmd[2:]), flush=True)
        subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)


if __name__ == "__main__":
    main()
