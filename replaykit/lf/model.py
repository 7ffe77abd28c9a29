"""The syntax tree of an LF file: what the parser produces and the builder consumes.

Names follow LF's grammar (``LinguaFranca.xtext``): a :class:`Model` has a target, imports,
preambles and reactors; a :class:`ReactorDecl` has parameters, state, ports, timers, actions,
instantiations, connections, reactions, methods and modes. Every node carries its
:class:`Span` so that an error can point at ``file:line:col`` as ``lfc`` does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True, slots=True)
class Span:
    """Where a node starts in its file (1-based line and column)."""

    file: str
    line: int
    column: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


# ------------------------------------------------------------------ expressions


@dataclass(frozen=True, slots=True)
class Literal:
    """A literal as written (Python syntax): ``42``, ``-.5``, ``"text"``, ``True``."""

    text: str
    span: Span


@dataclass(frozen=True, slots=True)
class Time:
    """A time value in nanoseconds (``forever`` and ``never`` included)."""

    ns: int
    span: Span


@dataclass(frozen=True, slots=True)
class ParamRef:
    """A bare identifier: a parameter of the enclosing reactor."""

    name: str
    span: Span


@dataclass(frozen=True, slots=True)
class Code:
    """A ``{= ... =}`` block: verbatim Python, dedented as ``lfc`` does.

    ``line`` is the line in the file of the first line of ``text``, so compiled code keeps
    the file's line numbers.
    """

    text: str
    line: int
    span: Span


@dataclass(frozen=True, slots=True)
class ListExpr:
    """``[a, b]`` (a Python list), or the ``{...}``/``(...)`` forms (``kind`` says which)."""

    kind: str  # "bracket", "braced", "paren"
    items: tuple[Expr, ...]
    span: Span


Expr = Literal | Time | ParamRef | Code | ListExpr


# ------------------------------------------------------------------ references


@dataclass(frozen=True, slots=True)
class VarRef:
    """``name``, ``child.name`` or ``interleaved(child.name)``."""

    container: str | None
    name: str
    span: Span
    interleaved: bool = False

    def __str__(self) -> str:
        return self.name if self.container is None else f"{self.container}.{self.name}"


@dataclass(frozen=True, slots=True)
class Transition:
    """An effect ``reset(M)``, ``history(M)`` or a bare mode ``M`` (a reset)."""

    mode: str
    history: bool
    span: Span


# ------------------------------------------------------------------ members


@dataclass(frozen=True, slots=True)
class Parameter:
    name: str
    default: Expr | None
    span: Span
    typed: bool = False


@dataclass(frozen=True, slots=True)
class StateVar:
    name: str
    init: Expr | None
    reset: bool
    span: Span
    mode: str | None = None
    typed: bool = False


@dataclass(frozen=True, slots=True)
class Width:
    """A width specification: terms summed (ints, parameter names, ``widthof(...)``, code)."""

    terms: tuple[int | str | VarRef | Code, ...]
    span: Span
    variable: bool = False  # ``[]``: inferred from connections


@dataclass(frozen=True, slots=True)
class PortDecl:
    name: str
    kind: str  # "input" or "output"
    width: Width | None
    span: Span
    mutable: bool = False
    typed: bool = False


@dataclass(frozen=True, slots=True)
class TimerDecl:
    name: str
    offset: Expr | None
    period: Expr | None
    span: Span
    mode: str | None = None


@dataclass(frozen=True, slots=True)
class ActionDecl:
    name: str
    origin: str  # "logical" or "physical"
    min_delay: Expr | None
    min_spacing: Expr | None
    policy: str | None
    span: Span
    mode: str | None = None
    typed: bool = False


@dataclass(frozen=True, slots=True)
class Assignment:
    name: str
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Instantiation:
    name: str
    reactor: str
    width: Width | None
    assignments: tuple[Assignment, ...]
    span: Span
    mode: str | None = None


@dataclass(frozen=True, slots=True)
class ConnectionDecl:
    left: tuple[VarRef, ...]
    right: tuple[VarRef, ...]
    physical: bool
    iterated: bool
    delay: Expr | None
    span: Span
    mode: str | None = None
    serializer: str | None = None


@dataclass(frozen=True, slots=True)
class Trigger:
    """A reaction trigger: a builtin (``startup``, ``shutdown``, ``reset``) or a reference."""

    builtin: str | None
    ref: VarRef | None
    span: Span


@dataclass(frozen=True, slots=True)
class DeadlineDecl:
    delay: Expr
    code: Code
    span: Span


@dataclass(frozen=True, slots=True)
class ReactionDecl:
    name: str | None
    triggers: tuple[Trigger, ...]
    sources: tuple[VarRef, ...]
    effects: tuple[VarRef | Transition, ...]
    code: Code
    deadline: DeadlineDecl | None
    span: Span
    mode: str | None = None
    #: ``STP``/``STAA``/``tardy`` handlers: federated only, so refused by the builder.
    stp: bool = False


@dataclass(frozen=True, slots=True)
class MethodDecl:
    name: str
    arguments: tuple[str, ...]
    code: Code
    span: Span


@dataclass(frozen=True, slots=True)
class ModeDecl:
    name: str
    initial: bool
    span: Span


@dataclass(frozen=True, slots=True)
class Preamble:
    code: Code
    span: Span


@dataclass
class ReactorDecl:
    """A reactor class as declared, members in declaration order."""

    name: str
    main: bool
    federated: bool
    parameters: list[Parameter]
    extends: list[str]
    span: Span
    file: str
    preambles: list[Preamble] = field(default_factory=list)
    states: list[StateVar] = field(default_factory=list)
    methods: list[MethodDecl] = field(default_factory=list)
    ports: list[PortDecl] = field(default_factory=list)
    timers: list[TimerDecl] = field(default_factory=list)
    actions: list[ActionDecl] = field(default_factory=list)
    instantiations: list[Instantiation] = field(default_factory=list)
    connections: list[ConnectionDecl] = field(default_factory=list)
    reactions: list[ReactionDecl] = field(default_factory=list)
    modes: list[ModeDecl] = field(default_factory=list)
    #: Anything the Python target refuses (types, watchdogs, ...), reported at build.
    refused: list[tuple[Span, str]] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class Import:
    """``import A [as B], ... from "file.lf"`` or ``from <package>``."""

    names: tuple[tuple[str, str], ...]  # (class name, local name)
    path: str
    package: bool
    span: Span


@dataclass
class Model:
    """One parsed ``.lf`` file."""

    path: str
    target: str | None
    properties: dict[str, Any]
    imports: list[Import]
    preambles: list[Preamble]
    reactors: list[ReactorDecl]
    target_span: Span | None = None
