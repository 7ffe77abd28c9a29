"""The subcommands of ``replay``. Each registers its parser and a handler returning an exit code."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from typing import Any

from rich.table import Table

from ..errors import ReplayKitError
from ..reactor.tag import format_time
from . import render

Sub = Any  # argparse's private _SubParsersAction


class OptionError(ReplayKitError):
    """An option's value does not parse (exit 2, one line)."""


def _traces(p: argparse.ArgumentParser, many: bool = False) -> None:
    p.add_argument("trace", nargs="+" if many else None, metavar="TRACE", help="an MCAP trace")


def _json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="machine-readable output")


# ------------------------------------------------------------------ verify


def add_verify(sub: Sub) -> None:
    p = sub.add_parser(
        "verify",
        help="re-execute traces and prove their outputs bit-identical",
        description="Rebuild each trace's program from its manifest, re-execute "
        "it from the recorded inputs and compare every output record and digest. "
        "Exit 0 identical, 1 divergence, 2 unusable input.",
    )
    _traces(p, many=True)
    p.add_argument(
        "--strict",
        action="store_true",
        help="refuse a trace whose program source changed since it was recorded",
    )
    p.add_argument(
        "--no-guard",
        dest="guard",
        action="store_false",
        help="replay without the determinism guard (which fails a reaction that reads the "
        "clock, randomness, the environment or the network outside the journal boundary)",
    )
    _json(p)
    p.set_defaults(handler=cmd_verify)


def cmd_verify(args: argparse.Namespace) -> int:
    from ..replay.verify import verify

    con = render.console()
    worst = 0
    reports = []
    for path in args.trace:
        try:
            rep = verify(path, strict=args.strict, guard=args.guard)
        except ReplayKitError as e:
            if args.json:
                reports.append({"path": path, "error": str(e), "exit_code": e.exit_code})
            else:
                print(f"replay: error: {e}", file=sys.stderr)
            worst = max(worst, e.exit_code)
            continue
        reports.append(rep.to_json())
        if rep.source_changed and not args.json:
            print(
                f"replay: warning: {path}: the program's source differs from the one "
                "that recorded it (use --strict to refuse)",
                file=sys.stderr,
            )
        if rep.identical:
            if not args.json:
                prefix = " (recovered prefix)" if rep.truncated else ""
                con.print(
                    f"[green]✓[/] {path}: identical{prefix}: {rep.tags} tags, "
                    f"{rep.outputs} outputs, digest {rep.final_digest[:16]}"
                )
        else:
            worst = max(worst, 1)
            assert rep.divergence is not None
            if not args.json:
                render.divergence(con, path, rep.divergence.to_json())
            tag = render.tag_text(rep.divergence.tag)
            print(
                f"replay: {path}: diverges at tag {tag}: {rep.divergence.message}", file=sys.stderr
            )
    if args.json:
        render.print_json(reports if len(reports) != 1 else reports[0])
    return worst


# -------------------------------------------------------------------- info


def add_info(sub: Sub) -> None:
    p = sub.add_parser(
        "info",
        help="manifest, channels, duration, misses and digest of a trace",
        description="What TRACE holds. An MCAP file that is not a replaykit trace (a ROS bag, "
        "say) gets what `mcap info` prints: library, profile, messages, times, compression, "
        "channels.",
    )
    _traces(p)
    _json(p)
    p.set_defaults(handler=cmd_info)


def cmd_info(args: argparse.Namespace) -> int:
    from ..trace.reader import TraceError, read_trace

    try:
        t = read_trace(args.trace)
    except TraceError:
        from .doctor import foreign_info

        if foreign_info(args.trace, args.json):  # another profile's MCAP file: mcap info
            return 0
        raise
    m = t.manifest
    data = {
        "path": t.path,
        "manifest": m.model_dump(),
        "channels": dict(sorted(t.counts.items())),
        "logical_duration_ns": t.end_tag.time,
        "end_tag": list(t.end_tag),
        "tags": len(t.digests),
        "deadline_misses": len(t.deadlines),
        "final_digest": t.final_digest,
        "complete": bool(t.summary and t.summary.complete),
        "recovered": bool(t.summary and t.summary.recovered),
    }
    if args.json:
        render.print_json(data)
        return 0
    con = render.console()
    con.print(f"[bold]{t.path}[/]")
    table = Table(show_header=False, show_edge=False, box=None)
    table.add_row("program", f"{m.program.id}  (source {m.program.source_digest[:12]})")
    table.add_row("format", str(m.format_version))
    table.add_row("clock", f"{m.clock}" + (" (fast)" if m.fast else ""))
    if m.backend:
        table.add_row(
            "backend",
            ", ".join(f"{k}={v}" for k, v in sorted(m.backend.items()) if not isinstance(v, dict)),
        )
    for k in sorted(m.config):
        if not isinstance(m.config[k], dict | list):
            table.add_row(f"config.{k}", str(m.config[k]))
    table.add_row(
        "recorded",
        f"{m.wall_clock_start}  replaykit {m.versions.get('replaykit')}, "
        f"python {m.versions.get('python')}",
    )
    table.add_row("duration", f"{format_time(t.end_tag.time)} logical, {len(t.digests)} tags")
    table.add_row("deadline misses", str(len(t.deadlines)))
    status = (
        "complete"
        if data["complete"]
        else ("recovered prefix" if data["recovered"] else "incomplete")
    )
    table.add_row("status", status)
    table.add_row("final digest", t.final_digest)
    if m.fuzz:
        table.add_row("fuzz", ", ".join(f"{k}={v}" for k, v in sorted(m.fuzz.items())))
    if m.edits:
        table.add_row("edits", "; ".join(str(e) for e in m.edits))
    con.print(table)
    ch = Table(title="channels")
    ch.add_column("topic")
    ch.add_column("messages", justify="right")
    for topic, n in sorted(t.counts.items()):
        ch.add_row(topic, str(n))
    con.print(ch)
    return 0


