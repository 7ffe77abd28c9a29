"""The subcommands of ``replay``. Each registers its parser and a handler returning an exit code."""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
from collections.abc import Callable
from typing import Any

from ..errors import ReplayKitError
from ..outputs import check_output
from . import render
from .keys import add_key_option, claimed_signature, signature_rows, signed_by, trusted_keys

Sub = Any  # argparse's private _SubParsersAction


def _traces(p: argparse.ArgumentParser, many: bool = False) -> None:
    p.add_argument("trace", nargs="+" if many else None, metavar="TRACE", help="an MCAP trace")


def _json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="machine-readable output")


# ------------------------------------------------------------------ verify


def add_verify(sub: Sub) -> None:
    p = sub.add_parser(
        "verify",
        help="prove traces: every record is what replaying its journal records",
        description="Rebuild each trace's program from its manifest, replay it from the "
        "recorded inputs through the recorder's own code, and compare every record (journal "
        "entries, outputs, deadline and mode events, logs, digests, summary, schemas, "
        "channels, times) and finally the whole file byte for byte. Exit 0 identical, "
        "1 divergence, 2 unusable input.",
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
    add_key_option(p)
    _json(p)
    p.set_defaults(handler=cmd_verify)


def cmd_verify(args: argparse.Namespace) -> int:
    from ..replay.verify import verify

    trusted = trusted_keys(args.key)
    worst = 0
    reports = []
    for path in args.trace:
        try:
            rep = verify(path, strict=args.strict, guard=args.guard, trusted=trusted)
        except ReplayKitError as e:
            if args.json:
                reports.append({"path": path, "error": str(e), "exit_code": e.exit_code})
            else:
                print(f"replay: error: {render.error_line(str(e))}", file=sys.stderr)
            worst = max(worst, e.exit_code)
            continue
        reports.append(rep.to_json())
        if rep.source_changed and not args.json:
            print(
                f"replay: warning: {render.error_line(path)}: the program's source differs "
                "from the one that recorded it (use --strict to refuse)",
                file=sys.stderr,
            )
        if rep.identical:
            if not args.json:
                prefix = " (recovered prefix)" if rep.truncated else ""
                render.mark_line(
                    "✓",
                    "green",
                    f" {path}: identical{prefix}: {rep.tags} tags, "
                    f"{rep.outputs} outputs, digest {rep.final_digest[:16]}"
                    + signed_by(rep.signature),
                )
        else:
            worst = max(worst, 1)
            assert rep.divergence is not None
            if not args.json:
                render.divergence(render.console(), path, rep.divergence.to_json())
            tag = render.tag_text(rep.divergence.tag)
            print(
                render.error_line(
                    f"replay: {path}: diverges at tag {tag}: {rep.divergence.message}"
                ),
                file=sys.stderr,
            )
    if args.json:
        render.print_json(reports if len(reports) != 1 else reports[0])
    return worst


# -------------------------------------------------------------------- info


def add_info(sub: Sub) -> None:
    p = sub.add_parser(
        "info",
        help="manifest, channels, duration, misses and digest of a trace, and whether it verifies",
        description="Describe TRACE: its program, configuration, clock, channels and status. "
        "It is verified first (as `replay verify` does): the duration, deadline misses and "
        "final digest are shown only for a trace that verifies, since anything else is a "
        "claim nothing has checked. Exit 0 whether or not it verifies, 2 if it is unusable. "
        "An MCAP file that is not a replaykit trace (a ROS bag, say) gets what `mcap info` "
        "prints: library, profile, messages, times, compression, channels.",
    )
    _traces(p)
    p.add_argument(
        "--no-verify",
        dest="verify",
        action="store_false",
        help="do not replay the trace (its figures are then not shown)",
    )
    _json(p)
    p.set_defaults(handler=cmd_info)


def cmd_info(args: argparse.Namespace) -> int:
    from rich.table import Table

    from ..errors import ReplayKitError
    from ..reactor.tag import format_time
    from ..replay.verify import check
    from ..trace.reader import TraceError, read_trace

    try:
        t = read_trace(args.trace)
    except TraceError:
        from .doctor import foreign_info

        if foreign_info(args.trace, args.json):  # another profile's MCAP file: mcap info
            return 0
        raise
    m = t.manifest
    verified: bool | None = None
    why = "not replayed (--no-verify)"
    signature: dict[str, Any] | None = None
    if args.verify:
        try:
            rep = check(t)
        except ReplayKitError as e:  # e.g. a program outside the allow-list: unusable
            if e.exit_code == 2:
                raise
            verified, why = False, str(e)
        else:
            verified = rep.identical
            if rep.signature is not None:
                signature = {**rep.signature.to_json(), "checked": True}
            d = rep.divergence
            why = (
                "identical"
                if d is None
                else f"diverges at tag {render.tag_text(d.tag)}: {d.message}"
            )
    proven = bool(verified)
    if signature is None and t.signatures:
        signature = claimed_signature(t)
    # Shown, never opened: proven to be the program's files only if the trace verifies.
    attachments: list[dict[str, Any]] = [
        {
            "name": a.name,
            "media_type": a.media_type,
            "bytes": len(a.data),
            "sha256": hashlib.sha256(a.data).hexdigest(),
        }
        for a in t.attachments
    ]
    data = {
        "path": t.path,
        "manifest": m.model_dump(),
        "channels": dict(sorted(t.counts.items())),
        "verified": verified,
        "verification": why,
        "logical_duration_ns": t.end_tag.time if proven else None,
        "end_tag": list(t.end_tag) if proven else None,
        "tags": len(t.digests) if proven else None,
        "deadline_misses": len(t.deadlines) if proven else None,
        "final_digest": t.final_digest if proven else None,
        "complete": bool(t.summary and t.summary.complete),
        "recovered": bool(t.summary and t.summary.recovered),
        "signature": signature,
        "attachments": attachments,
    }
    if args.json:
        render.print_json(data)
        return 0
    con = render.console()
    con.print(render.text(t.path, "bold"))
    table = Table(show_header=False, show_edge=False, box=None)
    row = table.add_row
    txt = render.text
    row("program", txt(f"{m.program.id}  (source {m.program.source_digest[:12]})"))
    row("format", str(m.format_version))
    row("clock", txt(m.clock + (" (fast)" if m.fast else "")))
    if m.backend:
        row(
            "backend",
            txt(
                ", ".join(
                    f"{k}={v}" for k, v in sorted(m.backend.items()) if not isinstance(v, dict)
                )
            ),
        )
    for k in sorted(m.config):
        if not isinstance(m.config[k], dict | list):
            row(txt(f"config.{k}"), txt(m.config[k]))
    row(
        "recorded",
        txt(
            f"{m.wall_clock_start}  replaykit {m.versions.get('replaykit')}, "
            f"python {m.versions.get('python')}"
        ),
    )
    if verified is None:
        row("verified", txt(f"no: {why}", "yellow"))
    elif verified:
        row("verified", txt("yes: every record is what replaying its journal records", "green"))
    else:
        row("verified", txt(f"NO: {why}", "bold red"))
    if proven:
        row("duration", f"{format_time(t.end_tag.time)} logical, {len(t.digests)} tags")
        row("deadline misses", str(len(t.deadlines)))
    else:
        row("duration, misses", txt("not shown: the trace is not verified", "dim"))
    status = (
        "complete"
        if data["complete"]
        else ("recovered prefix" if data["recovered"] else "incomplete")
    )
    row("status", status)
    if proven:
        row("final digest", t.final_digest)
    for name, value in signature_rows(signature):
        row(name, txt(value))
    for a in attachments:
        row(
            "attachment",
            txt(f"{a['name']} ({a['media_type']}, {a['bytes']} bytes, sha256 {a['sha256'][:12]})"),
        )
    if m.fuzz:
        row("fuzz", txt(", ".join(f"{k}={v}" for k, v in sorted(m.fuzz.items()))))
    if m.edits:
        row("edits", txt("; ".join(str(e) for e in m.edits)))
    con.print(table)
    ch = Table(title="channels")
    ch.add_column("topic")
    ch.add_column("messages", justify="right")
    for topic, n in sorted(t.counts.items()):
        ch.add_row(txt(topic), str(n))
    con.print(ch)
    return 0


# -------------------------------------------------------------------- diff


def add_diff(sub: Sub) -> None:
    p = sub.add_parser(
        "diff",
        help="where two runs part, and why (exit 0 same outputs, 1 not)",
        description="Align A and B by tag and show the first tag where their inputs differ, "
        "the first where their outputs differ, how many tags differ, and the neighbourhood "
        "of the first output difference side by side. It compares what the two traces say; "
        "`replay verify` proves each. Exit 0 same outputs, 1 different, 2 unusable input.",
    )
    p.add_argument("a", metavar="A", help="first trace")
    p.add_argument("b", metavar="B", help="second trace")
    p.add_argument("--context", type=int, default=2, help="tags shown around the first difference")
    _json(p)
    p.set_defaults(handler=cmd_diff)


def cmd_diff(args: argparse.Namespace) -> int:
    from rich.table import Table
    from rich.text import Text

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
            render.text(
                f"inputs first differ at tag {render.tag_text(rep.first_input)}: "
                f"{rep.first_input_detail}"
            )
        )
    if rep.same_outputs:
        con.print(f"[green]outputs: identical[/] ({rep.tags_a} tags)")
        return 0
    con.print(
        Text.assemble(
            (f"outputs first differ at tag {render.tag_text(rep.first_output)}", "red"),
            ": ",
            render.text(rep.first_output_detail),
        )
    )
    con.print(f"{rep.differing_tags} tags differ ({rep.tags_a} vs {rep.tags_b} tags)")
    table = Table(title="around the first difference")
    table.add_column("tag")
    table.add_column(render.text(os.path.basename(args.a)))
    table.add_column(render.text(os.path.basename(args.b)))
    for row in rep.neighbourhood:

        def cell(v: Any) -> Text:
            if v is None:
                return Text("<no tag>")
            lines = [f"{render.esc(p.rsplit('.', 1)[-1])}={render.short(x, 28)}" for p, x in v]
            return Text.from_markup("\n".join(lines) or "-", emoji=False)

        style = "dim" if row["same"] else "red"
        table.add_row(render.tag_text(row["tag"]), cell(row["a"]), cell(row["b"]), style=style)
    con.print(table)
    return 1


