"""The optional compiled build of the executor (``setup.py``): what its sources need, and
the check that a compiled build is the build of the sources beside it.

``mypyc_attr`` marks a class that pure-Python code may subclass once the class is compiled.
It comes from ``mypy_extensions`` where that is installed (mypyc reads the decorator by
that name); a plain install has no such package, and this identity decorator stands in.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

try:
    from mypy_extensions import mypyc_attr
except ImportError:  # a plain install: the decorator does nothing in pure Python anyway

    def mypyc_attr(*attrs: str, **kwattrs: object) -> Callable[[T], T]:
        """Identity decorator (``mypy_extensions.mypyc_attr`` without the package)."""

        def mark(cls: T) -> T:
            return cls

        return mark


def compiled() -> bool:
    """Whether the executor's core runs compiled (the scheduler is an extension module)."""
    from . import scheduler

    return not str(scheduler.__file__).endswith(".py")


class StaleBuild(ImportError):
    """Compiled modules that were not built from the ``.py`` sources beside them."""


def check_build() -> None:
    """Refuse a compiled build whose sources changed since it was built.

    Python prefers an extension module to the ``.py`` file beside it, so after an edit (or
    a ``git merge``) in a work tree with a compiled build the old code would run silently.
    The build writes the SHA-256 of every source it compiled to ``compiled.txt``.
    """
    if not compiled():
        return
    here = Path(__file__).resolve().parent
    fix = (
        "rebuild it (REPLAYKIT_COMPILE=1 pip install --no-build-isolation -e .) or delete "
        f"the extension modules (*.so) in {here}"
    )
    try:
        lines = (here / "compiled.txt").read_text().split("\n")
    except OSError:
        raise StaleBuild(f"the compiled executor in {here} has no compiled.txt: {fix}") from None
    for line in filter(None, lines):
        name, digest = line.split()
        source = here / f"{name}.py"
        try:
            actual = hashlib.sha256(source.read_bytes()).hexdigest()
        except OSError:
            actual = ""
        if actual != digest:
            raise StaleBuild(f"{source} changed since the executor was compiled: {fix}")


__all__ = ["StaleBuild", "check_build", "compiled", "mypyc_attr"]
