"""Compiling an LF program's Python: one module, one class per reactor, as ``lfc`` writes.

``lfc`` generates a module with the fixed imports of the Python target, the file-level
preambles of every file that contributes a reactor, and a class ``_<Reactor>`` per reactor
class (reactor preambles in the class body, methods, ``reaction_function_<i>`` and
``deadline_function_<i>``). This module builds the same thing directly as Python ASTs, each
code block parsed on its own and moved to its line in the ``.lf`` file, so tracebacks and
errors point at the program's own lines. ``extends`` becomes Python inheritance (reactor
preambles and methods are inherited as LF inherits them).

A reaction function takes ``self`` and one argument per name among its triggers, sources
and effects (timers and ``startup``/``shutdown``/``reset`` excepted), as LF passes them.
``exit(n)`` inside it ends the run with status ``n`` (:class:`~replaykit.reactor.ProgramExit`).
"""

from __future__ import annotations

import ast
import copy
import sys
import types
from dataclasses import dataclass, field
from typing import Any

from ..journal.boundary import JournalDivergence
from ..journal.guard import DeterminismLeak
from ..reactor import ProgramExit
from . import runtime
from .errors import LFError, LFReactionError, source_location
from .interpose import program_builtins
from .model import Code, MethodDecl, ReactionDecl, ReactorDecl, Span, Transition, VarRef
from .program import Program
from .runtime import Context, PollingError

#: The prefix of the ``sys.modules`` names under which programs' modules are registered
#: (so that the determinism guard finds their globals).
MODULE_PREFIX = "replaykit.lf.programs."


@dataclass
class Members:
    """What a reactor class declares, its superclasses' members included (by name)."""

    ports: dict[str, Any] = field(default_factory=dict)
    timers: dict[str, Any] = field(default_factory=dict)
    actions: dict[str, Any] = field(default_factory=dict)
    children: dict[str, Any] = field(default_factory=dict)
    modes: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, chain: list[ReactorDecl]) -> Members:
        m = cls()
        for d in chain:
            for p in d.ports:
                m.ports.setdefault(p.name, p)
            for t in d.timers:
                m.timers.setdefault(t.name, t)
            for a in d.actions:
                m.actions.setdefault(a.name, a)
            for i in d.instantiations:
                m.children.setdefault(i.name, i)
            for mode in d.modes:
                m.modes.setdefault(mode.name, mode)
        return m


def reaction_parameters(reaction: ReactionDecl, members: Members) -> list[str]:
    """The argument names of a reaction function, in LF's order (triggers, sources, effects)."""
    names: list[str] = []

    def add(name: str) -> None:
        if name not in names:
            names.append(name)

    for t in reaction.triggers:
        if t.ref is not None:
            _ref_parameter(t.ref, members, add, trigger=True)
    for s in reaction.sources:
        _ref_parameter(s, members, add, trigger=False)
    for e in reaction.effects:
        if isinstance(e, Transition):
            if e.mode not in members.modes:
                raise LFError(e.span, f"unknown mode '{e.mode}'")
            add(e.mode)
        else:
            _ref_parameter(e, members, add, trigger=False, effect=True)
    return names


def _ref_parameter(
    ref: VarRef, members: Members, add: Any, trigger: bool, effect: bool = False
) -> None:
    if ref.container is not None:
        if ref.container not in members.children:
            raise LFError(ref.span, f"unknown reactor instance '{ref.container}'")
        # Both forms the Python target offers: ``c.out`` and ``c_out``.
        add(ref.container)
        add(f"{ref.container}_{ref.name}")
        return
    name = ref.name
    if name in members.timers:
        if not trigger:
            raise LFError(ref.span, f"timer '{name}' can only be a trigger")
        return
    if name in members.ports or name in members.actions:
        add(name)
        return
    if effect and name in members.modes:
        add(name)
        return
    raise LFError(ref.span, f"'{name}' is not a port, timer, action or mode of this reactor")


@dataclass
class Compiled:
    """A program's module, with the generated class of every reactor class it uses."""

    module: types.ModuleType
    classes: dict[int, type]
    #: Per reactor class (by ``id``): its reactions' (function name, handler name, params).
    reactions: dict[int, list[tuple[str, str | None, list[str]]]]

    @property
    def namespace(self) -> dict[str, Any]:
        return self.module.__dict__


