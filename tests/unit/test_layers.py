"""The layers (DESIGN.md, README "Layers"): dependencies point downwards only.

Every import between replaykit's packages is read from the source (lazy imports inside
functions included), and the chain ``reactor <- journal <- trace <- replay <- cli`` is
checked: no layer imports one above it, and the executor imports nothing of replaykit but
its errors. The README's Layout and layer table must list every package.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "replaykit"

#: What each layer of the chain may import from replaykit, besides itself.
CHAIN = {
    "reactor": {"errors"},
    "journal": {"errors", "reactor"},
    "trace": {"errors", "reactor", "journal", "programs", "__version__"},
    "replay": {"errors", "reactor", "journal", "trace", "programs", "stats", "__version__"},
}
#: Imports that break the rule today, each with the reason and where it is to go.
KNOWN: dict[tuple[str, str], str] = {}


def _modules() -> dict[str, Path]:
    out = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = f.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _imports(module: str, source: str, is_package: bool = False) -> set[str]:
    """replaykit modules (or names) ``module`` imports, as absolute dotted names."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "replaykit"}
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                base = node.module or ""
            else:
                here = module.split(".") if is_package else module.split(".")[:-1]
                here = here[: len(here) - (node.level - 1)]
                base = ".".join(here + ([node.module] if node.module else []))
            if base.split(".")[0] != "replaykit":
                continue
            found |= {base} if node.module else {f"{base}.{a.name}" for a in node.names}
    return found


def _layer(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else ""


def _edges() -> list[tuple[str, str]]:
    edges = []
    for module, path in _modules().items():
        for target in _imports(module, path.read_text(), path.name == "__init__.py"):
            a, b = _layer(module), _layer(target)
            if a and b and a != b:
                edges.append((module, b))
    return edges


def test_the_chain_points_downwards_only() -> None:
    bad = []
    for module, target in _edges():
        layer = _layer(module)
        if layer in CHAIN and target not in CHAIN[layer] and (module, target) not in KNOWN:
            bad.append(f"{module} imports replaykit.{target}")
        if target == "cli" and layer != "cli":
            bad.append(f"{module} imports the command line")
    assert bad == []


def test_the_known_exceptions_still_exist() -> None:
    # An exception that no longer happens is removed from KNOWN, so the rule tightens.
    assert set(KNOWN) <= set(_edges())


def test_the_checker_sees_lazy_and_relative_imports() -> None:
    # Planted: what a violation looks like to the checker.
    source = "def f():\n    from ..replay.verify import verify\n    from .. import fuzz\n"
    found = _imports("replaykit.trace.planted", source)
    assert found == {"replaykit.replay.verify", "replaykit.fuzz"}
    assert {_layer(t) for t in found} - CHAIN["trace"] == {"replay", "fuzz"}


def test_the_readme_lists_every_package() -> None:
    readme = (ROOT / "README.md").read_text()
    layout = readme[readme.index("## Layout") :]
    layout = layout[: layout.index("\n## ", 4)]
    packages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"}
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    for name in sorted(packages):
        assert f"replaykit/{name}/" in layout, f"README Layout and layers miss {name}/"
    for name in sorted(modules):
        assert f"replaykit/{name}.py" in layout, f"README Layout and layers miss {name}.py"
    rows = {}
    for line in layout.splitlines():
        if m := re.match(r"\| `replaykit/([a-z_]+)[/.a-z]*` \|[^|]*\| (.*) \|$", line):
            rows[m.group(1)] = m.group(2)
    assert set(rows) == packages | modules


def test_the_readme_layer_table_says_what_each_package_imports() -> None:
    readme = (ROOT / "README.md").read_text()
    claimed: dict[str, set[str]] = {}
    for line in readme.splitlines():
        if m := re.match(r"\| `replaykit/([a-z_]+)[/.a-z]*` \|[^|]*\| (.*) \|$", line):
            cell = m.group(2).split("(")[0]
            names = {n.strip() for n in cell.split(",")} - {"nothing", ""}
            claimed[m.group(1)] = names
    actual: dict[str, set[str]] = {}
    for module, target in _edges():
        if (module, target) not in KNOWN and target not in ("errors", "__version__"):
            actual.setdefault(_layer(module), set()).add(target)
    for package, names in claimed.items():
        if "everything" in names or package in ("__init__", "scenarios"):
            continue
        assert actual.get(package, set()) == names, package
