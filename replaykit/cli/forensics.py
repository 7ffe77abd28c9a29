"""``replay explain`` (and the forensics renderings): why deadlines were missed."""

from __future__ import annotations

import argparse
from typing import Any

from rich.table import Table

from ..reactor.tag import Tag, format_duration, parse_time
from . import render

Sub = Any


def _t(ns: int | None) -> str:
    return "-" if ns is None else format_duration(ns)


def add_explain(sub: Sub) -> None:
    p = sub.add_parser(
        "explain", help="explain every deadline miss: which call, how late, what it cascaded into",
        description="Replay TRACE (no backend) and explain each deadline miss: tag, reaction, "
        "deadline, lag, where it was caught, the call that caused it and the later tags its "
        "lag delayed, what the handler emitted, the modes and state, and what the body "
        "would have emitted on time. A summary first, then the details.")
    p.add_argument("trace", metavar="TRACE")
    p.add_argument("--tag", help="only the miss at this logical time, e.g. 2.4s or 2400ms")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_explain)


def cmd_explain(args: argparse.Namespace) -> int:
    from ..replay.explain import explain
    from ..trace.reader import read_trace

    ex = explain(read_trace(args.trace))
    misses = ex.misses
    if args.tag:
        t = parse_time(args.tag)
        misses = [m for m in misses if m.tag[0] == t]
    if args.json:
        data = ex.to_json()
        if args.tag:
            data["misses"] = [m.to_json() for m in misses]
        render.print_json(data)
        return 0
    con = render.console()
    s = ex.summary()
    head = Table(title=f"deadline misses in {args.trace}", show_header=False)
    head.add_row("misses", f"{s['misses']} ({s['caught_at_start']} at reaction start, "
                 f"{s['caught_mid_reaction']} by the mid-reaction check)")
    head.add_row("calls", str(s["calls"]))
    head.add_row("deadlines", ", ".join(f"{r} {_t(d)}" for r, d in s["deadlines"].items()))
    if s["worst_lag_ns"] is not None:
        head.add_row("worst lag", f"{_t(s['worst_lag_ns'])} at {render.tag_text(s['worst_lag_tag'])}")
    if s["longest_cascade"]:
        head.add_row("longest cascade", f"{s['longest_cascade']} later tags delayed by the call "
                     f"at {render.tag_text(s['longest_cascade_origin'])}")
    lat = s["latency_ns"]
    if lat:
        head.add_row("call latency", f"min {_t(lat['min'])}  p50 {_t(lat['p50'])}  "
                     f"p95 {_t(lat['p95'])}  p99 {_t(lat['p99'])}  max {_t(lat['max'])}")
    if s["min_slack_ns"] is not None:
        head.add_row("smallest slack", _t(s["min_slack_ns"]))
        head.add_row("deadline clearing every observed lag",
                     f"{_t(s['deadline_clearing_observed_lags_ns'])} (same latencies; "
                     "`replay sweep --deadline` re-executes)")
    con.print(head)
    if not misses:
        con.print("no deadline misses" + (" at that tag" if args.tag else ""))
        return 0
    for m in misses:
        con.print()
        caught = "at reaction start" if m.where == "start" else "by the mid-reaction check"
        con.print(f"[bold red]{Tag(*m.tag)}[/]  {m.reaction}  caught {caught}  lag "
                  f"{_t(m.lag_ns)} (deadline {_t(m.deadline_ns)}, late by "
                  f"{_t(m.lag_ns - m.deadline_ns)})")
        rows = Table(show_header=False, box=None, padding=(0, 2))
        rows.add_row("cause", m.cause)
        if m.cascade:
            first, last = Tag(*m.cascade[0]), Tag(*m.cascade[-1])
            span = str(first) if len(m.cascade) == 1 else f"{first} .. {last}"
            origin = Tag(*m.origin.tag) if m.origin else Tag(*m.tag)
            rows.add_row("cascade", f"the call at {origin} delayed {len(m.cascade)} later "
                         f"tags: {span}")
        rows.add_row("handler emitted", _outputs(m.handler_outputs))
        if m.where == "check":
            rows.add_row("on time, body emits", _outputs(m.body_outputs))
        else:
            rows.add_row("on time", "unknown: the call was skipped, no reply is in the trace "
                          "(try `replay whatif`)")
        if m.modes:
            rows.add_row("modes", ", ".join(f"{r.rsplit('.', 1)[-1]}={v}"
                                            for r, v in sorted(m.modes.items())))
        con.print(rows)
    if args.tag:
        for m in misses:
            detail = Table(title=f"state at {Tag(*m.tag)}", show_header=False)
            for reactor, mode in sorted(m.modes.items()):
                detail.add_row(f"mode of {reactor}", mode)
            for port, value in sorted(m.state.items()):
                detail.add_row(port, render.short(value, 60))
            if m.cascade:
                detail.add_row("delayed tags", ", ".join(str(Tag(*t)) for t in m.cascade))
            con.print(detail)
    return 0


def _outputs(outputs: list[tuple[str, Any]]) -> str:
    if not outputs:
        return "nothing"
    return ", ".join(f"{p.rsplit('.', 1)[-1]}={render.short(v, 40)}" for p, v in outputs)


def add_whatif(sub: Sub) -> None:
    """Placeholder until what-if lands."""


def add_sweep(sub: Sub) -> None:
    """Placeholder until sweep lands."""


def add_timeline(sub: Sub) -> None:
    """Placeholder until timeline lands."""
