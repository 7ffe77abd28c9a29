"""The allow-list of programs a trace may name: the installed program plugins.

A trace says which program it ran by id; replaykit rebuilds it only if an installed package
declares that id. A package declares its programs in the entry-point group
``replaykit.programs``: the entry point's name is the program id, its value the
:class:`ProgramSpec` object (``"my_pkg.programs:SPEC"``). replaykit's own programs are
declared the same way in its ``pyproject.toml``::

    [project.entry-points."replaykit.programs"]
    "thermostat" = "thermostat:SPEC"

Nothing in a trace is imported: an id selects, by exact name, an entry point that an
installed package wrote into its metadata, and only that entry point's module is loaded.
A plugin that fails to load is reported as such, by id and package. In-process code (tests,
notebooks) may also :func:`register` a spec; the ``replay`` command sees only installed
ones. A program kind that runs many programs (an interpreter of source files) registers one
id and tells its programs apart by their config and source digest.
"""

from __future__ import annotations

import hashlib
import importlib.util
import keyword
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import Any

from .errors import ReplayKitError
from .reactor import Reactor

#: The entry-point group through which packages declare programs.
GROUP = "replaykit.programs"


class ProgramError(ReplayKitError):
    """A program spec is malformed, or a program plugin cannot be loaded."""


class UnknownProgram(ProgramError):
    """A trace names a program that no installed package declares."""

    def __init__(self, program: str, allowed: list[str]) -> None:
        self.program = program
        hint = "" if allowed else " (no program plugins are installed: reinstall replaykit)"
        super().__init__(
            f"trace names program {program!r}, which is not an installed program "
            f"(installed: {', '.join(allowed) or 'none'}){hint}"
        )


class PluginError(ProgramError):
    """An installed program plugin failed to load or is not a ProgramSpec."""

    def __init__(self, program: str, where: str, problem: str) -> None:
        self.program = program
        self.where = where
        self.problem = problem
        super().__init__(f"program plugin {program!r} ({where}) {problem}")


@dataclass(frozen=True)
class Built:
    """A program ready to run, with the run options it needs."""

    main: Reactor
    timeout: int | None = None
    keepalive: bool = False


#: ``build(config, backend)``: ``backend`` is the backend of a live run, None in replay.
Builder = Callable[[Mapping[str, Any], Any], Built]