def _exit(error: SystemExit, ctx: Context) -> ProgramExit:
    """``exit(n)``/``sys.exit(n)`` in a body: the status the run ends with."""
    code = error.code
    if code is None:
        return ProgramExit(0)
    if isinstance(code, int) and not isinstance(code, bool):
        return ProgramExit(code)
    if not ctx.quiet:
        print(code, file=sys.stderr)
    return ProgramExit(1)


#: What a body raises that is not the program's own failure: the journal's divergences,
#: the determinism guard's leaks, the busy-wait detector, and a failure already located.
KEEP: tuple[type[BaseException], ...] = (
    JournalDivergence,
    DeterminismLeak,
    PollingError,
    LFReactionError,
)


def _fail(error: BaseException, ctx: Context, files: set[str]) -> LFReactionError:
    """A body's exception as the program's failure, at its line in the ``.lf`` file."""
    env = ctx.env
    reaction = env.current_reaction if env is not None else None
    where = source_location(error, files) or ctx.main_file
    tag = str(env.tag) if env is not None else "(before start)"
    return LFReactionError(where, reaction.fqn if reaction else "<none>", tag, error)


def module_name(program: Program) -> str:
    """The ``sys.modules`` name of the program's module (what the guard rebinds)."""
    return MODULE_PREFIX + _identifier(program.name) + "_" + program.digest[:12]


def make_module(program: Program, ctx: Context) -> types.ModuleType:
    """The program's module with the Python target's fixed names (before any preamble)."""
    name = module_name(program)
    module = types.ModuleType(name, f"LF program {program.name} ({program.path})")
    builtins_ = program_builtins(ctx)
    proxy = builtins_["_lf_proxy"]
    lf = runtime.LFModule(ctx)
    ctx.module = lf
    ns = module.__dict__
    ns.update(
        {
            "__builtins__": builtins_,
            "__file__": program.path,
            "os": proxy("os"),
            "sys": proxy("sys"),
            "copy": copy,
            "lf": lf,
            "Tag": runtime.Tag,
            "request_stop": lf.request_stop,
            "start": lf.start,
            "get_fed_maxwait": lf.get_fed_maxwait,
            "set_fed_maxwait": lf.set_fed_maxwait,
            "action_capsule_t": object,
            "port_capsule": object,
            "BILLION": runtime.BILLION,
            "FOREVER": runtime.FOREVER,
            "NEVER": runtime.NEVER,
            "instant_t": int,
            "interval_t": int,
            "NSEC": runtime.NSEC,
            "USEC": runtime.USEC,
            "MSEC": runtime.MSEC,
            "SEC": runtime.SEC,
            "MINUTE": runtime.MINUTE,
            "HOUR": runtime.HOUR,
            "DAY": runtime.DAY,
            "WEEK": runtime.WEEK,
            "Make": runtime.Make,
            "ReactorBase": runtime.ReactorBase,
            "_lf_exit": lambda e: _exit(e, ctx),
            "_lf_keep": KEEP,
            "_lf_fail": lambda e: _fail(e, ctx, set(program.models)),
        }
    )
    sys.modules[name] = module
    return module


@dataclass
class _ClassPlan:
    decl: ReactorDecl
    name: str
    code: types.CodeType
    bases: list[int]
    infos: list[tuple[str, str | None, list[str]]]


@dataclass
class Plan:
    """A program's compiled code, made once per loaded program and run for every build."""

    preambles: list[tuple[str, types.CodeType, Span]]
    classes: list[_ClassPlan]


_PLANS: dict[int, tuple[Program, Plan]] = {}


def plan(program: Program, classes: list[ReactorDecl]) -> Plan:
    """Compile ``program``'s preambles and reactor classes (cached per program)."""
    cached = _PLANS.get(id(program))
    if cached is not None and cached[0] is program:
        return cached[1]
    seen_files: list[str] = []
    for decl in classes:
        if decl.file not in seen_files:
            seen_files.append(decl.file)
    if program.path not in seen_files:
        seen_files.append(program.path)
    preambles = []
    for file in seen_files:
        for pre in program.models[file].preambles:
            module = ast.Module(body=parse_code(pre.code, file), type_ignores=[])
            preambles.append((file, compile(module, file, "exec"), pre.code.span))
    out: list[_ClassPlan] = []
    names: set[str] = set()
    for decl in classes:
        chain = program.linearize(decl)
        bases = [id(program.resolve(decl.file, s, decl.span)) for s in decl.extends]
        cls_name = "_" + decl.name
        while cls_name in names:
            cls_name += "_"
        names.add(cls_name)
        code, infos = _class_code(decl, cls_name, len(bases), Members.of(chain))
        out.append(_ClassPlan(decl, cls_name, code, bases, infos))
    result = Plan(preambles, out)
    _PLANS[id(program)] = (program, result)
    return result


