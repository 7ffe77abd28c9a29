"""``replay import``: turn a run recorded elsewhere into a trace that ``verify`` proves."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from rich.text import Text

from . import render
from .options import time_value


def add_import(sub: Any) -> None:
    p = sub.add_parser(
        "import",
        help="turn a run recorded elsewhere into a trace (lf-log: the authors' LF coach logs)",
        description="Import a run recorded outside replaykit as a trace. Formats: lf-log, the "
        "console log of the paper authors' LF coach programs (StopSign.lf, "
        "SpeedChanging.lf, LaneChanging.lf). Each [LLM] line becomes the call at its tag "
        "(reply and latency), each printed physical time the clock reading of its deadline "
        "check; a reading the log does not print is inferred (the last reading plus the "
        "latency since) and counted. The coach then runs on that journal, and every printed "
        "distance, speed and [DEADLINE] is compared with the run. Exit 0 reproduced, 1 the "
        "run differs from the log (the trace is written all the same), 2 unusable input.",
    )
    p.add_argument("format", choices=["lf-log"], help="the format of RUN")
    p.add_argument("run", metavar="RUN", help="the log to import")
    p.add_argument("--scenario", required=True, help="scenario name or TOML file of the run")
    p.add_argument(
        "--driver",
        required=True,
        metavar="FILE|PROFILE",
        help="the driver file the run read (one action per line) or a profile of the scenario",
    )
    p.add_argument(
        "--model",
        help="model of the run, a key of the scenario's deadline table (picks the deadline)",
    )
    p.add_argument(
        "--deadline",
        type=time_value(positive=True),
        help="the run's deadline, e.g. 250ms (overrides --model's)",
    )
    p.add_argument(
        "-o", "--output", metavar="OUT", help="trace to write (default: beside RUN, as .mcap)"
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_import)


def cmd_import(args: argparse.Namespace) -> int:
    from ..importers.lflog import import_log

    deadline = args.deadline
    out = args.output or os.path.splitext(args.run)[0] + ".mcap"
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    c, _ = import_log(
        args.run, args.scenario, args.driver, out, model=args.model, deadline_ns=deadline
    )
    if args.json:
        render.print_json({"output": out, **c.to_json()})
    else:
        con = render.console()
        mark = ("✓", "green") if c.reproduced else ("✗", "red")
        # Text, not markup: the path and the log's messages are shown as written.
        con.print(Text.assemble(mark, f" {out}: {c.line()}"))
        for m in c.mismatches[:10]:
            con.print(Text(f"  {m}"))
    if not c.reproduced:
        first = c.mismatches[0] if c.mismatches else "a [DEADLINE] was not reproduced"
        print(f"replay: {args.run}: the run differs from the log: {first}", file=sys.stderr)
        return 1
    return 0
