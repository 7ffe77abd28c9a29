"""The optional compiled executor (setup.py, replaykit/reactor/native.py): either build runs
the same program identity, the modules the determinism guard wraps stay interpreted, and
``REPLAYKIT_PURE=1`` or a stale build runs the ``.py`` sources."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import replaykit.reactor
from replaykit.programs import Built, ProgramSpec
from replaykit.reactor import native

REACTOR = Path(replaykit.reactor.__file__).resolve().parent

# Digest of a compiled module and of the package, then report which build ran.
PROBE = """
import json
from replaykit.programs import ProgramSpec
from replaykit.reactor import native, scheduler
spec = ProgramSpec("p", lambda c, l: None, ("replaykit.reactor.scheduler", "replaykit.reactor"))
print(json.dumps([spec.source_digest(), native.build_name(), scheduler.__file__]))
"""


def _build(config: object, live: object) -> Built:
    raise AssertionError("not built in these tests")


def _expected_digest() -> str:
    """What source_digest must be: the .py files, named, in order (computed here)."""
    h = hashlib.sha256()
    h.update(b"scheduler.py")
    h.update((REACTOR / "scheduler.py").read_bytes())
    for f in sorted(REACTOR.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _probe(pure: bool) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != native.PURE_ENV}
    if pure:
        env[native.PURE_ENV] = "1"
    out = subprocess.run(
        [sys.executable, "-c", PROBE],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    result: list[str] = json.loads(out.stdout)
    return result


def test_the_program_identity_is_the_python_source_in_either_build() -> None:
    spec = ProgramSpec("p", _build, ("replaykit.reactor.scheduler", "replaykit.reactor"))
    assert spec.source_digest() == _expected_digest()
    pure = _probe(pure=True)
    assert pure == [_expected_digest(), "pure Python", str(REACTOR / "scheduler.py")]
    default = _probe(pure=False)
    assert default[0] == _expected_digest()
    # Without REPLAYKIT_PURE, a run uses the compiled build where one is installed and
    # current (its manifest lists every source, unchanged), and says so.
    manifest = native._manifest()
    built = bool(manifest) and not native._stale(manifest)
    assert default[1] == ("mypyc-compiled" if built else "pure Python")
    assert default[2].endswith(".py") == (not built)


def test_what_programs_subclass_or_the_guard_wraps_stays_interpreted() -> None:
    from replaykit.journal import boundary as journal_boundary
    from replaykit.reactor import bank, boundary, clock, mutable, observer, reactor

    for module in (reactor, bank, mutable, boundary, clock, observer, journal_boundary):
        assert str(module.__file__).endswith(".py"), module.__name__


def test_a_stale_build_is_detected_by_source_digest() -> None:
    digest = hashlib.sha256((REACTOR / "tag.py").read_bytes()).hexdigest()
    assert native._stale({"tag": digest}) == []
    assert native._stale({"tag": "0" * 64, "no_such_module": digest}) == ["tag", "no_such_module"]


def test_the_mypyc_attr_stand_in_returns_the_class() -> None:
    class C:
        pass

    assert native.mypyc_attr(allow_interpreted_subclasses=True)(C) is C


def test_classes_keep_their_docstrings_in_either_build() -> None:
    import ast
    import inspect

    from replaykit.reactor import scheduler, tag

    for module, name in ((scheduler, "Environment"), (tag, "Tag")):
        source = (REACTOR / f"{module.__name__.rpartition('.')[2]}.py").read_text()
        node = next(
            n for n in ast.parse(source).body if isinstance(n, ast.ClassDef) and n.name == name
        )
        assert inspect.getdoc(getattr(module, name)) == ast.get_docstring(node)
