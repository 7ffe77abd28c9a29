"""The optional compiled build of the executor (``setup.py``): what its sources need, and
which build runs.

``mypyc_attr`` marks a class that pure-Python code may subclass once the class is compiled.
It comes from ``mypy_extensions`` where that is installed (mypyc reads the decorator by
that name); a plain install has no such package, and this identity decorator stands in.

:func:`select` runs when this module is imported, which the package does first. A compiled build
writes ``compiled.json`` beside its sources: the SHA-256 of each ``.py`` file it compiled.
Python prefers an extension module to the ``.py`` file beside it, so after an edit (or a
``git merge``) in a work tree with a compiled build the old code would run silently; and a
user may want the interpreted executor on purpose (``REPLAYKIT_PURE=1``). In both cases a
finder placed first on ``sys.meta_path`` loads those modules from their ``.py`` sources.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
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


#: Set to 1 to run the interpreted executor even where a compiled build is installed.
PURE_ENV = "REPLAYKIT_PURE"
HERE = Path(__file__).resolve().parent
MANIFEST = HERE / "compiled.json"
PACKAGE = __name__.rpartition(".")[0]


class StaleBuildWarning(UserWarning):
    """Compiled modules that were not built from the ``.py`` sources beside them."""


def compiled() -> bool:
    """Whether the executor's core runs compiled (the scheduler is an extension module)."""
    from . import scheduler

    return not str(scheduler.__file__).endswith(".py")


def build_name() -> str:
    """``mypyc-compiled`` or ``pure Python``: for benchmark tables and bug reports."""
    return "mypyc-compiled" if compiled() else "pure Python"


class _SourceFinder:
    """Finds the listed modules of this package in their ``.py`` files, nothing else."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = {f"{PACKAGE}.{n}" for n in names}

    def find_spec(
        self, fullname: str, path: object = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in self.names:
            return None
        source = HERE / f"{fullname.rpartition('.')[2]}.py"
        return importlib.util.spec_from_file_location(fullname, source)


def _read_manifest() -> dict[str, dict[str, str]]:
    try:
        data = json.loads(MANIFEST.read_text())
    except (OSError, ValueError):  # no compiled build here
        return {}
    return data if isinstance(data, dict) else {}


def _manifest() -> dict[str, str]:
    """The compiled modules and the SHA-256 of the source each was compiled from."""
    sources = _read_manifest().get("sources", {})
    return {k: v for k, v in sources.items() if isinstance(k, str) and k.isidentifier()}


def restore_docs() -> None:
    """Give compiled classes back their docstrings (mypyc drops them); the package calls
    this once its modules are imported."""
    if not compiled():
        return
    for where, doc in _read_manifest().get("class_docs", {}).items():
        module, _, name = where.partition(".")
        cls = getattr(sys.modules.get(f"{PACKAGE}.{module}"), name, None)
        if isinstance(cls, type):
            try:
                cls.__doc__ = doc
            except (AttributeError, TypeError):  # an immutable type: keeps what it has
                pass


def _stale(manifest: dict[str, str]) -> list[str]:
    stale = []
    for name, digest in manifest.items():
        try:
            actual = hashlib.sha256((HERE / f"{name}.py").read_bytes()).hexdigest()
        except OSError:
            actual = ""
        if actual != digest:
            stale.append(name)
    return stale


def select() -> None:
    """Run the interpreted modules where the compiled ones must not run (see above)."""
    manifest = _manifest()
    if not manifest or any(isinstance(f, _SourceFinder) for f in sys.meta_path):
        return
    if os.environ.get(PURE_ENV, "") != "1":
        stale = _stale(manifest)
        if not stale:
            return
        warnings.warn(
            f"the compiled executor in {HERE} is older than its sources ({', '.join(stale)}"
            "): running the pure-Python executor; rebuild with tools/install.sh, or delete "
            "compiled.json and the *.so files there",
            StaleBuildWarning,
            stacklevel=2,
        )
    sys.meta_path.insert(0, _SourceFinder(list(manifest)))


# On import, before the package imports any module that may be compiled.
select()

__all__ = [
    "PURE_ENV",
    "StaleBuildWarning",
    "build_name",
    "compiled",
    "mypyc_attr",
    "restore_docs",
    "select",
]