def compile_program(program: Program, classes: list[ReactorDecl], ctx: Context) -> Compiled:
    """Run the preambles and define a class per reactor class in ``classes``.

    ``classes`` lists the reactor classes the program instantiates, in the order ``lfc``
    emits them (each after its superclasses); their files' preambles run first, in the
    order of the files' first appearance.
    """
    code = plan(program, classes)
    module = make_module(program, ctx)
    ns = module.__dict__
    # lfc copies the `files` beside the generated module, whose folder is on sys.path.
    for folder in program.import_dirs():
        if folder not in sys.path:
            sys.path.insert(0, folder)
    for file, preamble, span in code.preambles:
        _exec(preamble, file, ns, span, "preamble")
    compiled = Compiled(module, {}, {})
    for cp in code.classes:
        bases = [compiled.classes[b] for b in cp.bases] or [runtime.ReactorBase]
        scratch = {f"_lf_base_{j}": b for j, b in enumerate(bases)}
        ns.update(scratch)
        try:
            _exec(cp.code, cp.decl.file, ns, cp.decl.span, f"body of reactor {cp.decl.name}")
        finally:
            for k in scratch:
                ns.pop(k, None)
        generated: type = ns[cp.name]
        for p in cp.decl.parameters:
            if p.name != "bank_index":
                setattr(generated, p.name, property(_param_getter(p.name)))
        compiled.classes[id(cp.decl)] = generated
        compiled.reactions[id(cp.decl)] = cp.infos
    return compiled


def _identifier(name: str) -> str:
    return "".join(c if c.isalnum() or c == "_" else "_" for c in name)


def parse_code(code: Code, file: str) -> list[ast.stmt]:
    """Parse a code block's statements, moved to their lines in ``file``."""
    text, shift = code.text, code.line - 1
    wrapped = text[:1].isspace()
    if wrapped:
        # Still indented after lfc's dedent (a line of a multi-line string sets the margin):
        # lfc indents it all into the function; here it is parsed under an ``if``.
        text, shift = "if 1:\n" + text, shift - 1
    try:
        # Blank lines in front put every node at its line in the file (no AST walk).
        tree = ast.parse("\n" * shift + text, filename=file)
    except SyntaxError as e:
        line = e.lineno or 1
        raise LFError(Span(file, line, e.offset or 1), f"invalid Python: {e.msg}") from None
    if wrapped:
        body: list[ast.stmt] = tree.body[0].body  # type: ignore[attr-defined]
        return body
    return tree.body


def _exec(code: types.CodeType, file: str, ns: dict[str, Any], span: Span, what: str) -> None:
    """Run generated code; what it raises is the program's error, at its line."""
    try:
        exec(code, ns)
    except SystemExit:
        raise LFError(span, f"the {what} called exit() while the program was built") from None
    except Exception as e:
        line = _line_in(e, file)
        where = Span(file, line, 1) if line else span
        detail = str(e).splitlines()[0] if str(e) else ""
        raise LFError(
            where, f"the {what} raised {type(e).__name__}" + (f": {detail}" if detail else "")
        ) from None


def _line_in(error: BaseException, file: str) -> int | None:
    """The innermost line of ``file`` in ``error``'s traceback."""
    line = None
    tb = error.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == file:
            line = tb.tb_lineno
        tb = tb.tb_next
    return line


def _arguments(names: list[str]) -> ast.arguments:
    return ast.arguments(
        posonlyargs=[],
        args=[ast.arg(arg=n) for n in names],
        vararg=None,
        kwonlyargs=[],
        kw_defaults=[],
        kwarg=None,
        defaults=[],
    )


def _function(name: str, params: list[str], body: list[ast.stmt], line: int) -> ast.FunctionDef:
    fn = ast.FunctionDef(
        name=name,
        args=_arguments(params),
        body=body or [ast.Pass()],
        decorator_list=[],
        returns=None,
        type_comment=None,
    )
    return fn