# ----------------------------------------------------------------- recover


def add_recover(sub: Sub) -> None:
    p = sub.add_parser(
        "recover",
        help="salvage a trace cut short by a crash",
        description="Write OUT with every complete tag of TRACE (a recording cut short by a "
        "crash or a full disk), ending at the last tag whose digest survived, with a summary "
        "marked recovered; `replay verify OUT` then proves it. OUT is written whole or not at "
        "all, and never over TRACE itself (nor a link to it).",
    )
    _traces(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="recovered trace to write")
    _json(p)
    p.set_defaults(handler=cmd_recover)


def cmd_recover(args: argparse.Namespace) -> int:
    from ..trace.recover import recover

    check_output(args.output)  # recover() itself refuses its own input, links included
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
            render.text(
                f"recovered {len(t.digests)} tags up to {render.tag_text(t.end_tag)} "
                f"({len(t.entries)} inputs, {len(t.ports)} outputs) -> {args.output}"
            )
        )
    return 0


# ----------------------------------------------------------------- upgrade


def add_upgrade(sub: Sub) -> None:
    p = sub.add_parser(
        "upgrade",
        help="convert a format-1 trace to the current format, after proving it",
        description="Replay a format-1 TRACE, check it by format 1's rules (every output "
        "record and digest of its output-only chain, every journal entry consumed) and, if "
        "it holds, write the same run as a current trace to OUT, whose digest chain covers "
        "its inputs too. Exit 0 written, 1 the old trace does not prove, 2 unusable input.",
    )
    _traces(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="trace to write")
    _json(p)
    p.set_defaults(handler=cmd_upgrade)


