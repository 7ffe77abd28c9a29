"""``replay explain`` (and the forensics renderings): why deadlines were missed."""

from __future__ import annotations

import argparse
import os
from typing import Any

from rich.table import Table

from ..outputs import atomic_output, check_output, ensure_dir
from ..reactor.tag import Tag, format_duration
from . import render
from .options import OptionError, count, scale, scale_range, time_range, time_value

Sub = Any


def _t(ns: int | None) -> str:
    return "-" if ns is None else format_duration(ns)


def add_explain(sub: Sub) -> None:
    p = sub.add_parser(
        "explain",
        help="explain every deadline miss: which call, how late, what it cascaded into",
        description="Replay TRACE (no backend) and explain each deadline miss: tag, reaction, "
        "deadline, lag, where it was caught, the call that contributed most to its lag (each "
        "call's own contribution, not the first call of a chain) and the later tags that call "
        "made late, what its server reported (a reply cut at num_predict, a cold start), what "
        "the handler emitted, the modes and state, and what the body would have emitted on "
        "time. A summary first, then the details.",
    )
    p.add_argument("trace", metavar="TRACE")
    p.add_argument(
        "--tag",
        type=time_value(),
        metavar="T",
        help="only the miss at this logical time, e.g. 2.4s or 2400 msec",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_explain)


def cmd_explain(args: argparse.Namespace) -> int:
    from ..replay.explain import explain
    from ..trace.reader import read_trace

    ex = explain(read_trace(args.trace))
    misses = ex.misses
    if args.tag is not None:
        misses = [m for m in misses if m.tag[0] == args.tag]
    if args.json:
        data = ex.to_json()
        if args.tag is not None:
            data["misses"] = [m.to_json() for m in misses]
        render.print_json(data)
        return 0
    con = render.console()
    s = ex.summary()
    head = Table(title=f"deadline misses in {args.trace}", show_header=False)
    head.add_row(
        "misses",
        f"{s['misses']} ({s['caught_at_start']} at reaction start, "
        f"{s['caught_mid_reaction']} by the mid-reaction check)",
    )
    head.add_row("calls", str(s["calls"]))
    head.add_row("deadlines", ", ".join(f"{r} {_t(d)}" for r, d in s["deadlines"].items()))
    if s["worst_lag_ns"] is not None:
        head.add_row(
            "worst lag", f"{_t(s['worst_lag_ns'])} at {render.tag_text(s['worst_lag_tag'])}"
        )
    if s["longest_cascade"]:
        head.add_row(
            "longest cascade",
            f"{s['longest_cascade']} later tags delayed by the call "
            f"at {render.tag_text(s['longest_cascade_origin'])}",
        )
    lat = s["latency_ns"]
    if lat:
        head.add_row(
            "call latency",
            f"min {_t(lat['min'])}  p50 {_t(lat['p50'])}  "
            f"p95 {_t(lat['p95'])}  p99 {_t(lat['p99'])}  max {_t(lat['max'])}",
        )
    if s["min_slack_ns"] is not None:
        head.add_row("smallest slack", _t(s["min_slack_ns"]))
        head.add_row(
            "deadline clearing every observed lag",
            f"{_t(s['deadline_clearing_observed_lags_ns'])} (same latencies; "
            "`replay sweep --deadline` re-executes)",
        )
    con.print(head)
    if not misses:
        con.print("no deadline misses" + (" at that tag" if args.tag is not None else ""))
        return 0
    for m in misses:
        con.print()
        caught = "at reaction start" if m.where == "start" else "by the mid-reaction check"
        con.print(
            f"[bold red]{Tag(*m.tag)}[/]  {m.reaction}  caught {caught}  lag "
            f"{_t(m.lag_ns)} (deadline {_t(m.deadline_ns)}, late by "
            f"{_t(m.lag_ns - m.deadline_ns)})"
        )
        rows = Table(show_header=False, box=None, padding=(0, 2))
        rows.add_row("cause", m.cause)
        if m.cascade:
            first, last = Tag(*m.cascade[0]), Tag(*m.cascade[-1])
            span = str(first) if len(m.cascade) == 1 else f"{first} .. {last}"
            origin = Tag(*m.origin.tag) if m.origin else Tag(*m.tag)
            rows.add_row(
                "cascade", f"the call at {origin} delayed {len(m.cascade)} later tags: {span}"
            )
        rows.add_row("handler emitted", _outputs(m.handler_outputs))
        if m.where == "check":
            rows.add_row("on time, body emits", _outputs(m.body_outputs))
        else:
            rows.add_row(
                "on time",
                "unknown: the call was skipped, no reply is in the trace (try `replay whatif`)",
            )
        if m.modes:
            rows.add_row(
                "modes",
                ", ".join(f"{r.rsplit('.', 1)[-1]}={v}" for r, v in sorted(m.modes.items())),
            )
        con.print(rows)
    if args.tag is not None:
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
    p = sub.add_parser(
        "whatif",
        help="counterfactual replay: change a latency, reply, driver action or deadline",
        description="Re-execute TRACE with edits. Recorded answers are reused as --reuse says "
        "(printed in the output); where the trace has no answer, the program's declared model "
        "answers (named in the output). Every edit is checked before anything runs. Writes a "
        "new trace (never over TRACE) whose manifest records every edit and filled-in answer, "
        "and compares it with the original.",
        epilog="Edits (repeat --set): deadline=300ms | latency-scale=1.5 | "
        "latency-model=llama3-70b[:seed] | [CALL.]latency@T=DUR | [CALL.]reply@T=TEXT | "
        "NAME@T=VALUE, an edit the program declares (the coach's driver@T=CODES). T is the "
        "logical time of a recorded call (e.g. 2.4s); CALL defaults to the program's LLM call.",
    )
    p.add_argument("trace", metavar="TRACE")
    p.add_argument(
        "--set",
        dest="edits",
        action="append",
        default=[],
        metavar="EDIT",
        help="an edit (repeatable); none reproduces the original bit for bit",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="OUT.mcap",
        help="trace to write (default: traces/runs/<TRACE name>-whatif.mcap; never TRACE)",
    )
    _reuse(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_whatif)


