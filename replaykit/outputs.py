"""Writing output files safely: whole or not at all, never over an input.

Every command that writes a trace or a figure goes through :func:`atomic_output`: the file
is written under a temporary name beside its destination and renamed onto it only when the
writer finished, so an error, an interrupt or a full disk never leaves a half-written or
schema-breaking file where a trace is expected. Failures are :class:`OutputError` (exit 2,
one line), never a traceback.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from .errors import ReplayKitError


class OutputError(ReplayKitError):
    """An output path cannot be written (exit 2)."""

    exit_code = 2


def _reason(e: OSError) -> str:
    return e.strerror or str(e)


def ensure_dir(path: str, what: str = "output folder") -> str:
    """Create ``path`` if needed and check that a file can be written into it."""
    try:
        os.makedirs(path or ".", exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create {what} {path!r}: {_reason(e)}") from None
    try:
        import tempfile  # here: start-up of commands that write nothing

        with tempfile.TemporaryFile(dir=path or "."):
            pass
    except OSError as e:
        raise OutputError(f"cannot write into {what} {path!r}: {_reason(e)}") from None
    return path


def check_output(path: str, inputs: tuple[str, ...] = ()) -> str:
    """Check that ``path`` can be written and is none of ``inputs`` (through a link too)."""
    if os.path.isdir(path):
        raise OutputError(f"cannot write {path!r}: it is a folder")
    for source in inputs:
        same = os.path.abspath(path) == os.path.abspath(source)
        with contextlib.suppress(OSError):
            same = same or os.path.samefile(path, source)
        if same:
            raise OutputError(f"{path!r} is an input of this command; give another output path")
    ensure_dir(os.path.dirname(os.path.abspath(path)), "the folder of")
    return path


@contextlib.contextmanager
def atomic_output(path: str) -> Iterator[str]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the body succeeds,
    remove it if not. The temporary name keeps the extension (writers may infer a format)."""
    folder = os.path.dirname(os.path.abspath(path))
    stem, ext = os.path.splitext(os.path.basename(path))
    try:
        import tempfile

        fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".partial{ext}", dir=folder)
        os.close(fd)
    except OSError as e:
        raise OutputError(f"cannot write {path!r}: {_reason(e)}") from None
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as e:
        raise OutputError(f"cannot write {path!r}: {_reason(e)}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
