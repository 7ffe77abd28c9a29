"""Tamper with a trace, for the tutorial and for experiments: change one recorded value.

    python tools/tamper.py IN.mcap OUT.mcap --topic /port/main.car.velocity --at 2.4s --value 3.0
    python tools/tamper.py IN.mcap OUT.mcap --topic /journal/call --at 2.4s --reply "ACTUATE|Brake!"

Rewrites the first message on TOPIC at logical time AT through the raw mcap library; every
other record is copied unchanged. ``replay verify OUT.mcap`` then names the divergence.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

if __package__ in (None, ""):  # run as a file: make ``tools.campaigns`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mcap.records import Message

from replaykit.reactor.tag import parse_time
from tools.campaigns import retrace


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--topic", required=True)
    ap.add_argument("--at", required=True, help="logical time of the message, e.g. 2.4s")
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--value", help="new value (JSON) of a port record or clock reading")
    group.add_argument("--reply", help="new reply text of a call")
    args = ap.parse_args()
    at = parse_time(args.at)
    layout = retrace.load(args.src)  # rewritten record for record: only the edit differs
    topics = layout.topics()
    done = False
    for item in layout.items:
        for k, r in enumerate(item.records):
            if done or not isinstance(r, Message):
                continue
            if topics[r.channel_id] == args.topic and r.log_time == at:
                msg = json.loads(r.data)
                if args.reply is not None:
                    reply = msg["reply"]
                    msg["reply"] = (
                        {**reply, "text": args.reply} if isinstance(reply, dict) else args.reply
                    )
                else:
                    msg["value"] = json.loads(args.value)
                data = json.dumps(
                    msg, sort_keys=True, separators=(",", ":"), ensure_ascii=False
                ).encode()
                item.records[k] = dataclasses.replace(r, data=data)
                done = True
    if not done:
        print(f"tamper: no message on {args.topic} at {args.at}", file=sys.stderr)
        sys.exit(2)
    retrace.write(layout, args.dst)
    print(f"changed one message on {args.topic} at {args.at} -> {args.dst}")


if __name__ == "__main__":
    main()