def _reuse(p: Any) -> None:
    from ..replay.whatif import DEFAULT_REUSE, REUSE_MEANING

    p.add_argument(
        "--reuse",
        choices=sorted(REUSE_MEANING),
        default=DEFAULT_REUSE,
        help=f"how recorded answers are reused (default {DEFAULT_REUSE}, as in whatif and "
        "sweep): " + "; ".join(f"{k}: {v}" for k, v in sorted(REUSE_MEANING.items())),
    )


def _reuse_line(match: str) -> str:
    from ..replay.whatif import DEFAULT_REUSE, REUSE_MEANING

    default = " (the default)" if match == DEFAULT_REUSE else ""
    return f"  answers reused by {match}{default}: {REUSE_MEANING[match]}"


def _default_output(trace: str, suffix: str) -> str:
    """Under traces/runs/ of the current folder (ignored by git and pytest), never beside
    the input: a corpus such as traces/ must not gain files by running a command on it."""
    stem = os.path.splitext(os.path.basename(trace))[0]
    return os.path.join("traces", "runs", f"{stem}-{suffix}")


def cmd_whatif(args: argparse.Namespace) -> int:
    from ..replay.whatif import parse_edits, whatif
    from ..trace.reader import read_trace

    trace = read_trace(args.trace)
    out = args.output or _default_output(args.trace, "whatif.mcap")
    check_output(out, inputs=(args.trace,))
    parse_edits(trace, args.edits)  # every edit is checked before anything runs
    with atomic_output(out) as tmp:
        w = whatif(
            trace,
            args.edits,
            tmp,
            command="replay whatif " + " ".join(f"--set {e}" for e in args.edits),
            match=args.reuse,
        )
    w.path = out
    if args.json:
        render.print_json(w.to_json())
        return 0
    con = render.console()
    con.print(f"what-if of {args.trace}: " + (", ".join(args.edits) or "no edits"))
    con.print(_reuse_line(args.reuse))
    by_model = [f for f in w.filled if f.by_model]
    if by_model:
        lat = sum("latency" in f.edited for f in by_model)
        con.print(
            f"  {len(by_model)} answers filled in by the declared model "
            f"[bold]{w.fill_model}[/] (first at {render.tag_text(by_model[0].key[:2])}: "
            f"{by_model[0].reason})" + (f"; {lat} of them with an edited latency" if lat else "")
        )
    replaced = len(w.filled) - len(by_model)
    if replaced:
        con.print(f"  {replaced} answers the trace did not have were given by the edits")
    if not w.filled:
        con.print("  every answer came from the trace" + (" or an edit" if args.edits else ""))
    d = w.diff
    if d.same_outputs:
        con.print("[green]outputs identical to the original[/]")
    else:
        con.print(
            f"[yellow]outputs first differ at {render.tag_text(d.first_output)}[/]: "
            f"{d.first_output_detail}; {d.differing_tags} tags differ",
            markup=True,
        )
    if w.changes:
        table = Table(title="outcome change")
        for col in ("", "original", "what-if"):
            table.add_column(col)
        for key, (a, b) in w.changes.items():
            table.add_row(key, _fmt(a), _fmt(b))
        con.print(table)
    elif w.before:
        con.print("outcome unchanged")
    con.print(f"-> {out}")
    return 0


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def add_sweep(sub: Sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="bisect the latency scale or deadline at which the outcome changes",
        description="Re-execute TRACE over a range of latency scales (every LLM latency times "
        "the factor) or deadlines: at both ends and at the recorded value, then bisecting "
        "every interval whose ends differ for the value at which the outcome class changes "
        "(e.g. the car no longer stops before the sign). Intervals whose ends agree are "
        "reported as unexplored. Saves the runs on either side of each change, which verify, "
        "and reports the tag where they first diverge.",
    )
    p.add_argument("trace", metavar="TRACE")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "--latency-scale", type=scale_range, metavar="A..B", help="factors, e.g. 0.5..2"
    )
    group.add_argument("--deadline", type=time_range, metavar="A..B", help="e.g. 50ms..2s")
    p.add_argument(
        "--tolerance",
        metavar="W",
        help="stop bisecting at this width (default 0.01 for a scale, 1 ms for a deadline)",
    )
    _reuse(p)
    p.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        help="folder for the runs on either side of each change "
        "(default: traces/runs/<TRACE name>-sweep/; never beside TRACE)",
    )
    p.add_argument("--save", dest="output", help=argparse.SUPPRESS)  # the old spelling
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_sweep)