def _catch_exit(body: list[ast.stmt]) -> list[ast.stmt]:
    """The body, with what it raises turned into the run's outcome::

    try: <body>
    except SystemExit as e: raise _lf_exit(e) from None      # exit(n)
    except _lf_keep: raise                                   # the journal's, the guard's
    except Exception as e: raise _lf_fail(e) from None       # the program's failure
    """

    def convert(kind: str, helper: str) -> ast.ExceptHandler:
        return ast.ExceptHandler(
            type=ast.Name(id=kind, ctx=ast.Load()),
            name="_lf_e",
            body=[
                ast.Raise(
                    exc=ast.Call(
                        func=ast.Name(id=helper, ctx=ast.Load()),
                        args=[ast.Name(id="_lf_e", ctx=ast.Load())],
                        keywords=[],
                    ),
                    cause=ast.Constant(value=None),
                )
            ],
        )

    keep = ast.ExceptHandler(
        type=ast.Name(id="_lf_keep", ctx=ast.Load()), name=None, body=[ast.Raise()]
    )
    handlers = [convert("SystemExit", "_lf_exit"), keep, convert("Exception", "_lf_fail")]
    return [ast.Try(body=body or [ast.Pass()], handlers=handlers, orelse=[], finalbody=[])]


def _class_code(
    decl: ReactorDecl, cls_name: str, n_bases: int, members: Members
) -> tuple[types.CodeType, list[tuple[str, str | None, list[str]]]]:
    """The code defining a reactor class, and its reactions' (function, handler, params)."""
    body: list[ast.stmt] = []
    for pre in decl.preambles:
        body.extend(parse_code(pre.code, decl.file))
    for m in decl.methods:
        body.append(_method(m, decl.file))
    infos: list[tuple[str, str | None, list[str]]] = []
    for i, r in enumerate(decl.reactions):
        if r.stp:
            raise LFError(r.span, "STP/STAA and tardy handlers are only for federated programs")
        params = reaction_parameters(r, members)
        fname = f"reaction_function_{i}"
        body.append(
            _function(
                fname, ["self", *params], _catch_exit(parse_code(r.code, decl.file)), r.code.line
            )
        )
        hname = None
        if r.deadline is not None:
            hname = f"deadline_function_{i}"
            code = r.deadline.code
            body.append(
                _function(
                    hname, ["self", *params], _catch_exit(parse_code(code, decl.file)), code.line
                )
            )
        infos.append((fname, hname, params))
    base_names: list[ast.expr] = [
        ast.Name(id=f"_lf_base_{j}", ctx=ast.Load()) for j in range(max(1, n_bases))
    ]
    cls = ast.ClassDef(
        name=cls_name,
        bases=base_names,
        keywords=[],
        body=body or [ast.Pass()],
        decorator_list=[],
    )
    module = ast.Module(body=[cls], type_ignores=[])
    _locate(cls, decl.span.line)
    return compile(module, decl.file, "exec"), infos


def _locate(node: ast.AST, line: int) -> tuple[int, int]:
    """Give the nodes made here (not parsed) lines: those of what they enclose.

    Returns the node's (first, last) line. Parsed code keeps its own positions.
    """
    if getattr(node, "end_lineno", None) is not None:
        return node.lineno, node.end_lineno  # type: ignore[attr-defined]  # parsed code
    first, last = line, line
    children = list(ast.iter_child_nodes(node))
    spans = [_locate(c, getattr(c, "lineno", None) or line) for c in children]
    if spans:
        first = min(s[0] for s in spans)
        last = max(s[1] for s in spans)
    if "lineno" in node._attributes:
        if getattr(node, "lineno", None) is None:
            node.lineno = min(first, line)  # type: ignore[attr-defined]
            node.col_offset = 0  # type: ignore[attr-defined]
        if getattr(node, "end_lineno", None) is None:
            node.end_lineno = max(last, node.lineno)  # type: ignore[attr-defined]
            node.end_col_offset = 0  # type: ignore[attr-defined]
        return node.lineno, node.end_lineno  # type: ignore[attr-defined]
    return first, last


def _param_getter(name: str) -> Any:
    attr = "_" + name

    def get(self: Any) -> Any:
        return getattr(self, attr)

    get.__name__ = name
    return get


def _method(m: MethodDecl, file: str) -> ast.FunctionDef:
    return _function(m.name, ["self", *m.arguments], parse_code(m.code, file), m.code.line)
