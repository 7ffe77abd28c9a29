"""Errors of the LF front-end, each one line in the form ``lfc`` uses: ``file:line:col: msg``.

- :class:`LFError` (exit 2): the program cannot be built: a syntax error, an unknown
  reactor, a bad connection, a construct the Python target refuses.
- :class:`LFReactionError` (exit 1): a reaction body raised while the program ran (LF's
  runtime prints the traceback and exits 1); it names where in the ``.lf`` file.
- :class:`ProgramExit` is how ``exit(n)`` in a reaction ends a run (see the executor).
"""

from __future__ import annotations

import traceback

from ..errors import ReplayKitError
from .model import Span


class LFError(ReplayKitError):
    """An LF program that cannot be built; exit code 2."""

    exit_code = 2

    def __init__(self, span: Span | None, message: str, file: str | None = None) -> None:
        self.span = span
        self.message = message
        where = str(span) if span is not None else (file or "<lf>")
        super().__init__(f"{where}: {message}")


class LFReactionError(ReplayKitError):
    """A reaction body (or deadline handler, or method it called) raised; exit code 1."""

    exit_code = 1

    def __init__(self, where: str, reaction: str, tag: str, error: BaseException) -> None:
        self.where = where
        self.reaction = reaction
        self.error = error
        detail = str(error).splitlines()[0] if str(error) else ""
        super().__init__(
            f"{where}: reaction {reaction} at tag {tag} raised "
            f"{type(error).__name__}" + (f": {detail}" if detail else "")
        )


def source_location(error: BaseException, files: set[str]) -> str | None:
    """``file:line`` of the innermost frame of ``error`` in one of the program's files."""
    found = None
    for frame in traceback.extract_tb(error.__traceback__):
        if frame.filename in files:
            found = f"{frame.filename}:{frame.lineno}"
    if found is None and isinstance(error, SyntaxError) and error.filename in files:
        found = f"{error.filename}:{error.lineno}"
    return found