def _tolerance(args: argparse.Namespace) -> float:
    if args.tolerance is None:
        return 0.01 if args.latency_scale else 1e6
    try:
        if args.latency_scale:
            return scale(args.tolerance)
        return float(time_value(positive=True)(args.tolerance))
    except argparse.ArgumentTypeError as e:
        raise OptionError(f"--tolerance: {e}") from None


def cmd_sweep(args: argparse.Namespace) -> int:
    from ..replay.whatif import sweep
    from ..trace.reader import read_trace

    trace = read_trace(args.trace)
    if args.latency_scale:
        param, (lo, hi) = "latency-scale", args.latency_scale
    else:
        param, (lo, hi) = "deadline", (float(args.deadline[0]), float(args.deadline[1]))
    tol = _tolerance(args)
    save = ensure_dir(args.output or _default_output(args.trace, "sweep"), "-o folder")

    def write(run: Any, path: str) -> None:
        with atomic_output(path) as tmp:
            run.save(trace, tmp)

    con = render.console(stderr=True)
    with render.status(con, f"sweeping {param} over {lo:g}..{hi:g}") as status:
        res = sweep(
            trace,
            param,
            lo,
            hi,
            tolerance=tol,
            save_dir=save,
            match=args.reuse,
            save=write,
            progress=lambda n: status.update(f"sweeping {param}: {n} runs"),
        )
    if args.json:
        render.print_json(res.to_json())
        return 0
    out = render.console()

    def show(v: float) -> str:
        return f"{v:.4g}x" if param == "latency-scale" else _t(round(v))

    table = Table(title=f"{param} sweep of {args.trace}")
    table.add_column(param)
    table.add_column("outcome")
    for pt in res.points:
        table.add_row(show(pt.value) + (" (recorded)" if pt.recorded else ""), pt.verdict)
    out.print(table)
    out.print(_reuse_line(res.match))
    for a, b in res.unexplored:
        verdict = next(p.verdict for p in res.points if p.value == a)
        out.print(
            f"between {show(a)} and {show(b)}: {verdict} at both ends; unexplored inside "
            "(the outcome may change and change back there: sweep a narrower range)"
        )
    if not res.crossings:
        out.print(f"no change of outcome found between {show(lo)} and {show(hi)}")
        return 0
    for c in res.crossings:
        out.print(
            f"[bold]critical {param}: between {show(c.below.value)} ({c.below.verdict}) and "
            f"{show(c.above.value)} ({c.above.verdict})[/]"
        )
        if c.first_divergence:
            out.print(f"  the two runs first diverge at {render.tag_text(c.first_divergence)}")
        for path in c.saved:
            out.print(f"  saved {path}")
    return 0


