"""Tamper with a trace, for the tutorial and for experiments: change one recorded value.

    python tools/tamper.py IN.mcap OUT.mcap --topic /port/main.car.velocity --at 2.4s --value 3.0
    python tools/tamper.py IN.mcap OUT.mcap --topic /journal/call --at 2.4s --reply "ACTUATE|Brake!"

Rewrites the first message on TOPIC at logical time AT through the raw mcap library; every
other record is copied unchanged. ``replay verify OUT.mcap`` then names the divergence.
"""

from __future__ import annotations

import argparse
import json
import sys

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from replaykit.reactor.tag import parse_time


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
    with open(args.src, "rb") as f:
        records = list(StreamReader(f).records)
    done = False
    with open(args.dst, "wb") as out:
        w = Writer(out, compression=CompressionType.NONE)
        w.start(profile="replaykit", library="tamper")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        topics: dict[int, str] = {}
        for r in records:
            if isinstance(r, Schema):
                schemas[r.id] = w.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel):
                channels[r.id] = w.register_channel(
                    r.topic, r.message_encoding, schemas[r.schema_id], dict(r.metadata)
                )
                topics[r.id] = r.topic
            elif isinstance(r, Message):
                data = r.data
                if not done and topics[r.channel_id] == args.topic and r.log_time == at:
                    msg = json.loads(data)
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
                    done = True
                w.add_message(channels[r.channel_id], r.log_time, data, r.publish_time, r.sequence)
            elif isinstance(r, Metadata):
                w.add_metadata(r.name, dict(r.metadata))
        w.finish()
    if not done:
        print(f"tamper: no message on {args.topic} at {args.at}", file=sys.stderr)
        sys.exit(2)
    print(f"changed one message on {args.topic} at {args.at} -> {args.dst}")


if __name__ == "__main__":
    main()
