"""Benchmark: the cost of recording, reading and verifying traces.

- recording overhead: the same fast-mode oracle run with and without the recorder,
  alternating round by round (target: recorded <= 2.5x unrecorded), split into the fixed
  cost of a recording (manifest and source digest, file, header, schemas, summary and
  index: a 1-tick run recorded less the same run unrecorded) and the cost per message (the
  rest of the overhead of the full run, over its messages less the 1-tick run's);
- MCAP write throughput of the raw ``mcap`` writer given the trace's messages;
- reading: ``read_trace`` (parse + checks) against raw ``mcap`` record iteration of the
  same file, with and without ``json.loads`` of each message, alternating (target <= 1.0x
  raw iteration);
- ``verify`` of the trace in process and end to end from the shell (the child's CPU time);
- the cost of signing: a recorded stop-sign coach run (policy backend, fast) with and
  without a signature at every flush checkpoint, alternating (target: signed <= 1.05x
  unsigned), and the one-time cost of loading ``cryptography`` and the key.

How it measures: ``_harness.py`` (CPU and wall, median and min of >= 5 rounds, load).

    python tools/bench/trace.py [--ticks N] [--rounds R] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable

from _harness import (
    MIN_ROUNDS,
    Figure,
    Load,
    Sample,
    alternate,
    paired_ratio,
    report,
    shell,
    timed,
)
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
#: Runs per round of the 1-tick workloads (each is short: a round times this many).
FIXED_REPEAT = 20


def _times(fn: Callable[[], object], n: int = FIXED_REPEAT) -> None:
    for _ in range(n):
        fn()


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


def signing(tmp: str, rounds: int) -> tuple[dict[str, Figure], float]:
    """The coach run recorded unsigned and signed (alternating), and the seconds it takes
    to import ``cryptography`` and load a key (once per process)."""
    from replaykit.coach.policy import policy_rule
    from replaykit.coach.program import PROGRAM_ID
    from replaykit.coach.registration import config
    from replaykit.coach.scenario import load_scenario
    from replaykit.llm import make_backend

    t = time.perf_counter()
    from replaykit.trace import signing as keys

    keys.generate_key(os.path.join(tmp, "bench.key"))
    key = keys.load_signing_key(os.path.join(tmp, "bench.key"))
    t_load = time.perf_counter() - t
    sc = load_scenario("stop_sign")
    cfg = config(sc, "beginner")
    out = os.path.join(tmp, "coach.mcap")

    def once(sign: bool) -> Sample:
        backend = make_backend("policy", rule=policy_rule(sc), latency="llama3-8b", seed=1)
        return timed(
            lambda: record(PROGRAM_ID, cfg, out, live=backend, sign=key.sign if sign else None)
        )

    figures = alternate({"unsigned": lambda: once(False), "signed": lambda: once(True)}, rounds)
    assert len(read_trace(out).signatures) == 16  # one per logical second and the last tag
    return figures, t_load


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=MIN_ROUNDS, help="rounds (at least 5)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rounds = max(args.rounds, MIN_ROUNDS)
    load = Load()
    cfg = {"ticks": args.ticks, "deadline_ms": 150, "seed": 1, "median_ms": 60}
    one = {**cfg, "ticks": 1}
    tmp = tempfile.mkdtemp()
    path = os.path.join(tmp, "bench.mcap")
    short = os.path.join(tmp, "short.mcap")

    def plain(c: dict[str, int]) -> Callable[[], None]:
        def run() -> None:
            built = build(c, True)
            Environment(built.main, clock=SimulatedClock()).run()

        return run

    def recorded(c: dict[str, int], out: str) -> Callable[[], object]:
        return lambda: record(ORACLE, c, out)

    runs = alternate(
        {
            "plain": lambda: timed(plain(cfg)),
            "recorded": lambda: timed(recorded(cfg, path)),
            "plain 1": lambda: timed(lambda: _times(plain(one)), FIXED_REPEAT),
            "recorded 1": lambda: timed(lambda: _times(recorded(one, short)), FIXED_REPEAT),
        },
        rounds,
    )
    size = os.path.getsize(path)
    msgs = raw_messages(path)
    n = len(msgs)
    n1 = len(raw_messages(short))
    fixed = runs["recorded 1"].per_work() - runs["plain 1"].per_work()
    overhead_s = runs["recorded"].per_work() - runs["plain"].per_work()
    per_msg = (overhead_s - fixed) / (n - n1)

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

    def per_message(fn: Callable[[], object]) -> Callable[[], Sample]:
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
    signed, t_load = signing(tmp, rounds)
    sign_ratio = paired_ratio(signed["signed"], signed["unsigned"])
    overhead = paired_ratio(runs["recorded"], runs["plain"])
    vs_raw = paired_ratio(reads["read_trace"], reads["raw"])
    vs_json = paired_ratio(reads["read_trace"], reads["raw+json"])
    rows = {
        "oracle run, not recorded": runs["plain"],
        "oracle run, recorded": runs["recorded"],
        "oracle run, 1 tick, not recorded": runs["plain 1"],
        "oracle run, 1 tick, recorded": runs["recorded 1"],
        "raw mcap write, same messages": reads["raw write"],
        "raw mcap iteration": reads["raw"],
        "raw mcap iteration + json.loads": reads["raw+json"],
        "read_trace (parse + checks)": reads["read_trace"],
        "verify, in process": checks["in process"],
        "verify, from the shell": checks["shell"],
        "coach run recorded, unsigned": signed["unsigned"],
        "coach run recorded, signed": signed["signed"],
    }
    notes = {
        "oracle run, recorded": f"{overhead:.2f}x unrecorded (target <= 2.5x): "
        + ("PASS" if overhead <= 2.5 else "MISS"),
        "oracle run, 1 tick, recorded": f"fixed cost of a recording {fixed * 1e3:.2f} ms; "
        f"per message {per_msg * 1e6:.2f} us ({n - n1} messages more than 1 tick's {n1})",
        "raw mcap iteration": f"{n} messages, {size / 1024:.0f} KiB",
        "read_trace (parse + checks)": f"{vs_raw:.2f}x raw iteration (target <= 1.0x): "
        + ("PASS" if vs_raw <= 1.0 else "MISS")
        + f"; {vs_json:.2f}x raw + json",
        "coach run recorded, signed": f"{sign_ratio:.3f}x unsigned (target <= 1.05x): "
        + ("PASS" if sign_ratio <= 1.05 else "MISS")
        + f"; 16 checkpoints; cryptography + key load {t_load * 1e3:.1f} ms once",
    }
    per = {k: "msg" for k in list(rows)[4:8]}
    per.update({k: "run" for k in list(rows)[2:4]})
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
            "recording_fixed_seconds": fixed,
            "recording_per_message_seconds": per_msg,
            "read_trace_over_raw": vs_raw,
            "signed_over_unsigned": sign_ratio,
            "signing_load_seconds": t_load,
            "executor": build_name(),
        },
        per=per,
    )
    return 0 if all(f.ok for f in rows.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
