"""``replay doctor`` (a trace's structure, checked without replaying) and ``replay info`` on
an MCAP file that is not a replaykit trace (what ``mcap info`` would print).

Everything shown here comes from an untrusted file, so it is printed as plain text with
control characters escaped, never as rich markup.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from typing import Any

from . import render

Sub = Any


def add_doctor(sub: Sub) -> None:
    """Register ``replay doctor``."""
    p = sub.add_parser(
        "doctor",
        help="check that traces are whole and self-consistent, without replaying them",
        description="A structural check of each TRACE, like `mcap doctor`: the MCAP records, "
        "CRCs and statistics, then replaykit's format: channels and schemas, every message "
        "against its schema and at its tag's time, the manifest and summary, the order of "
        "tags, each tag's outputs against its recorded digest, the journal keys, and the "
        "summary's counts. Nothing is replayed (`replay verify` does that). Exit 0 healthy "
        "(warnings allowed), 1 problems found, 2 not a trace at all.",
    )
    p.add_argument("trace", nargs="+", metavar="TRACE", help="an MCAP trace")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_doctor)


def cmd_doctor(args: argparse.Namespace) -> int:
    """Handler of ``replay doctor``."""
    from ..errors import ReplayKitError
    from ..trace.doctor import doctor

    worst = 0
    reports: list[dict[str, Any]] = []
    out = render.console()
    for path in args.trace:
        try:
            d = doctor(path)
        except ReplayKitError as e:
            worst = max(worst, e.exit_code)
            if args.json:
                reports.append({"path": path, "error": str(e), "exit_code": e.exit_code})
            else:
                print(f"replay: error: {e}", file=sys.stderr)
            continue
        worst = max(worst, 0 if d.ok else 1)
        if args.json:
            reports.append(d.to_json())
            continue
        errors = [i for i in d.issues if i.severity == "error"]
        warnings = len(d.issues) - len(errors)
        if d.ok:
            status = "healthy" if d.complete else "healthy so far"
            note = f", {warnings} warning{'s' * (warnings != 1)}" if warnings else ""
            digest = f", final digest {d.final_digest[:16]}" if d.final_digest else ""
            line = (
                f"✓ {path}: {status}: {d.tags} tags, {d.outputs} outputs, "
                f"{d.entries} journal entries, {d.messages} messages{digest}{note}"
            )
        else:
            line = f"✗ {path}: {len(errors)} problem{'s' * (len(errors) != 1)}" + (
                f", {warnings} warning{'s' * (warnings != 1)}" if warnings else ""
            )
        out.print(safe(line), markup=False, style=None if d.ok else "red")
        for issue in d.issues:
            out.print(f"  {issue.severity}: {safe(issue.message)}", markup=False)
        if not d.ok:
            print(f"replay: {path}: {safe(errors[0].message)}", file=sys.stderr)
    if args.json:
        render.print_json(reports if len(reports) != 1 else reports[0])
    return worst


def foreign_info(path: str, as_json: bool) -> bool:
    """Print what ``mcap info`` would for an MCAP file of another profile; False (printing
    nothing) if the file is not one (a replaykit trace, or no MCAP file at all)."""
    from ..trace.format import PROFILE
    from ..trace.mcapscan import read_profile, scan

    profile = read_profile(path)
    if profile is None or profile == PROFILE:
        return False
    info = scan(path).info()
    if as_json:
        render.print_json(info)
    else:
        sys.stdout.write(mcap_info_text(info))
    return True


def mcap_info_text(info: dict[str, Any]) -> str:
    """``mcap info``'s layout: header fields, compression, channels, attachments, metadata."""
    rows = [("library:", info["library"] or ""), ("profile:", info["profile"] or "")]
    start, end = info["start_time_ns"], info["end_time_ns"]
    rows.append(("messages:", str(info["messages"])))
    if start is not None and end is not None:
        rows.append(("duration:", go_duration(end - start)))
        rows.append(("start:", _when(start)))
        rows.append(("end:", _when(end)))
    lines = _table([(safe(a), safe(b)) for a, b in rows])
    seconds = (info["duration_ns"] or 0) / 1e9
    if info["compression"]:
        lines.append("compression:")
        for name, c in info["compression"].items():
            plain, packed = c["uncompressed_bytes"], c["compressed_bytes"]
            ratio = 100 * (1 - packed / plain) if plain else 0.0
            text = (
                f"\t{safe(name)}: [{c['chunks']}/{c['of_chunks']} chunks] "
                f"[{_bytes(plain)}/{_bytes(packed)} ({ratio:.2f}%)] "
            )
            if seconds > 0:
                text += f"[{_bytes(int(packed / seconds))}/sec] "
            lines.append(text)
    lines.append("channels:")
    width = max((len(str(c["messages"])) for c in info["channels"]), default=1)
    channel_rows = []
    for c in info["channels"]:
        hz = c["hz"] if c["hz"] is not None else 0.0
        if c["schema"] is not None:
            schema = f" : {c['schema']} [{c['schema_encoding']}]"
        elif c["schema_id"]:
            schema = f" : <missing schema {c['schema_id']}>"
        else:
            schema = " : <no schema>"
        row = [f"\t({c['id']}) {safe(c['topic'])}", f"{c['messages']:>{width}} msgs ({hz:.2f} Hz)"]
        if c["metadata"]:
            meta = json.dumps(c["metadata"], separators=(",", ":"), ensure_ascii=False)
            row.append(safe(meta if len(meta) <= 50 else meta[:47] + "..."))
        channel_rows.append((*row, safe(schema)))
    lines.extend(_table(channel_rows))
    lines.append(f"attachments: {info['attachments']}")
    lines.append(f"metadata: {info['metadata']}")
    if not info["complete"]:
        lines.append(f"(read to a break: {safe(info['stopped'] or 'no footer')})")
    return "\n".join(lines) + "\n"