# -------------------------------------------------------------------- diff


def add_diff(sub: Sub) -> None:
    p = sub.add_parser("diff", help="where two runs part, and why (exit 0 same outputs, 1 not)")
    p.add_argument("a", metavar="A", help="first trace")
    p.add_argument("b", metavar="B", help="second trace")
    p.add_argument("--context", type=int, default=2, help="tags shown around the first difference")
    _json(p)
    p.set_defaults(handler=cmd_diff)


def cmd_diff(args: argparse.Namespace) -> int:
    from ..replay.diff import diff
    from ..trace.reader import read_trace

    rep = diff(read_trace(args.a), read_trace(args.b), context=args.context)
    if not rep.same_outputs:
        print(
            f"replay: outputs differ from tag {render.tag_text(rep.first_output)} on "
            f"({rep.differing_tags} tags)",
            file=sys.stderr,
        )
    if args.json:
        render.print_json(rep.to_json())
        return 0 if rep.same_outputs else 1
    con = render.console()
    if rep.first_input is None:
        con.print("inputs: identical")
    else:
        con.print(
            f"inputs first differ at tag {render.tag_text(rep.first_input)}: "
            f"{rep.first_input_detail}",
            markup=False,
        )
    if rep.same_outputs:
        con.print(f"[green]outputs: identical[/] ({rep.tags_a} tags)")
        return 0
    con.print(
        f"[red]outputs first differ at tag {render.tag_text(rep.first_output)}[/]: "
        f"{rep.first_output_detail}"
    )
    con.print(f"{rep.differing_tags} tags differ ({rep.tags_a} vs {rep.tags_b} tags)")
    table = Table(title="around the first difference")
    table.add_column("tag")
    table.add_column(os.path.basename(args.a))
    table.add_column(os.path.basename(args.b))
    for row in rep.neighbourhood:

        def cell(v: Any) -> str:
            if v is None:
                return "<no tag>"
            return "\n".join(f"{p.rsplit('.', 1)[-1]}={render.short(x, 28)}" for p, x in v) or "-"

        style = "dim" if row["same"] else "red"
        table.add_row(render.tag_text(row["tag"]), cell(row["a"]), cell(row["b"]), style=style)
    con.print(table)
    return 1


# ----------------------------------------------------------------- recover


def add_recover(sub: Sub) -> None:
    p = sub.add_parser("recover", help="salvage a trace cut short by a crash")
    _traces(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="recovered trace to write")
    _json(p)
    p.set_defaults(handler=cmd_recover)


def cmd_recover(args: argparse.Namespace) -> int:
    from ..trace.recover import recover

    os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
    t = recover(args.trace, args.output)
    data = {
        "output": args.output,
        "end_tag": list(t.end_tag),
        "tags": len(t.digests),
        "entries": len(t.entries),
        "outputs": len(t.ports),
        "final_digest": t.final_digest,
    }
    if args.json:
        render.print_json(data)
    else:
        render.console().print(
            f"recovered {len(t.digests)} tags up to {render.tag_text(t.end_tag)} "
            f"({len(t.entries)} inputs, {len(t.ports)} outputs) -> {args.output}"
        )
    return 0


def _lazy(module: str, function: str) -> Callable[[Sub], None]:
    """Register a command whose module is imported only when the parser is built."""

    def register(sub: Sub) -> None:
        import importlib

        getattr(importlib.import_module(module, __package__), function)(sub)

    return register


REGISTRARS: list[Callable[[Sub], None]] = [
    _lazy(".run", "add_run"),
    add_verify,
    add_diff,
    add_info,
    _lazy(".doctor", "add_doctor"),
    add_recover,
    _lazy(".forensics", "add_explain"),
    _lazy(".forensics", "add_whatif"),
    _lazy(".forensics", "add_sweep"),
    _lazy(".forensics", "add_timeline"),
    _lazy(".plot", "add_plot"),
    _lazy(".plot", "add_calibrate"),
    _lazy(".fuzz", "add_fuzz"),
    _lazy(".fuzz", "add_shrink"),
    _lazy(".programs", "add_programs"),
    _lazy(".importer", "add_import"),
    _lazy(".tamper", "add_tamper"),
]
