"""Rendering helpers: rich consoles, tables and the divergence report.

Everything a trace says is untrusted text. Before it reaches a terminal it goes through
:func:`clean` (escape sequences, C0 and C1 control characters and bidirectional overrides
removed, lone surrogates made visible) and is never parsed as rich markup: it enters a
:class:`~rich.text.Text` (:func:`text`), or a markup string only escaped (:func:`esc`).
Consoles print no emoji codes and highlight nothing.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any, TextIO, cast

from ..reactor.tag import Tag, format_time

if TYPE_CHECKING:  # rich is imported where it draws (start-up: README "Performance")
    from rich.console import Console
    from rich.text import Text

#: ESC sequences: CSI (``ESC [ ... final``), OSC/DCS/APC/PM/SOS strings (to BEL or ST), and
#: two-character escapes; then C1 controls spelled as single code points (CSI is U+009B).
_ESCAPES = re.compile(
    r"\x1b\[[0-?]*[ -/]*[@-~]?"
    r"|\x1b[\]PX^_][^\x07\x1b\x9c]*(?:\x07|\x1b\\|\x9c)?"
    r"|\x9b[0-?]*[ -/]*[@-~]?"
    r"|[\x90\x98\x9d\x9e\x9f][^\x07\x1b\x9c]*(?:\x07|\x1b\\|\x9c)?"
    r"|\x1b[ -~]?"
)
#: What remains to drop: C0 (tab and newlines become spaces), DEL, C1, and the bidi
#: embedding, override and isolate controls that reorder what a terminal shows.
_CONTROLS = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")
_SPACES = re.compile(r"[\t\n\r]")
_SURROGATES = re.compile(r"[\ud800-\udfff]")


def shown(bar: Any) -> contextlib.AbstractContextManager[Any]:
    """A rich progress bar as a context, or nothing when it is disabled (not a terminal,
    ``--json``): rich 13 writes a newline when a disabled bar stops, which would be a
    second line of a one-line error."""
    return contextlib.nullcontext() if bar.disable else bar


@contextlib.contextmanager
def status(con: Console, message: str) -> Iterator[Any]:
    """``con.status(message)`` on a terminal; elsewhere an object whose ``update`` does
    nothing (for the same reason as :func:`shown`)."""
    if con.is_terminal:
        with con.status(message) as live:
            yield live
    else:
        yield _Silent()


class _Silent:
    def update(self, *args: Any, **kwargs: Any) -> None:
        pass


def clean(value: Any) -> str:
    """``value`` as text safe for a terminal: no escape sequence or control character."""
    s = value if isinstance(value, str) else str(value)
    if s.isprintable():
        return s
    s = _ESCAPES.sub("", s)
    s = _SPACES.sub(" ", s)
    s = _CONTROLS.sub("", s)
    return _SURROGATES.sub(lambda m: f"\\u{ord(m.group()):04x}", s)


def text(value: Any, style: str = "") -> Text:
    """Untrusted text as a rich Text: cleaned, never parsed as markup."""
    from rich.text import Text

    return Text(clean(value), style=style)


def esc(value: Any) -> str:
    """Untrusted text to put inside a markup string: cleaned and markup-escaped."""
    from rich.markup import escape

    return escape(clean(value))


def error_line(message: str) -> str:
    """A one-line message for stderr: cleaned, so a trace's text cannot break the line."""
    return clean(message)


#: Width for output that is not a terminal: no line is wrapped or cut to fit a screen.
PIPE_WIDTH = 10_000


def console(stderr: bool = False) -> Console:
    """A console for stdout (or stderr). On a terminal: rich, wrapped to its width. Piped to
    a file or a program: plain text, never wrapped, no colour or other escape codes."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    if stream.isatty():
        return Console(stderr=stderr, highlight=False, soft_wrap=False, emoji=False)
    return Console(
        file=cast("TextIO", _Unpadded(stream)),
        highlight=False,
        soft_wrap=True,
        width=PIPE_WIDTH,
        force_terminal=False,
        color_system=None,
        emoji=False,
    )


class _Unpadded(io.TextIOBase):
    """Writes each line to ``stream`` without trailing spaces.

    rich pads every cell of a table to its column's width, and unwrapped (on a pipe) one
    long value widens its column for every row: thousands of spaces a line in a file.
    """

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream
        self._line = ""

    def write(self, s: str) -> int:
        *lines, self._line = (self._line + s).split("\n")
        for line in lines:
            self._stream.write(line.rstrip(" ") + "\n")
        return len(s)

    def flush(self) -> None:
        if self._line:
            self._stream.write(self._line)
            self._line = ""
        self._stream.flush()

    def isatty(self) -> bool:
        return False


def mark_line(symbol: str, style: str, message: str) -> None:
    """``symbol message`` on stdout, the symbol in ``style`` on a terminal. Elsewhere it is
    written as the plain text a piped :func:`console` would print, without importing rich:
    a script's ``replay verify`` pays only for what it prints (README "Performance")."""
    if sys.stdout.isatty():
        from rich.text import Text

        console().print(Text.assemble((symbol, style), clean(message)))
    else:
        sys.stdout.write(f"{symbol}{clean(message)}\n")


def print_json(data: Any) -> None:
    """Machine output for ``--json`` (ASCII: every control character is escaped)."""
    sys.stdout.write(json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")


def tag_text(tag: Any) -> str:
    """``(1.2 s, 0)`` from a Tag or a [time, microstep] pair."""
    if tag is None:
        return "-"
    return str(Tag(int(tag[0]), int(tag[1])))


def short(value: Any, width: int = 48) -> str:
    """A value in at most ``width`` characters, safe to print and to put in markup."""
    from rich.markup import escape

    s = json.dumps(value, sort_keys=True) if not isinstance(value, str) else repr(value)
    s = clean(s)
    return escape(s if len(s) <= width else s[: width - 3] + "...")


def divergence(con: Console, path: str, div: dict[str, Any]) -> None:
    """Hypothesis-style: what differed, ``...`` for what agreed, and the inputs consumed."""
    from rich.table import Table

    con.print(text(f"✗ {path}: diverges at tag {tag_text(div['tag'])}", "bold red"))
    con.print(text(f"  {div['message']}"))
    if div.get("reaction"):
        con.print(
            text(
                f"  reaction: {div['reaction']}"
                + (f"   port: {div['port']}" if div.get("port") else "")
            )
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
                table.add_row(str(i), text(e["port"]), "...", "...", style="dim")
            else:
                table.add_row(
                    str(i),
                    text((e or a or {}).get("port", "")),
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
                what = f"{esc(e['reason'])} = {format_time(e['value'])}"
            elif kind == "call":
                what = (
                    f"{esc(e['name'])} -> {short(e['reply'], 50)} in "
                    f"{format_time(e['duration_ns'])}"
                )
            elif kind == "random":
                what = f"{esc(e['name'])} = {e['value']}"
            else:
                what = f"value {short(e['value'])}"
            table.add_row(
                text(kind),
                text(e.get("reaction") or e.get("action", "")),
                str(e.get("index", "")),
                what,
            )
        con.print(table)