def add_timeline(sub: Sub) -> None:
    p = sub.add_parser(
        "timeline",
        help="the tags around a moment: inputs, reactions, outputs, modes, checks",
        description="Replay TRACE and render the tags around logical time T: the journal "
        "entries each consumed, the reactions that ran (body, deadline handler, resumed body), "
        "their outputs, mode changes and deadline checks.",
    )
    p.add_argument("trace", metavar="TRACE")
    p.add_argument(
        "--around", required=True, type=time_value(), metavar="T", help="logical time, e.g. 2.4s"
    )
    p.add_argument(
        "--window", type=count(0, 10_000), default=3, help="tags on either side (default 3)"
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_timeline)


def cmd_timeline(args: argparse.Namespace) -> int:
    from rich.tree import Tree

    from ..replay.timeline import timeline
    from ..trace.reader import read_trace

    views = timeline(read_trace(args.trace), args.around, args.window)
    if args.json:
        render.print_json([v.to_json() for v in views])
        return 0
    con = render.console()
    for v in views:
        title = f"[bold]{Tag(*v.tag)}[/]"
        if v.active_modes:
            title += "  " + ", ".join(
                f"{r.rsplit('.', 1)[-1]}:{m}" for r, m in sorted(v.active_modes.items())
            )
        if v.misses:
            title += "  [red]deadline miss[/]"
        tree = Tree(title)
        for e in v.inputs:
            kind = e["kind"]
            if kind == "clock":
                tree.add(f"[cyan]clock[/] {e['reaction']} {e['reason']}: lag {_t(e['lag_ns'])}")
            elif kind == "call":
                reply = e["reply"]
                text = reply.get("text", reply) if isinstance(reply, dict) else reply
                tree.add(
                    f"[cyan]call[/] {e['name']} by {e['reaction']}: "
                    f"{render.short(text, 50)} in {_t(e['duration_ns'])}"
                )
            else:
                tree.add(f"[cyan]{kind}[/] {render.short(e.get('value'), 50)}")
        for m in v.misses:
            tree.add(
                f"[red]missed[/] {m['reaction']} at {m['where']}: lag {_t(m['lag_ns'])} > "
                f"{_t(m['deadline_ns'])}"
            )
        for reaction, kind, outputs in v.steps:
            node = tree.add(f"[green]{kind}[/] {reaction}")
            for port, value in outputs:
                node.add(f"{port.rsplit('.', 1)[-1]} = {render.short(value, 50)}")
        for reactor, a, b in v.modes:
            tree.add(f"[magenta]mode[/] {reactor}: {a} -> {b} (from the next microstep)")
        con.print(tree)
    return 0
