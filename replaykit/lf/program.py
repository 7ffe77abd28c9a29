"""An LF program: its main file, every file it imports, and its reactor classes.

:func:`load` parses the main file and, transitively, the files it imports (relative paths,
or ``<package/...>`` looked up as ``lfc`` does: ``build/lfc_include/<pkg>/src/lib``,
``lf-packages/<pkg>/src/lib`` under the package root, then ``$LF_PACKAGES``). It resolves
reactor names per file (a file sees its own reactors and what it imports, under their
aliases), linearizes ``extends`` (superclasses first, a diamond's shared base once), and
computes the program's source digest: SHA-256 over every ``.lf`` file and every file named
by the ``files`` target property, each under its path relative to the main file.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from typing import Any

from .errors import LFError
from .model import Import, Model, ReactorDecl, Span, Time
from .syntax import parse

#: Target properties the executor honours; the rest are accepted and have no meaning here.
HONOURED = ("timeout", "fast", "keepalive", "files")
#: Target properties only federated or containerised programs use.
FEDERATED_ONLY = (
    "coordination",
    "coordination-options",
    "clock-sync",
    "clock-sync-options",
    "auth",
    "comm-type",
    "DNET",
    "docker",
    "docker-compose-override",
)


@dataclass
class Program:
    """A loaded LF program (nothing built or run yet)."""

    path: str
    main: ReactorDecl
    models: dict[str, Model]
    #: Per file: local reactor name -> declaration.
    scopes: dict[str, dict[str, ReactorDecl]]
    properties: dict[str, Any]
    digest: str
    #: Files beside the program it may import as Python modules (``files``), by path.
    extra_files: list[str] = field(default_factory=list)
    #: The text of every ``.lf`` file as read (what the digest covers), by path.
    texts: dict[str, str] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The main reactor's name (the file's name if it has none)."""
        return self.main.name

    @property
    def timeout(self) -> int | None:
        t = self.properties.get("timeout")
        return t.ns if isinstance(t, Time) else (int(t) if isinstance(t, int) else None)

    @property
    def fast(self) -> bool:
        return self.properties.get("fast") is True

    @property
    def keepalive(self) -> bool:
        """The ``keepalive`` property; unset, true if the program has a physical action
        (as ``lfc`` sets it, GeneratorUtils)."""
        value = self.properties.get("keepalive")
        if value is not None:
            return value is True
        return any(
            a.origin == "physical"
            for m in self.models.values()
            for r in m.reactors
            for a in r.actions
        )

    @property
    def source_dir(self) -> str:
        return os.path.dirname(self.path)

    @property
    def package_dir(self) -> str:
        """Parent of the nearest enclosing directory named ``src`` (``lf.package_directory()``)."""
        d = self.source_dir
        while True:
            if os.path.basename(d) == "src":
                return os.path.dirname(d)
            parent = os.path.dirname(d)
            if parent == d:
                return self.source_dir
            d = parent

    def resolve(self, file: str, name: str, span: Span) -> ReactorDecl:
        """The reactor class ``name`` as seen from ``file``."""
        decl = self.scopes[file].get(name)
        if decl is None:
            known = ", ".join(sorted(self.scopes[file])) or "none"
            raise LFError(span, f"unknown reactor '{name}' (known here: {known})")
        return decl

    def linearize(self, decl: ReactorDecl) -> list[ReactorDecl]:
        """``decl`` and its superclasses, superclasses first, each once."""
        out: list[ReactorDecl] = []
        self._linearize(decl, out, [])
        return out

    def _linearize(self, decl: ReactorDecl, out: list[ReactorDecl], path: list[str]) -> None:
        if decl in out:
            return
        if decl.name in path:
            raise LFError(decl.span, f"reactor '{decl.name}' extends itself")
        for sup in decl.extends:
            self._linearize(self.resolve(decl.file, sup, decl.span), out, [*path, decl.name])
        out.append(decl)

    def import_dirs(self) -> list[str]:
        """Folders the program's ``files`` make importable (each entry's parent)."""
        out: list[str] = []
        for entry in _entries(self.properties.get("files")):
            folder = os.path.dirname(os.path.normpath(os.path.join(self.source_dir, entry)))
            if folder not in out:
                out.append(folder)
        if self.source_dir not in out:
            out.append(self.source_dir)
        return out

    def files(self) -> list[str]:
        """Every file whose content the digest covers."""
        return [*self.models, *self.extra_files]


