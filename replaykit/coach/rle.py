"""Run-length encoded driver scripts, the notation of REFERENCE.md section 2.

A script is a whitespace-separated sequence of items. An item is an action, optionally
followed by ``xN`` to repeat it N times; an action is either one code (``3``) or a triple
``accel,head,steer`` (``2,9,14``); a parenthesised group of items may be repeated as a
whole (``(2 1x2)x5``). Each expanded action is one Driver tick of 100 ms::

    >>> parse_script("3x2 (2 1x2)x2")
    [(3,), (3,), (2,), (1,), (1,), (2,), (1,), (1,)]

Scripts come from user-editable TOML files, so the parser is strict, names the column of
the first problem, and refuses to expand past :data:`MAX_TICKS` (nested repeats could
otherwise ask for an arbitrarily large list).
"""

from __future__ import annotations

#: Upper bound on the expanded length of one script (about 2.8 hours of 100 ms ticks).
MAX_TICKS = 100_000

Action = tuple[int, ...]


class ScriptSyntaxError(ValueError):
    """A script is not valid run-length notation; the message names the column (1-based)."""

    def __init__(self, column: int, problem: str) -> None:
        self.column = column
        self.problem = problem
        super().__init__(f"column {column}: {problem}")


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.pos = 0

    def fail(self, problem: str) -> ScriptSyntaxError:
        return ScriptSyntaxError(self.pos + 1, problem)

    def peek(self) -> str:
        return self.text[self.pos] if self.pos < len(self.text) else ""

    def skip_space(self) -> None:
        while self.peek().isspace():
            self.pos += 1

    def number(self, what: str) -> int:
        start = self.pos
        while self.peek().isascii() and self.peek().isdigit():
            self.pos += 1
        if start == self.pos:
            found = repr(self.peek()) if self.peek() else "the end"
            raise self.fail(f"expected {what}, found {found}")
        return int(self.text[start : self.pos])

    def repeat(self) -> int:
        if self.peek() != "x":
            return 1
        self.pos += 1
        count = self.number("a repeat count after 'x'")
        if count < 1:
            raise self.fail("a repeat count must be at least 1")
        return count

    def sequence(self) -> list[Action]:
        out: list[Action] = []
        while True:
            self.skip_space()
            c = self.peek()
            if c == "" or c == ")":
                return out
            if c == "(":
                self.pos += 1
                inner = self.sequence()
                if self.peek() != ")":
                    raise self.fail("unclosed '('")
                if not inner:
                    raise self.fail("empty group '()'")
                self.pos += 1
                items = inner * self._checked(len(inner), self.repeat())
            else:
                action = [self.number("an action code or '('")]
                while self.peek() == ",":
                    self.pos += 1
                    action.append(self.number("a code after ','"))
                if len(action) not in (1, 3):
                    raise self.fail(f"an action has 1 or 3 codes, not {len(action)}")
                items = [tuple(action)] * self._checked(1, self.repeat())
            nxt = self.peek()
            if nxt and not nxt.isspace() and nxt != ")":
                raise self.fail(f"expected a space between items, found {nxt!r}")
            if len(out) + len(items) > MAX_TICKS:
                raise self.fail(f"script expands to more than {MAX_TICKS} ticks")
            out.extend(items)

    def _checked(self, unit: int, count: int) -> int:
        # Check before multiplying, so a huge count never allocates anything.
        if unit * count > MAX_TICKS:
            raise self.fail(f"script expands to more than {MAX_TICKS} ticks")
        return count


def parse_script(text: str) -> list[Action]:
    """Expand a run-length encoded script into one action tuple per tick."""
    parser = _Parser(text)
    actions = parser.sequence()
    if parser.peek() == ")":
        raise parser.fail("unmatched ')'")
    if not actions:
        raise ScriptSyntaxError(1, "the script is empty")
    return actions


def encode_script(actions: list[Action]) -> str:
    """Run-length encode actions (runs only, no groups); ``parse_script`` inverts it."""
    parts: list[str] = []
    i = 0
    while i < len(actions):
        j = i
        while j < len(actions) and actions[j] == actions[i]:
            j += 1
        word = ",".join(str(c) for c in actions[i])
        parts.append(word if j - i == 1 else f"{word}x{j - i}")
        i = j
    return " ".join(parts)