def safe(text: str) -> str:
    """``text`` with control characters (terminal escapes) shown as ``\\xNN``."""
    return "".join(ch if ch.isprintable() or ch == "\t" else f"\\x{ord(ch):02x}" for ch in text)


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    """Rows with their columns padded to a common width, as mcap's tables are."""
    if not rows:
        return []
    columns = max(len(r) for r in rows)
    widths = [max((len(r[i]) for r in rows if i < len(r) - 1), default=0) for i in range(columns)]
    return [
        " ".join([*(cell.ljust(w) for cell, w in zip(r[:-1], widths, strict=False)), r[-1]])
        for r in rows
    ]


def _bytes(n: int) -> str:
    value, units = float(n), ["B", "KiB", "MiB", "GiB"]
    i = 0
    while value > 1024 and i < len(units) - 1:
        value /= 1024
        i += 1
    return f"{value:.2f} {units[i]}"


def _when(ns: int) -> str:
    decimal = f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"
    moment = datetime.datetime.fromtimestamp(ns // 1_000_000_000, datetime.UTC)
    # Times in the first twenty years of the epoch are logical times, not dates.
    if moment.year < datetime.datetime.now(datetime.UTC).year - 20:
        return decimal
    fraction = f".{ns % 1_000_000_000:09d}".rstrip("0").rstrip(".")
    return f"{moment:%Y-%m-%dT%H:%M:%S}{fraction}Z ({decimal})"


def go_duration(ns: int) -> str:
    """A duration as Go's ``time.Duration.String`` writes it (``1m2.5s``, ``400ms``)."""
    if ns == 0:
        return "0s"
    sign, ns = ("-", -ns) if ns < 0 else ("", ns)
    if ns < 1_000:
        return f"{sign}{ns}ns"
    if ns < 1_000_000:
        return f"{sign}{_trim(ns / 1_000)}µs"
    if ns < 1_000_000_000:
        return f"{sign}{_trim(ns / 1_000_000)}ms"
    hours, rest = divmod(ns, 3_600_000_000_000)
    minutes, rest = divmod(rest, 60_000_000_000)
    text = f"{_trim(rest / 1e9)}s"
    if hours:
        return f"{sign}{hours}h{minutes}m{text}"
    if minutes:
        return f"{sign}{minutes}m{text}"
    return sign + text


def _trim(value: float) -> str:
    return f"{value:.9f}".rstrip("0").rstrip(".")
