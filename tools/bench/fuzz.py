"""Benchmark: fuzzed full stop-sign runs per second, and determinism at scale.

- throughput: campaigns of ``--runs`` fuzzed runs (latencies, replies and driver actions
  drawn by (seed, run index); robustness checked, which reads no records, so each run is
  recorded as its digest chain only, the same final digest as a full recording) with 1
  and 2 workers, alternating round by round, and the scaling between them (target >= 200
  runs/s with 2 workers, including recording); CPU time includes the workers' (each
  batch's CPU time in its worker, as the campaign reports it: workers start from a fork
  server, so they are not this process's children);
- determinism: ``--determinism-runs`` fuzzed runs, each replayed from its own journal
  (in-memory ReplaySource over MemoryRecorder.journal(), every tag digest compared), with
  the number that were bit-identical (one campaign: a count, not a timing to quote).

MCAP is written only for failures (none are expected here). How it measures:
``_harness.py`` (CPU and wall, median and min of >= 5 rounds, load).

    python tools/bench/fuzz.py [--runs N] [--rounds R] [--determinism-runs M] [--json]
"""

from __future__ import annotations

import argparse
import sys

from _harness import MIN_ROUNDS, Load, Sample, Stopwatch, alternate, report

from replaykit.fuzz.campaign import CampaignSpec, run_campaign
from replaykit.fuzz.target import coach_target
from replaykit.reactor.native import build_name


def campaign(spec: CampaignSpec, workers: int) -> Sample:
    """One campaign; ok if no run failed. CPU: this process's, and the workers' batches."""
    batches: list[float] = []
    with Stopwatch() as sw:
        verdicts = run_campaign(spec, workers=workers, cpu=batches)
    cpu = sw.cpu + (sum(batches) if workers > 1 else 0.0)  # one worker: this process
    return Sample(len(verdicts), sw.wall, cpu, not any(v.failures for v in verdicts))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200, help="runs per throughput campaign")
    ap.add_argument("--rounds", type=int, default=MIN_ROUNDS, help="rounds (at least 5)")
    ap.add_argument("--determinism-runs", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=2, help="workers of the determinism campaign")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    load = Load()
    target = coach_target("stop_sign", "beginner")
    spec = CampaignSpec(target, ("robustness",), seed=args.seed, runs=args.runs)
    figs = alternate(
        {"1 worker": lambda: campaign(spec, 1), "2 workers": lambda: campaign(spec, 2)},
        max(args.rounds, MIN_ROUNDS),
    )
    det = CampaignSpec(target, ("determinism-memory",), seed=args.seed, runs=args.determinism_runs)
    verdicts = run_campaign(det, workers=args.workers)
    identical = sum(1 for v in verdicts if not v.failures)
    digests = len({v.digest for v in verdicts})
    one, two = figs["1 worker"], figs["2 workers"]
    scaling = two.rate("wall") / one.rate("wall")
    rate2 = two.rate("wall")
    rows = {"campaign, 1 worker": one, "campaign, 2 workers": two}
    notes = {
        "campaign, 1 worker": f"{one.rate('wall'):.1f} runs/s wall",
        "campaign, 2 workers": f"{rate2:.1f} runs/s wall, x{scaling:.2f} of 1 worker "
        "(target >= 200 runs/s): " + ("PASS" if rate2 >= 200 else "MISS"),
    }
    report(
        f"fuzz benchmark ({build_name()} executor; {args.runs} runs a campaign; CPU includes "
        "the workers')",
        load.end(),
        rows,
        notes,
        args.json,
        {
            "runs_per_second_2_workers_wall": rate2,
            "scaling": scaling,
            "determinism_runs": len(verdicts),
            "determinism_identical": identical,
            "distinct_final_digests": digests,
            "executor": build_name(),
        },
        per={k: "run" for k in rows},
    )
    if not args.json:
        print(
            f"determinism: {identical}/{len(verdicts)} fuzzed runs replayed bit-identically "
            f"from their journals ({digests} distinct final digests; {args.workers} workers)"
        )
    return 0 if identical == len(verdicts) and one.ok and two.ok else 1


if __name__ == "__main__":
    sys.exit(main())