def load(path: str) -> Program:
    """Load the program whose main reactor is in ``path``."""
    path = os.path.abspath(path)
    models: dict[str, Model] = {}
    scopes: dict[str, dict[str, ReactorDecl]] = {}
    texts: dict[str, str] = {}
    _load_file(path, models, scopes, texts, None)
    main_model = models[path]
    mains = [r for r in main_model.reactors if r.main]
    if not mains:
        raise LFError(None, "no main reactor", file=path)
    if len(mains) > 1:
        raise LFError(mains[1].span, "a file may have only one main reactor")
    main = mains[0]
    if main.federated:
        raise LFError(main.span, "federated programs are not supported (one process, no RTI)")
    if main_model.target is None:
        raise LFError(None, "no target declaration (expected 'target Python')", file=path)
    if main_model.target != "Python":
        raise LFError(
            main_model.target_span,
            f"target {main_model.target} is not supported; replaykit runs the Python target",
        )
    props = dict(main_model.properties)
    for key in props:
        if key in FEDERATED_ONLY:
            raise LFError(
                main_model.target_span, f"target property '{key}' needs a federated program"
            )
    if props.get("protobufs"):
        raise LFError(main_model.target_span, "target property 'protobufs' is not supported")
    extra = _files_property(props.get("files"), os.path.dirname(path))
    digest = _digest(path, texts, extra)
    return Program(path, main, models, scopes, props, digest, extra, texts)


def _load_file(
    path: str,
    models: dict[str, Model],
    scopes: dict[str, dict[str, ReactorDecl]],
    texts: dict[str, str],
    span: Span | None,
) -> None:
    if path in models:
        return
    # The main file's errors are prefixed with its path; an import's name the file.
    what = "" if span is None else f" {path}"
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise LFError(span, f"cannot read{what}: {e.strerror}", file=path) from None
    except UnicodeDecodeError:
        raise LFError(span, f"cannot read{what}: not UTF-8 text", file=path) from None
    model = parse(text, path)
    models[path] = model
    texts[path] = text
    scope: dict[str, ReactorDecl] = {}
    for r in model.reactors:
        if not r.main:
            scope[r.name] = r
    scopes[path] = scope
    for imp in model.imports:
        target = _import_path(path, imp)
        _load_file(target, models, scopes, texts, imp.span)
        theirs = {r.name: r for r in models[target].reactors if not r.main}
        for cls, local in imp.names:
            decl = theirs.get(cls)
            if decl is None:
                raise LFError(imp.span, f"reactor '{cls}' is not defined in {imp.path}")
            scope[local] = decl


def _import_path(importer: str, imp: Import) -> str:
    here = os.path.dirname(importer)
    if not imp.package:
        return os.path.normpath(os.path.join(here, imp.path))
    pkg, _, rest = imp.path.partition("/")
    file = rest or f"{imp.names[0][0]}.lf"
    root = _package_root(here)
    candidates = [
        os.path.join(root, "build", "lfc_include", pkg, "src", "lib", file),
        os.path.join(root, "lf-packages", pkg, "src", "lib", file),
    ]
    extra = os.environ.get("LF_PACKAGES")
    if extra:
        candidates.append(os.path.join(extra, pkg, "src", "lib", file))
    for c in candidates:
        if os.path.isfile(c):
            return os.path.normpath(c)
    raise LFError(imp.span, f"package <{imp.path}> not found (looked in {', '.join(candidates)})")


def _package_root(directory: str) -> str:
    d = directory
    while True:
        if os.path.basename(d) == "src":
            return os.path.dirname(d)
        parent = os.path.dirname(d)
        if parent == d:
            return directory
        d = parent


def _entries(value: Any) -> list[str]:
    if value is None:
        return []
    return [str(v) for v in (value if isinstance(value, list) else [value])]


def _files_property(value: Any, base: str) -> list[str]:
    out: list[str] = []
    for item in _entries(value):
        p = os.path.normpath(os.path.join(base, str(item)))
        if os.path.isdir(p):
            for dirpath, _dirs, names in sorted(os.walk(p)):
                out.extend(os.path.join(dirpath, n) for n in sorted(names))
        elif os.path.isfile(p):
            out.append(p)
    return out


def _digest(main: str, texts: dict[str, str], extra: list[str]) -> str:
    """SHA-256 over each file's path relative to the main file's folder and its content
    (the ``.lf`` files as parsed, the ``files`` as they are now)."""
    base = os.path.dirname(main)
    contents: dict[str, bytes] = {p: t.encode() for p, t in texts.items()}
    for f in extra:
        with open(f, "rb") as fh:
            contents[f] = fh.read()
    h = hashlib.sha256(b"replaykit lf source v1\n")
    for f in sorted(contents, key=lambda p: os.path.relpath(p, base)):
        data = contents[f]
        rel = os.path.relpath(f, base).replace(os.sep, "/")
        h.update(f"{rel}\n{len(data)}\n".encode())
        h.update(data)
    return h.hexdigest()


def source_digest(path: str) -> str:
    """The digest of the program whose main file is ``path`` (its imports and files too)."""
    return load(path).digest