def cmd_upgrade(args: argparse.Namespace) -> int:
    from ..replay.upgrade import upgrade
    from ..trace.format import FORMAT_VERSION
    from ..trace.reader import TraceError

    if os.path.abspath(args.trace) == os.path.abspath(args.output):
        raise TraceError(args.output, "refusing to overwrite the trace being upgraded")
    check_output(args.output, inputs=(args.trace,))
    t = upgrade(args.trace, args.output)
    data = {"output": args.output, "tags": len(t.digests), "final_digest": t.final_digest}
    if args.json:
        render.print_json(data)
    else:
        render.console().print(
            render.text(
                f"upgraded {len(t.digests)} tags to format {FORMAT_VERSION} -> {args.output}"
            )
        )
    return 0


def _lazy(module: str, function: str) -> Callable[[Sub], None]:
    """Register a command whose module is imported only when its parser is built."""

    def register(sub: Sub) -> None:
        import importlib

        getattr(importlib.import_module(module, __package__), function)(sub)

    return register


#: Every command, in the order ``replay --help`` lists them, with what registers it. A
#: command line that names one builds only that one's parser (and imports only its module):
#: start-up is the time to import what the command needs, not every command's modules.
COMMANDS: dict[str, Callable[[Sub], None]] = {
    "run": _lazy(".run", "add_run"),
    "verify": add_verify,
    "diff": add_diff,
    "info": add_info,
    "doctor": _lazy(".doctor", "add_doctor"),
    "recover": add_recover,
    "upgrade": add_upgrade,
    "explain": _lazy(".forensics", "add_explain"),
    "whatif": _lazy(".forensics", "add_whatif"),
    "sweep": _lazy(".forensics", "add_sweep"),
    "timeline": _lazy(".forensics", "add_timeline"),
    "plot": _lazy(".plot", "add_plot"),
    "calibrate": _lazy(".calibrate", "add_calibrate"),
    "fuzz": _lazy(".fuzz", "add_fuzz"),
    "shrink": _lazy(".fuzz", "add_shrink"),
    "programs": _lazy(".programs", "add_programs"),
    "import": _lazy(".importer", "add_import"),
    "tamper": _lazy(".tamper", "add_tamper"),
    "keygen": _lazy(".keys", "add_keygen"),
}
