"""Build replaykit; where mypyc is importable, compile the executor's core with it.

Everything else about the package is in ``pyproject.toml``. The compiled build is optional
and the same code: the modules in ``COMPILED`` are compiled from their ``.py`` sources
(which are installed beside them and remain the source of truth), and a build that cannot
compile (no mypyc in the build environment, no C compiler, a compiler error) installs the
pure-Python package with a warning. pip's isolated build environment has no mypyc, so a
plain ``pip install`` is pure Python; ``tools/install.sh`` installs mypy first and builds
without isolation. ``REPLAYKIT_PURE=1`` forces the pure-Python build (and, at run time, the
interpreted executor: ``replaykit/reactor/native.py``).

    pip install --no-build-isolation -e .   # setuptools, wheel and mypy installed

The build writes ``compiled.json`` (the SHA-256 of each compiled source) beside the
sources: an editable install builds the extensions in the work tree, where Python prefers
them to the ``.py`` files, and ``native.py`` runs the ``.py`` files of a stale build.

What stays pure Python, and why: ``reactor.py`` and ``bank.py`` (programs subclass
``Reactor``; ``Bank`` has a ``__getattr__``), ``mutable.py`` (a property in front of a
compiled slot), ``boundary.py``, ``clock.py`` and ``observer.py`` (the journal, recorders
and the determinism guard subclass them or wrap their methods per instance, which compiled
callers would bypass), ``native.py`` and ``__init__.py``.
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent
REACTOR = Path("replaykit") / "reactor"
COMPILED = [
    "action",
    "assembly",
    "connection",
    "event",
    "mode",
    "multiport",
    "port",
    "reaction",
    "reads",
    "scheduler",
    "tag",
    "timer",
    "trigger",
]
#: Written beside the sources: each compiled module's source digest (native.py).
MANIFEST = REACTOR / "compiled.json"
#: The name of the shared library of the compiled modules.
GROUP = "replaykit_reactor"


def _warn(message: str) -> None:
    print(f"replaykit: {message}; installing the pure-Python executor", file=sys.stderr)


class _OptionalBuildExt(build_ext):
    """build_ext that falls back to pure Python when the extensions cannot be built."""

    def run(self) -> None:
        try:
            super().run()
        except Exception as e:  # no compiler, a compiler error: the .py modules remain
            _warn(f"the compiled executor could not be built ({type(e).__name__}: {e})")
            self._clean()
            return
        (Path(self.build_lib) / MANIFEST).parent.mkdir(parents=True, exist_ok=True)
        text = _manifest()
        (Path(self.build_lib) / MANIFEST).write_text(text)
        if self.inplace:
            (HERE / MANIFEST).write_text(text)

    def _clean(self) -> None:
        self.extensions = []
        (Path(self.build_lib) / MANIFEST).unlink(missing_ok=True)
        _remove_inplace_build()


def _manifest() -> str:
    """The SHA-256 of each compiled source, and the docstrings of its top-level classes
    (a compiled class loses its docstring; ``native.py`` gives it back)."""
    sources, docs = {}, {}
    for name in COMPILED:
        source = (HERE / REACTOR / f"{name}.py").read_bytes()
        sources[name] = hashlib.sha256(source).hexdigest()
        for node in ast.parse(source).body:
            doc = ast.get_docstring(node) if isinstance(node, ast.ClassDef) else None
            if doc:
                docs[f"{name}.{node.name}"] = doc
    return json.dumps({"sources": sources, "class_docs": docs}, indent=1, sort_keys=True)


def _remove_inplace_build() -> None:
    """A pure build leaves no compiled modules (nor their manifest) in the work tree."""
    (HERE / MANIFEST).unlink(missing_ok=True)
    for name in COMPILED:
        for f in (HERE / REACTOR).glob(f"{name}.*.so"):
            f.unlink()
    for f in HERE.glob(f"{GROUP}__mypyc.*.so"):
        f.unlink()


def _extensions() -> list[object]:
    _remove_inplace_build()  # rebuilt below when compiling
    if os.environ.get("REPLAYKIT_PURE", "") == "1":
        return []
    try:
        from mypyc.build import mypycify
    except ImportError:
        return []  # pip's isolated build environment: the pure-Python package, quietly
    os.chdir(HERE)  # mypycify takes paths relative to the project
    try:
        return list(
            mypycify(
                [str(REACTOR / f"{name}.py") for name in COMPILED],
                opt_level="3",
                group_name=GROUP,
            )
        )
    # mypyc refused the sources: still an installable package. A type error exits
    # (SystemExit), as when the build environment lacks the runtime dependencies.
    except (Exception, SystemExit) as e:
        _warn(f"mypyc could not compile the executor ({type(e).__name__}: {e})")
        return []


setup(ext_modules=_extensions(), cmdclass={"build_ext": _OptionalBuildExt})