@dataclass(frozen=True)
class ProgramSpec:
    """A program a trace may name: its id, its builder, the modules its source digest covers.

    ``build(config, backend)`` makes the program from a trace's config; ``backend`` is
    whatever the recording passed (``record(..., live=...)``) and None in a replay, which
    answers every external call from the journal. ``modules`` are importable module names
    (a package covers its folder's ``*.py``); their source is digested into every manifest
    so that ``verify`` can say when the program changed since a trace was recorded.
    """

    id: str
    build: Builder
    modules: tuple[str, ...]
    #: Ports whose string values are also written as ``foxglove.Log`` messages.
    log_ports: frozenset[str] = frozenset()
    #: The external call counterfactual edits address by default (e.g. ``llm``).
    primary_call: str = ""
    #: ``with_deadline(config, ns) -> config`` for a what-if or sweep on the deadline.
    with_deadline: Callable[[Mapping[str, Any], int], dict[str, Any]] | None = None
    #: ``fill(config) -> fill(name, request, recorded_duration) -> (reply, duration)``: the
    #: declared model that answers questions a recorded trace cannot.
    fill: (
        Callable[[Mapping[str, Any]], Callable[[str, Any, int | None], tuple[Any, int]]] | None
    ) = None
    #: How that model is named in outputs and manifests.
    fill_name: str = "declared model"
    #: A fresh observer with ``summary() -> dict``: the outcome a what-if compares.
    outcome: Callable[[], Any] | None = None
    #: ``verdict(summary) -> str``: the outcome class a sweep bisects on.
    verdict: Callable[[dict[str, Any]], str] | None = None
    #: The program's own what-if edits, by call name: ``NAME@T=VALUE`` (short for
    #: ``NAME.reply@T``) replaces the reply of the recorded ``NAME`` call at ``T`` with
    #: ``parse(VALUE)``, which also parses a ``NAME.reply@T`` edit's value.
    reply_edits: Mapping[str, Callable[[str], Any]] = field(default_factory=dict, compare=False)
    #: ``latency_model(name)``: a latency profile with ``sample_ns(rng)``, for the what-if
    #: edit ``latency-model=NAME`` (None: the program has no latency profiles).
    latency_model: Callable[[str], Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not _printable_id(self.id):
            raise ProgramError(f"a program id is a non-empty printable string, got {self.id!r}")
        if not callable(self.build):
            raise ProgramError(f"program {self.id}: build must be callable")
        if isinstance(self.modules, str) or not isinstance(self.modules, tuple | list):
            raise ProgramError(
                f"program {self.id}: modules must be a tuple of module names, "
                f"got {self.modules!r} (for one module: ({self.modules!r},))"
            )
        object.__setattr__(self, "modules", tuple(self.modules))
        if not self.modules:
            raise ProgramError(f"program {self.id}: modules must name at least one module")
        for name in self.modules:
            problem = _module_problem(name)
            if problem:
                raise ProgramError(f"program {self.id}: {problem}")

    def attachments(self) -> list[tuple[str, str, bytes]]:
        """Files a trace of this program carries for inspection: (name, media type, bytes)."""
        return []

    def source_digest(self) -> str:
        """SHA-256 over the source files of the program's modules (the ``.py`` files, also
        of a module that runs compiled: a trace's program is the same in either build)."""
        h = hashlib.sha256()
        for name in self.modules:
            try:
                spec = importlib.util.find_spec(name)
            except (ImportError, ValueError) as e:
                raise ProgramError(f"program {self.id}: cannot find module {name}: {e}") from None
            if spec is None or spec.origin is None or not spec.has_location:
                raise ProgramError(
                    f"program {self.id}: module {name} has no source file to digest"
                    + (" (not installed?)" if spec is None else "")
                )
            origin = Path(spec.origin)
            if origin.suffix != ".py":  # a compiled module: its source is the identity
                origin = origin.parent / f"{name.rpartition('.')[2]}.py"
            files = sorted(origin.parent.glob("*.py")) if origin.name == "__init__.py" else [origin]
            for f in files:
                h.update(f.name.encode())
                h.update(f.read_bytes())
        return h.hexdigest()


def _printable_id(program_id: str) -> bool:
    return (
        bool(program_id)
        and program_id == program_id.strip()
        and program_id.isprintable()
        and "=" not in program_id
        and not program_id.startswith("[")
        and len(program_id) <= 200
    )


def _module_problem(name: Any) -> str:
    if not isinstance(name, str) or not name:
        return f"module names are non-empty strings, got {name!r}"
    if name == "__main__" or name.startswith("__main__."):
        return (
            "a program defined in __main__ (a script) cannot be rebuilt from its traces: "
            "define it in an importable module and name that module"
        )
    if not all(p.isidentifier() and not keyword.iskeyword(p) for p in name.split(".")):
        return f"{name!r} is not a module name"
    return ""


_REGISTRY: dict[str, ProgramSpec] = {}
# Entry points of the group, by program id; read once per process (a few ms).
_INSTALLED: dict[str, list[EntryPoint]] | None = None


def register(spec: ProgramSpec) -> ProgramSpec:
    """Allow ``spec`` in this process (tests, notebooks); installed packages use the
    ``replaykit.programs`` entry-point group instead, which the ``replay`` command reads."""
    if not isinstance(spec, ProgramSpec):
        raise ProgramError(f"register takes a ProgramSpec, got {type(spec).__name__}")
    _REGISTRY[spec.id] = spec
    return spec


def _installed() -> dict[str, list[EntryPoint]]:
    global _INSTALLED
    if _INSTALLED is None:
        found: dict[str, list[EntryPoint]] = {}
        for ep in entry_points(group=GROUP):
            same = found.setdefault(ep.name, [])
            # One package seen twice on sys.path (an editable install) declares it once.
            if all(e.value != ep.value for e in same):
                same.append(ep)
        _INSTALLED = found
    return _INSTALLED


def _where(ep: EntryPoint) -> str:
    dist = ep.dist
    package = f"package {dist.name} {dist.version}, " if dist is not None else ""
    return f"{package}entry point {ep.value}"


def _load(program_id: str, eps: list[EntryPoint]) -> ProgramSpec:
    if len(eps) > 1:
        raise PluginError(
            program_id, "; ".join(_where(e) for e in eps), "is declared by more than one package"
        )
    ep = eps[0]
    try:
        spec = ep.load()
    except Exception as e:  # any failure of a plugin's import is the plugin's, named as such
        raise PluginError(
            program_id, _where(ep), f"failed to import: {type(e).__name__}: {e}"
        ) from None
    if not isinstance(spec, ProgramSpec):
        raise PluginError(program_id, _where(ep), f"is a {type(spec).__name__}, not a ProgramSpec")
    if spec.id != program_id:
        raise PluginError(program_id, _where(ep), f"names its program {spec.id!r}")
    _REGISTRY[program_id] = spec
    return spec


#: Ids of programs identified by the digest of a source the user names (an LF file, in
#: ``replaykit.lf``): such a program is allowed only in a process that was given its file.
SOURCE_PREFIX = "lf:"
#: Those given in this process: program id -> the file's name.
_SUPPLIED: dict[str, str] = {}


class SourceNotSupplied(ReplayKitError):
    """A trace of a program identified by its source, whose file was not named (or another)."""


def supply(spec: ProgramSpec, source: str) -> ProgramSpec:
    """Register ``spec``, a program whose ``source`` file the user named in this process."""
    _SUPPLIED[spec.id] = source
    return register(spec)


def _source_not_supplied(program_id: str) -> SourceNotSupplied:
    digest = program_id[len(SOURCE_PREFIX) :]
    if not _SUPPLIED:
        return SourceNotSupplied(
            f"the trace ran an LF program (source digest {digest[:16]}...); name its file "
            "with --source FILE.lf"
        )
    given = ", ".join(
        f"{name} has digest {pid[len(SOURCE_PREFIX) :][:16]}..." for pid, name in _SUPPLIED.items()
    )
    return SourceNotSupplied(
        f"the trace ran an LF program with source digest {digest[:16]}..., but {given}: "
        "not the source this trace was recorded from"
    )


def get(program_id: str) -> ProgramSpec:
    """The program ``program_id``: registered in process, else an installed plugin's.

    Raises :class:`UnknownProgram` if no installed package declares it and
    :class:`PluginError` if the plugin that does cannot be loaded.
    """
    spec = _REGISTRY.get(program_id)
    if spec is not None:
        return spec
    eps = _installed().get(program_id)
    if eps is None:
        if program_id.startswith(SOURCE_PREFIX):
            raise _source_not_supplied(program_id)
        raise UnknownProgram(program_id, known())
    return _load(program_id, eps)


def known() -> list[str]:
    """Ids of every program that may be named: installed and registered in process."""
    return sorted(set(_REGISTRY) | set(_installed()))


@dataclass(frozen=True)
class Installed:
    """One program as ``replay programs`` lists it."""

    id: str
    where: str
    modules: tuple[str, ...] = ()
    error: str = ""

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "id": self.id,
            "where": self.where,
            "modules": list(self.modules),
            "ok": not self.error,
            "error": self.error,
        }


def installed() -> list[Installed]:
    """Every program that may be named, each loaded to check that it loads."""
    out = []
    plugins = _installed()
    for program_id in known():
        eps = plugins.get(program_id)
        where = "; ".join(_where(e) for e in eps) if eps else "registered in process"
        try:
            spec = _REGISTRY.get(program_id) or _load(program_id, eps or [])
        except PluginError as e:
            out.append(Installed(program_id, where, error=e.problem))
            continue
        out.append(Installed(program_id, where, spec.modules))
    return out
