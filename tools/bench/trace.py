"""Benchmark: the cost of recording, reading and verifying traces.

Prints, from one run on this machine:
- recording overhead: the same fast-mode program run with and without the recorder;
- MCAP write throughput: replaykit's recorder against the raw ``mcap`` writer given the
  same messages;
- read throughput: ``read_trace`` (parse + schema validation) against raw ``mcap`` record
  iteration of the same file;
- verify time per trace, in process and end to end from the shell;
- the cost of signing: a recorded stop-sign coach run (policy backend, fast) with and
  without a signature at every flush checkpoint, in interleaved pairs, and the one-time
  cost of loading ``cryptography`` and the key.

Targets: recording slows a fast-mode run by <= 30 %; reading costs <= 1.5x raw mcap;
signing adds <= 5 % to a recorded coach run. The load average is printed: quote figures
from a quiet machine only.

    python tools/bench/trace.py [--ticks N] [--repeat R] [--coach-runs N] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from replaykit.examples.oracle import build
from replaykit.reactor import Environment, SimulatedClock
from replaykit.replay.verify import verify
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import record

ORACLE = "replaykit.examples.oracle"


def raw_messages(path: str) -> list[tuple[str, Message]]:
    """(topic, message) of every message, through the raw ``mcap`` record stream.

    Defined here (not imported from the tests) so the script runs from an installed
    replaykit without the repository on ``sys.path``.
    """
    topics: dict[int, str] = {}
    out = []
    with open(path, "rb") as f:
        for r in StreamReader(f, validate_crcs=True).records:
            if isinstance(r, Channel):
                topics[r.id] = r.topic
            elif isinstance(r, Message):
                out.append((topics[r.channel_id], r))
    return out


def best(fn: Callable[[], object], repeat: int) -> float:
    """Best wall time of ``repeat`` calls (the least disturbed by the machine)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def signing_cost(runs: int, tmp: str) -> tuple[float, float, float, float]:
    """(median recorded coach run unsigned, signed, median of the per-pair overhead in %,
    import + key load) in seconds; each pair records the same run both ways."""
    from replaykit.coach.policy import policy_rule
    from replaykit.coach.program import PROGRAM_ID
    from replaykit.coach.registration import config
    from replaykit.coach.scenario import load_scenario
    from replaykit.llm import make_backend

    t = time.perf_counter()
    from replaykit.trace import signing

    signing.generate_key(os.path.join(tmp, "bench.key"))
    key = signing.load_signing_key(os.path.join(tmp, "bench.key"))
    t_load = time.perf_counter() - t
    sc = load_scenario("stop_sign")
    cfg = config(sc, "beginner")
    out = os.path.join(tmp, "coach.mcap")

    def once(seed: int, sign: bool) -> float:
        backend = make_backend("policy", rule=policy_rule(sc), latency="llama3-8b", seed=seed)
        t = time.perf_counter()
        record(PROGRAM_ID, cfg, out, live=backend, sign=key.sign if sign else None)
        return time.perf_counter() - t

    for i in range(5):  # warm up both paths
        once(i, i % 2 == 0)
    plain, signed, ratio = [], [], []
    for i in range(runs):
        if i % 2 == 0:  # alternate which of the pair goes first
            s = once(i, True)
            p = once(i, False)
        else:
            p = once(i, False)
            s = once(i, True)
        plain.append(p)
        signed.append(s)
        ratio.append(100 * (s / p - 1))
    once(0, True)
    assert len(read_trace(out).signatures) == 16  # one per logical second and the last tag
    return statistics.median(plain), statistics.median(signed), statistics.median(ratio), t_load


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--coach-runs", type=int, default=200, help="signed/unsigned pairs")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    load_before = os.getloadavg()
    cfg = {"ticks": args.ticks, "deadline_ms": 150, "seed": 1, "median_ms": 60}
    tmp = tempfile.mkdtemp()
    path = os.path.join(tmp, "bench.mcap")

    def plain() -> None:
        built = build(cfg, True)
        Environment(built.main, clock=SimulatedClock()).run()

    def recorded() -> None:
        record(ORACLE, cfg, path)

    t_plain = best(plain, args.repeat)
    t_rec = best(recorded, args.repeat)
    size = os.path.getsize(path)
    msgs = raw_messages(path)

    def raw_write() -> None:
        with open(os.path.join(tmp, "raw.mcap"), "wb") as f:
            w = Writer(f, compression=CompressionType.NONE)
            w.start()
            sid = w.register_schema("s", "jsonschema", b"{}")
            chans: dict[str, int] = {}
            for topic, m in msgs:
                ch = chans.get(topic)
                if ch is None:
                    ch = chans[topic] = w.register_channel(topic, "json", sid)
                w.add_message(ch, m.log_time, m.data, m.publish_time, m.sequence)
            w.finish()

    def raw_read() -> None:
        with open(path, "rb") as f:
            for _ in StreamReader(f, validate_crcs=True).records:
                pass

    def raw_read_json() -> None:
        with open(path, "rb") as f:
            for r in StreamReader(f, validate_crcs=True).records:
                data = getattr(r, "data", None)
                if data is not None and getattr(r, "channel_id", None) is not None:
                    json.loads(data)

    t_raw_write = best(raw_write, args.repeat)
    t_raw_read = best(raw_read, args.repeat)
    t_raw_json = best(raw_read_json, args.repeat)
    t_read = best(lambda: read_trace(path), args.repeat)
    t_verify = best(lambda: verify(path), args.repeat)
    shell = []
    for _ in range(3):
        t = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "replaykit.cli.main", "verify", path],
            check=True,
            capture_output=True,
        )
        shell.append(time.perf_counter() - t)
    n = len(msgs)
    c_plain, c_signed, c_ratio, t_load = signing_cost(args.coach_runs, tmp)
    load_after = os.getloadavg()
    rows = [
        ("run, not recorded", f"{t_plain * 1e3:.1f} ms", ""),
        (
            "run, recorded",
            f"{t_rec * 1e3:.1f} ms",
            f"overhead {100 * (t_rec / t_plain - 1):.0f} % (target <= 30 %)",
        ),
        ("trace", f"{n} messages, {size / 1024:.0f} KiB", ""),
        ("raw mcap write, same messages", f"{n / t_raw_write / 1e3:.0f} k msg/s", ""),
        ("raw mcap iteration", f"{n / t_raw_read / 1e3:.0f} k msg/s", ""),
        ("raw mcap iteration + json.loads", f"{n / t_raw_json / 1e3:.0f} k msg/s", ""),
        (
            "read_trace (parse + validate)",
            f"{n / t_read / 1e3:.0f} k msg/s",
            f"{t_read / t_raw_read:.2f}x raw iteration (target <= 1.5x), "
            f"{t_read / t_raw_json:.2f}x raw + json",
        ),
        ("verify, in process", f"{t_verify * 1e3:.1f} ms", ""),
        ("verify, from the shell", f"{statistics.median(shell) * 1e3:.0f} ms", "median of 3"),
        (
            "coach run recorded, unsigned / signed",
            f"{c_plain * 1e3:.1f} ms / {c_signed * 1e3:.1f} ms",
            f"median of {args.coach_runs} interleaved pairs; 16 checkpoints signed",
        ),
        (
            "signing overhead",
            f"{c_ratio:+.1f} %",
            "median of the per-pair ratios (target <= 5 %)",
        ),
        ("load cryptography and the key", f"{t_load * 1e3:.1f} ms", "once per process"),
        (
            "load average (1 min) before / after",
            f"{load_before[0]:.2f} / {load_after[0]:.2f}",
            "quote figures from a quiet machine only",
        ),
    ]
    if args.json:
        print(json.dumps({r[0]: [r[1], r[2]] for r in rows}, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"trace benchmark: oracle example, {args.ticks} ticks, best of {args.repeat}"
    )
    for col in ("measure", "value", "note"):
        table.add_column(col)
    for r in rows:
        table.add_row(*r)
    Console().print(table)


if __name__ == "__main__":
    main()
