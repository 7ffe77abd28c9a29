"""Benchmark: fuzzed full stop-sign runs per second, and determinism at scale.

- throughput: ``--runs`` fuzzed runs (latencies, replies and driver actions drawn by
  (seed, run index); recorded in memory; robustness checked) with ``--workers`` 1 and 2,
  and the scaling between them (target >= 200 runs/s including recording);
- determinism: ``--determinism-runs`` fuzzed runs, each replayed from its own journal
  (in-memory ReplaySource over MemoryRecorder.journal(), every tag digest compared), with
  the number that were bit-identical.

MCAP is written only for failures (none are expected here).

    python tools/bench/fuzz.py [--runs N] [--determinism-runs M] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

from replaykit.fuzz.campaign import CampaignSpec, run_campaign
from replaykit.fuzz.target import coach_target


def rate(spec: CampaignSpec, workers: int) -> tuple[float, int]:
    """(runs per second, failing runs) of one campaign."""
    started = time.perf_counter()
    verdicts = run_campaign(spec, workers=workers)
    wall = time.perf_counter() - started
    return len(verdicts) / wall, sum(1 for v in verdicts if v.failures)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=400, help="runs per throughput measurement")
    ap.add_argument("--determinism-runs", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=2, help="workers of the determinism campaign")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    target = coach_target("stop_sign", "beginner")
    spec = CampaignSpec(target, ("robustness",), seed=args.seed, runs=args.runs)
    r1, _ = rate(spec, 1)
    r2, _ = rate(spec, 2)
    det = CampaignSpec(target, ("determinism-memory",), seed=args.seed, runs=args.determinism_runs)
    started = time.perf_counter()
    verdicts = run_campaign(det, workers=args.workers)
    wall = time.perf_counter() - started
    identical = sum(1 for v in verdicts if not v.failures)
    out = {
        "runs_per_second_1_worker": round(r1, 1),
        "runs_per_second_2_workers": round(r2, 1),
        "scaling": round(r2 / r1, 2),
        "target_runs_per_second": 200,
        "determinism_runs": len(verdicts),
        "determinism_identical": identical,
        "determinism_wall_seconds": round(wall, 1),
        "determinism_runs_per_second": round(len(verdicts) / wall, 1),
        "distinct_final_digests": len({v.digest for v in verdicts}),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(
        f"fuzzed stop-sign runs (recorded in memory): {r1:.1f} runs/s with 1 worker, "
        f"{r2:.1f} runs/s with 2 workers (scaling x{r2 / r1:.2f}; target 200 runs/s)"
    )
    print(
        f"determinism: {identical}/{len(verdicts)} fuzzed runs replayed bit-identically "
        f"from their journals ({out['distinct_final_digests']} distinct final digests) "
        f"in {wall:.1f} s ({out['determinism_runs_per_second']} runs/s incl. replay, "
        f"{args.workers} workers)"
    )


if __name__ == "__main__":
    main()
