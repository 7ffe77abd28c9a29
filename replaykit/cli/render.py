"""Rendering helpers: rich consoles, tables and the divergence report."""

from __future__ import annotations

import json
import sys
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from ..reactor.tag import Tag, format_time

#: Width for output that is not a terminal: no line is wrapped or cut to fit a screen.
PIPE_WIDTH = 10_000


def console(stderr: bool = False) -> Console:
    """A console for stdout (or stderr). On a terminal: rich, wrapped to its width. Piped to
    a file or a program: plain text, never wrapped, no colour or other escape codes."""
    stream = sys.stderr if stderr else sys.stdout
    if stream.isatty():
        return Console(stderr=stderr, highlight=False, soft_wrap=False)
    return Console(
        stderr=stderr,
        highlight=False,
        soft_wrap=True,
        width=PIPE_WIDTH,
        force_terminal=False,
        color_system=None,
    )


def print_json(data: Any) -> None:
    """Machine output for ``--json``."""
    sys.stdout.write(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")


def tag_text(tag: Any) -> str:
    """``(1.2 s, 0)`` from a Tag or a [time, microstep] pair."""
    if tag is None:
        return "-"
    return str(Tag(int(tag[0]), int(tag[1])))


def short(value: Any, width: int = 48) -> str:
    """A value in at most ``width`` characters."""
    s = json.dumps(value, sort_keys=True) if not isinstance(value, str) else repr(value)
    return s if len(s) <= width else s[: width - 3] + "..."


def divergence(con: Console, path: str, div: dict[str, Any]) -> None:
    """Hypothesis-style: what differed, ``...`` for what agreed, and the inputs consumed."""
    con.print(Text(f"✗ {path}: diverges at tag {tag_text(div['tag'])}", style="bold red"))
    con.print(f"  {div['message']}")
    if div.get("reaction"):
        con.print(
            f"  reaction: {div['reaction']}"
            + (f"   port: {div['port']}" if div.get("port") else "")
        )
    if div["kind"] in ("output",):
        con.print(f"  expected: {short(div['expected'], 80)}")
        con.print(f"  actual:   {short(div['actual'], 80)}")
        table = Table(title="outputs at that tag", show_edge=False, pad_edge=False)
        table.add_column("#", justify="right")
        table.add_column("port")
        table.add_column("recorded")
        table.add_column("replayed")
        exp, act = div["expected_records"], div["actual_records"]
        for i in range(max(len(exp), len(act))):
            e = exp[i] if i < len(exp) else None
            a = act[i] if i < len(act) else None
            if e is not None and a is not None and e == a:
                table.add_row(str(i), e["port"], "...", "...", style="dim")
            else:
                table.add_row(
                    str(i),
                    (e or a or {}).get("port", ""),
                    short(e["value"]) if e else "<none>",
                    short(a["value"]) if a else "<none>",
                    style="red",
                )
        con.print(table)
    elif div.get("expected") is not None:
        con.print(f"  expected: {short(div['expected'], 80)}")
        con.print(f"  actual:   {short(div['actual'], 80)}")
    if div.get("inputs"):
        table = Table(title="journal entries consumed at that tag", show_edge=False)
        table.add_column("kind")
        table.add_column("reaction / action")
        table.add_column("#", justify="right")
        table.add_column("entry")
        for e in div["inputs"]:
            kind = e["kind"]
            if kind == "clock":
                what = f"{e['reason']} = {format_time(e['value'])}"
            elif kind == "call":
                what = f"{e['name']} -> {short(e['reply'], 50)} in {format_time(e['duration_ns'])}"
            elif kind == "random":
                what = f"{e['name']} = {e['value']}"
            else:
                what = f"value {short(e['value'])}"
            table.add_row(
                kind, e.get("reaction") or e.get("action", ""), str(e.get("index", "")), what
            )
        con.print(table)
