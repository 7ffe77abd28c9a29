"""Benchmark: the cost of recording, reading and verifying traces.

- recording overhead: the same fast-mode oracle run with and without the recorder,
  alternating round by round (target: recorded <= 2.5x unrecorded);
- MCAP write throughput of the raw ``mcap`` writer given the trace's messages;
- reading: ``read_trace`` (parse + checks) against raw ``mcap`` record iteration of the
  same file, with and without ``json.loads`` of each message, alternating (target <= 1.0x
  raw iteration);
- ``verify`` of the trace in process and end to end from the shell (the child's CPU time).

How it measures: ``_harness.py`` (CPU and wall, median and min of >= 5 rounds, load).

    python tools/bench/trace.py [--ticks N] [--rounds R] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from collections.abc import Callable

from _harness import MIN_ROUNDS, Load, alternate, paired_ratio, report, shell, timed
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from replaykit.examples.oracle import build
from replaykit.reactor import Environment, SimulatedClock
from replaykit.reactor.native import build_name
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=MIN_ROUNDS, help="rounds (at least 5)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rounds = max(args.rounds, MIN_ROUNDS)
    load = Load()
    cfg = {"ticks": args.ticks, "deadline_ms": 150, "seed": 1, "median_ms": 60}
    tmp = tempfile.mkdtemp()
    path = os.path.join(tmp, "bench.mcap")

    def plain() -> None:
        built = build(cfg, True)
        Environment(built.main, clock=SimulatedClock()).run()

    def recorded() -> None:
        record(ORACLE, cfg, path)

    runs = alternate({"plain": lambda: timed(plain), "recorded": lambda: timed(recorded)}, rounds)
    size = os.path.getsize(path)
    msgs = raw_messages(path)
    n = len(msgs)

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

    def per_message(fn: Callable[[], object]) -> Callable[[], object]:
        return lambda: timed(fn, n)

    reads = alternate(
        {
            "raw": per_message(raw_read),
            "raw+json": per_message(raw_read_json),
            "read_trace": per_message(lambda: read_trace(path)),
            "raw write": per_message(raw_write),
        },
        rounds,
    )
    argv = [sys.executable, "-m", "replaykit.cli.main", "verify", path]
    checks = alternate(
        {"in process": lambda: timed(lambda: verify(path)), "shell": lambda: shell(argv)}, rounds
    )
    overhead = paired_ratio(runs["recorded"], runs["plain"])
    vs_raw = paired_ratio(reads["read_trace"], reads["raw"])
    vs_json = paired_ratio(reads["read_trace"], reads["raw+json"])
    rows = {
        "oracle run, not recorded": runs["plain"],
        "oracle run, recorded": runs["recorded"],
        "raw mcap write, same messages": reads["raw write"],
        "raw mcap iteration": reads["raw"],
        "raw mcap iteration + json.loads": reads["raw+json"],
        "read_trace (parse + checks)": reads["read_trace"],
        "verify, in process": checks["in process"],
        "verify, from the shell": checks["shell"],
    }
    notes = {
        "oracle run, recorded": f"{overhead:.2f}x unrecorded (target <= 2.5x): "
        + ("PASS" if overhead <= 2.5 else "MISS"),
        "raw mcap iteration": f"{n} messages, {size / 1024:.0f} KiB",
        "read_trace (parse + checks)": f"{vs_raw:.2f}x raw iteration (target <= 1.0x): "
        + ("PASS" if vs_raw <= 1.0 else "MISS")
        + f"; {vs_json:.2f}x raw + json",
    }
    per = {k: "msg" for k in list(rows)[2:6]}
    report(
        f"trace benchmark ({build_name()} executor; oracle example, {args.ticks} ticks)",
        load.end(),
        rows,
        notes,
        args.json,
        {
            "messages": n,
            "bytes": size,
            "recorded_over_plain": overhead,
            "read_trace_over_raw": vs_raw,
            "executor": build_name(),
        },
        per=per,
    )
    return 0 if all(f.ok for f in rows.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
