"""``replay tamper``: change one recorded value, to see ``replay verify`` name the change."""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

from . import render
from .options import OptionError, time_value


def add_tamper(sub: Any) -> None:
    p = sub.add_parser(
        "tamper",
        help="change one recorded value of a trace (an input or an output)",
        description="Copy TRACE to OUT with one message changed: the first (or --index N-th) "
        "message on TOPIC at logical time AT gets a new value (a port record's or clock "
        "reading's value, a call's whole reply) or a new reply text (an LLM call's). Every "
        "other record is copied unchanged "
        "through the raw MCAP stream, so `replay verify OUT` shows what the change does. "
        "Exit 0 changed, 2 no such message or a bad trace.",
    )
    p.add_argument("trace", metavar="TRACE", help="the trace to copy")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="tampered copy to write")
    p.add_argument("--topic", required=True, help="e.g. /port/main.car.velocity, /journal/call")
    p.add_argument(
        "--at", required=True, type=time_value(), help="logical time of the message, e.g. 2.4s"
    )
    p.add_argument("--index", type=int, default=0, help="which message at that time (from 0)")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "--value", help="new value (JSON): of a port record or clock reading, a call's reply"
    )
    group.add_argument("--reply", metavar="TEXT", help="new reply text of an LLM call")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_tamper)


def cmd_tamper(args: argparse.Namespace) -> int:
    from ..trace.rewrite import tamper

    at = args.at
    kwargs: dict[str, Any] = {"text": args.reply}
    if args.value is not None:
        try:
            kwargs = {"value": json.loads(args.value)}
        except ValueError:
            raise OptionError(f"--value is not JSON: {args.value[:40]!r}") from None
    if args.index < 0:
        raise OptionError("--index must not be negative")
    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    old = tamper(args.trace, args.output, args.topic, at, index=args.index, **kwargs)
    if args.json:
        render.print_json({"output": args.output, "topic": args.topic, "was": old})
    else:
        print(f"changed one message on {args.topic} at {args.at} -> {args.output}")
    return 0
