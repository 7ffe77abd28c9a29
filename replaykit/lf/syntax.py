"""Parsing ``.lf`` files with lark, into the tree of :mod:`replaykit.lf.model`.

The grammar (``lf.lark`` beside this module) follows LF's ``LinguaFranca.xtext``. The LALR
tables are computed once per grammar version and cached by lark in the temp directory, so a
process pays a few milliseconds to load them, not the analysis. Code blocks are dedented as
``lfc`` does (``ToText.caseCode``, ``StringUtil.trimCodeBlock``), keeping the line in the
file where the kept text starts. Every syntax error becomes one :class:`LFError` line,
``file:line:col: error: ...``.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
from importlib import resources
from typing import Any

import lark
from lark import Token, Transformer, v_args

from .errors import LFError
from .model import (
    ActionDecl,
    Assignment,
    Code,
    ConnectionDecl,
    DeadlineDecl,
    Expr,
    Import,
    Instantiation,
    ListExpr,
    Literal,
    MethodDecl,
    ModeDecl,
    Model,
    Parameter,
    ParamRef,
    PortDecl,
    Preamble,
    ReactionDecl,
    ReactorDecl,
    Span,
    StateVar,
    Time,
    TimerDecl,
    Transition,
    Trigger,
    VarRef,
    Width,
)

#: Nanoseconds per LF time unit (``TimeUnit.java``).
UNITS: dict[str, int] = {}
for _names, _ns in (
    (("nsec", "ns", "nsecs"), 1),
    (("usec", "us", "usecs"), 1_000),
    (("msec", "ms", "msecs"), 1_000_000),
    (("sec", "s", "secs", "second", "seconds"), 1_000_000_000),
    (("minute", "min", "mins", "minutes"), 60_000_000_000),
    (("hour", "h", "hours"), 3_600_000_000_000),
    (("day", "d", "days"), 86_400_000_000_000),
    (("week", "wk", "weeks"), 604_800_000_000_000),
):
    for _n in _names:
        UNITS[_n] = _ns

#: ``forever`` and ``never`` as the Python target compiles them (int64 bounds).
FOREVER_NS = 2**63 - 1
NEVER_NS = -(2**63)


@functools.cache
def parser() -> lark.Lark:
    """The LALR parser (built once per process; its tables cached across processes)."""
    grammar = resources.files(__package__).joinpath("lf.lark").read_text()
    return lark.Lark(
        grammar,
        parser="lalr",
        lexer="contextual",
        propagate_positions=True,
        maybe_placeholders=False,
        cache=True,
    )


def parse(text: str, path: str) -> Model:
    """Parse the text of ``path``; raise :class:`LFError` at the first syntax error."""
    try:
        tree = parser().parse(text)
    except lark.exceptions.UnexpectedCharacters as e:
        raise LFError(Span(path, e.line, e.column), _unexpected_char(text, e)) from None
    except lark.exceptions.UnexpectedToken as e:
        raise LFError(Span(path, e.line, e.column), _unexpected_token(text, e)) from None
    except lark.exceptions.UnexpectedEOF:
        lines = text.splitlines() or [""]
        raise LFError(
            Span(path, len(lines), len(lines[-1]) + 1), "unexpected end of file"
        ) from None
    try:
        model: Model = _Build(path).transform(tree)
    except lark.exceptions.VisitError as e:
        if isinstance(e.orig_exc, LFError):
            raise e.orig_exc from None
        if isinstance(e.orig_exc, RecursionError):
            raise LFError(None, "the program nests too deeply", file=path) from None
        raise
    except RecursionError:
        raise LFError(None, "the program nests too deeply", file=path) from None
    return model


def _unexpected_char(text: str, e: lark.exceptions.UnexpectedCharacters) -> str:
    pos = e.pos_in_stream or 0
    ch = text[pos] if 0 <= pos < len(text) else ""
    if text.startswith("{=", pos):
        return "code block '{=' is never closed by '=}'"
    return f"unexpected character {ch!r}"


def _unexpected_token(text: str, e: lark.exceptions.UnexpectedToken) -> str:
    token = e.token
    if token.type == "$END":
        return "unexpected end of file"
    pos = getattr(token, "start_pos", None)
    if pos is not None and text.startswith("{=", pos):
        return "code block '{=' is never closed by '=}'"
    shown = str(token)
    if token.type == "CODE":
        shown = "{= ... =}"
    elif len(shown) > 30:
        shown = shown[:27] + "..."
    expected = sorted(x for x in (e.expected or ()) if not x.startswith("__"))
    hint = ""
    if expected and len(expected) <= 6:
        hint = "; expected " + ", ".join(_PRETTY.get(x, x.lower()) for x in expected)
    return f"unexpected {shown!r}{hint}"


_PRETTY = {
    "LBRACE": "'{'",
    "RBRACE": "'}'",
    "LPAR": "'('",
    "RPAR": "')'",
    "COMMA": "','",
    "COLON": "':'",
    "SEMICOLON": "';'",
    "EQUAL": "'='",
    "DOT": "'.'",
    "ID": "a name",
    "CODE": "a code block {= ... =}",
    "STRING": "a string",
    "INT": "an integer",
    "TIME": "a time",
}


def dedent_code(token: Token) -> tuple[str, int]:
    """The text of a ``{= ... =}`` token as ``lfc`` emits it, and its first line in the file."""
    body = token.value[2:-2]
    line = token.line or 1
    if "\n" not in body:
        return body.strip(), line
    first, rest = body.split("\n", 1)
    stripped = first.strip()
    if not stripped or stripped.startswith(("#", "//")):
        # Blanks and a comment right after '{=' are dropped (ToText.caseCode).
        lines = rest.split("\n")
        line += 1
    else:
        lines = [first, *rest.split("\n")]
    while lines and not lines[0].strip():
        lines.pop(0)
        line += 1
    indents = [len(x) - len(x.lstrip()) for x in lines if x.strip()]
    prefix = min(indents) if indents else 0
    text = "\n".join(x[prefix:] if x.strip() else "" for x in lines)
    return text.rstrip(), line


def _literal_text(token: Token) -> str:
    text = str(token)
    if token.type == "TRUE":
        return "True"
    if token.type == "FALSE":
        return "False"
    if token.type == "FLOAT":
        # Python needs a digit before the point: '-.01e0' -> '-0.01e0'.
        if text.startswith("-."):
            return "-0" + text[1:]
        if text.startswith("."):
            return "0" + text
    return text


def _plain(token: Token) -> Any:
    """A target-property literal as Python data."""
    t = token.type
    text = str(token)
    if t == "STRING":
        return text[3:-3] if text.startswith('"""') else text[1:-1]
    if t == "CHAR_LIT":
        return text[1:-1]
    if t == "TRUE":
        return True
    if t == "FALSE":
        return False
    if t in ("INT", "NEGINT"):
        return int(text)
    if t == "FLOAT":
        return float(_literal_text(token))
    return text


class _Build(Transformer[Token, Any]):
    """Tree to model. Methods are named after the grammar's rules."""

    def __init__(self, path: str) -> None:
        super().__init__()
        self.file = path

    def _span(self, meta: Any) -> Span:
        return Span(self.file, getattr(meta, "line", 1), getattr(meta, "column", 1))

    def _tspan(self, token: Token) -> Span:
        return Span(self.file, token.line or 1, token.column or 1)

    def _code(self, token: Token) -> Code:
        text, line = dedent_code(token)
        return Code(text, line, self._tspan(token))

    # -------------------------------------------------------------- helpers

    def _opt(self, children: list[Any]) -> Any:
        return children[0] if children else None

    opt_name = opt_type_parms = opt_parameters = opt_host = opt_extends = _opt
    opt_type = opt_initializer = opt_state_reset = opt_method_const = _opt
    opt_mutable = opt_width = opt_origin = opt_action_args = opt_sources = _opt
    opt_effects = opt_stp = opt_deadline = opt_type_args = opt_after = opt_serializer = _opt

    def attributes(self, children: list[Any]) -> list[Any]:
        return children

    def reactor_modifiers(self, children: list[str]) -> list[str]:
        return list(children)

    def reactor_modifier(self, children: list[Token]) -> str:
        return str(children[0])

    def attribute(self, children: list[Any]) -> str:
        return str(children[0])

    def attr_parm(self, children: list[Any]) -> None:
        return None

    # ------------------------------------------------------------ top level

    @v_args(meta=True)
    def start(self, meta: Any, children: list[Any]) -> Model:
        target, props, target_span = None, {}, None
        imports: list[Import] = []
        preambles: list[Preamble] = []
        reactors: list[ReactorDecl] = []
        for c in children:
            if isinstance(c, tuple) and c[0] == "target":
                _, target, props, target_span = c
            elif isinstance(c, Import):
                imports.append(c)
            elif isinstance(c, Preamble):
                preambles.append(c)
            elif isinstance(c, ReactorDecl):
                reactors.append(c)
        return Model(self.file, target, props, imports, preambles, reactors, target_span)

    def target_decl(self, children: list[Any]) -> tuple[str, str, dict[str, Any], Span]:
        name = children[0]
        props = children[1] if len(children) > 1 else {}
        return ("target", str(name), props, self._tspan(name))

    def key_value_pairs(self, children: list[Any]) -> dict[str, Any]:
        return dict(children)

    def key_value_pair(self, children: list[Any]) -> tuple[str, Any]:
        key = children[0]
        return (str(_plain(key)), self._element(children[1]))

    def _element(self, value: Any) -> Any:
        if isinstance(value, Token):
            return _plain(value)
        if isinstance(value, Literal):
            try:
                return ast.literal_eval(value.text)
            except (ValueError, SyntaxError):
                return value.text
        return value

    def array(self, children: list[Any]) -> list[Any]:
        return [self._element(c) for c in children]

    def path(self, children: list[Token]) -> str:
        return str(children[0])

    @v_args(meta=True)
    def import_decl(self, meta: Any, children: list[Any]) -> Import:
        *names, where = children
        if isinstance(where, tuple):  # a package path
            return Import(tuple(names), where[1], True, self._span(meta))
        return Import(tuple(names), _plain(where), False, self._span(meta))

    def imported_reactor(self, children: list[Token]) -> tuple[str, str]:
        name = str(children[0])
        return (name, str(children[1]) if len(children) > 1 else name)

    def package_path(self, children: list[Token]) -> tuple[str, str]:
        return ("package", str(children[0]))

    @v_args(meta=True)
    def preamble(self, meta: Any, children: list[Any]) -> Preamble:
        code = children[-1]
        return Preamble(self._code(code), self._span(meta))

    def visibility(self, children: list[Token]) -> str:
        return str(children[0])

    # --------------------------------------------------------------- reactor

    @v_args(meta=True)
    def reactor(self, meta: Any, children: list[Any]) -> ReactorDecl:
        _attrs, mods, name, tparms, params, host, extends, *members = children
        span = self._span(meta)
        main = "main" in mods
        federated = "federated" in mods
        reactor_name = str(name) if name is not None else _default_name(self.file)
        decl = ReactorDecl(
            reactor_name,
            main or federated,
            federated,
            params or [],
            extends or [],
            span,
            self.file,
        )
        if "realtime" in mods:
            decl.refused.append((span, "'realtime' reactors are not supported"))
        if tparms is not None:
            decl.refused.append((span, "type parameters are not allowed in the Python target"))
        if host is not None:
            decl.refused.append((span, "'at' hosts are only for federated programs"))
        for p in decl.parameters:
            if p.typed:
                decl.refused.append((p.span, "types are not allowed in the Python target"))
        for m in members:
            _add_member(decl, m, None)
        return decl

    def type_parms(self, children: list[Any]) -> bool:
        return True

    def type_parm(self, children: list[Any]) -> None:
        return None

    def host(self, children: list[Any]) -> bool:
        return True

    def host_text(self, children: list[Any]) -> None:
        return None

    def parameters(self, children: list[Parameter]) -> list[Parameter]:
        return children

    @v_args(meta=True)
    def parameter(self, meta: Any, children: list[Any]) -> Parameter:
        _attrs, name, typed, init = children
        return Parameter(str(name), init, self._span(meta), typed is not None)

    def extends(self, children: list[Token]) -> list[str]:
        return [str(c) for c in children]

    # ------------------------------------------------------------- members

    @v_args(meta=True)
    def state_var(self, meta: Any, children: list[Any]) -> StateVar:
        _attrs, reset, name, typed, init = children
        return StateVar(
            str(name), init, reset is not None, self._span(meta), None, typed is not None
        )

    def state_reset(self, children: list[Any]) -> bool:
        return True

    def assign_init(self, children: list[Any]) -> Expr:
        return children[0]

    def braced_init(self, children: list[Any]) -> Expr:
        return children[0]

    def paren_init(self, children: list[Any]) -> Expr:
        return children[0]

    @v_args(meta=True)
    def method(self, meta: Any, children: list[Any]) -> MethodDecl | tuple[str, Span, str]:
        const, name, args, typed, code = children
        span = self._span(meta)
        if const is not None:
            return ("refused", span, "'const' methods are not supported in the Python target")
        if typed is not None or any(a[1] for a in args):
            return ("refused", span, "types are not allowed in the Python target")
        return MethodDecl(str(name), tuple(a[0] for a in args), self._code(code), span)

    def method_const(self, children: list[Any]) -> bool:
        return True

    def method_arguments(self, children: list[Any]) -> list[tuple[str, bool]]:
        return children

    def method_argument(self, children: list[Any]) -> tuple[str, bool]:
        return (str(children[0]), children[1] is not None)

    @v_args(meta=True)
    def input(self, meta: Any, children: list[Any]) -> PortDecl:
        _attrs, mutable, width, name, typed = children
        return PortDecl(
            str(name), "input", width, self._span(meta), mutable is not None, typed is not None
        )

    def input_mutable(self, children: list[Any]) -> bool:
        return True

    @v_args(meta=True)
    def output(self, meta: Any, children: list[Any]) -> PortDecl:
        _attrs, width, name, typed = children
        return PortDecl(str(name), "output", width, self._span(meta), False, typed is not None)

    @v_args(meta=True)
    def timer(self, meta: Any, children: list[Any]) -> TimerDecl:
        _attrs, name, args = children
        args = args or []
        offset = args[0] if args else None
        period = args[1] if len(args) > 1 else None
        return TimerDecl(str(name), offset, period, self._span(meta))

    def opt_timer_args(self, children: list[Any]) -> list[Any]:
        return children

    @v_args(meta=True)
    def action(self, meta: Any, children: list[Any]) -> ActionDecl:
        _attrs, origin, name, args, typed = children
        args = args or []
        min_delay = args[0] if args else None
        min_spacing = args[1] if len(args) > 1 else None
        policy = _plain(args[2]) if len(args) > 2 else None
        return ActionDecl(
            str(name),
            origin or "logical",
            min_delay,
            min_spacing,
            policy,
            self._span(meta),
            None,
            typed is not None,
        )

    def origin(self, children: list[Token]) -> str:
        return str(children[0])

    def action_args(self, children: list[Any]) -> list[Any]:
        return children

    @v_args(meta=True)
    def mode(self, meta: Any, children: list[Any]) -> tuple[str, ModeDecl, list[Any]]:
        initial = bool(children) and children[0] is True
        rest = children[1:] if initial else children
        name = rest[0] if rest and isinstance(rest[0], Token) else None
        members = rest[1:] if name is not None else rest
        span = self._span(meta)
        if name is None:
            raise LFError(span, "a mode needs a name")
        return ("mode", ModeDecl(str(name), initial, span), members)

    def mode_initial(self, children: list[Any]) -> bool:
        return True

    @v_args(meta=True)
    def reaction(self, meta: Any, children: list[Any]) -> ReactionDecl:
        _attrs, name, triggers, sources, effects, code, stp, deadline = children
        return ReactionDecl(
            str(name) if name is not None else None,
            tuple(triggers),
            tuple(sources or ()),
            tuple(effects or ()),
            self._code(code),
            deadline,
            self._span(meta),
            None,
            stp is not None,
        )

    def triggers(self, children: list[Any]) -> list[Trigger]:
        out = []
        for c in children:
            if isinstance(c, Trigger):
                out.append(c)
            else:
                out.append(Trigger(None, c, c.span))
        return out

    def startup_trigger(self, children: list[Any]) -> Trigger:
        return self._builtin("startup")

    def shutdown_trigger(self, children: list[Any]) -> Trigger:
        return self._builtin("shutdown")

    def reset_trigger(self, children: list[Any]) -> Trigger:
        return self._builtin("reset")

    def _builtin(self, name: str) -> Trigger:
        # lark drops the anonymous keyword token, so its position is unknown here: the
        # reaction's span locates any error about it.
        return Trigger(name, None, Span(self.file, 0, 0))

    def sources(self, children: list[VarRef]) -> list[VarRef]:
        return children

    def effects(self, children: list[Any]) -> list[Any]:
        return children

    def reset_transition(self, children: list[Token]) -> Transition:
        return Transition(str(children[0]), False, self._tspan(children[0]))

    def history_transition(self, children: list[Token]) -> Transition:
        return Transition(str(children[0]), True, self._tspan(children[0]))

    @v_args(meta=True)
    def deadline(self, meta: Any, children: list[Any]) -> DeadlineDecl:
        return DeadlineDecl(children[0], self._code(children[1]), self._span(meta))

    def stp(self, children: list[Any]) -> bool:
        return True

    def tardy(self, children: list[Any]) -> bool:
        return True

    @v_args(meta=True)
    def watchdog(self, meta: Any, children: list[Any]) -> tuple[str, Span, str]:
        return ("refused", self._span(meta), "watchdogs are not supported in the Python target")

    @v_args(meta=True)
    def instantiation(self, meta: Any, children: list[Any]) -> Instantiation:
        _attrs, name, width, cls, targs, assigns, end = children
        span = self._span(meta)
        if targs is not None:
            raise LFError(span, "type arguments are not allowed in the Python target")
        if end is True:
            raise LFError(span, "'at' hosts are only for federated programs")
        return Instantiation(str(name), str(cls), width, tuple(assigns), span)

    def type_args(self, children: list[Any]) -> bool:
        return True

    def assignments(self, children: list[Assignment]) -> list[Assignment]:
        return children

    def instantiation_end(self, children: list[Any]) -> bool:
        return bool(children) and children[0] is True

    @v_args(meta=True)
    def assignment(self, meta: Any, children: list[Any]) -> Assignment:
        return Assignment(str(children[0]), children[1], self._span(meta))

    @v_args(meta=True)
    def connection(self, meta: Any, children: list[Any]) -> ConnectionDecl:
        _attrs, (left, iterated), arrow, *rest = children
        delay = rest[-2]
        serializer = rest[-1]
        right = rest[:-2]
        return ConnectionDecl(
            tuple(left),
            tuple(right),
            arrow == "~>",
            iterated,
            delay,
            self._span(meta),
            None,
            serializer,
        )

    def left_ports(self, children: list[VarRef]) -> tuple[list[VarRef], bool]:
        return (children, False)

    def left_ports_grouped(self, children: list[Any]) -> tuple[list[VarRef], bool]:
        iterated = bool(children) and children[-1] is True
        refs = [c for c in children if isinstance(c, VarRef)]
        return (refs, iterated)

    def iterated(self, children: list[Any]) -> bool:
        return True

    def arrow(self, children: list[Token]) -> str:
        return str(children[0])

    def serializer(self, children: list[Token]) -> str:
        return str(_plain(children[0]))

    def port_ref(self, children: list[Any]) -> VarRef:
        return VarRef(None, str(children[0]), self._tspan(children[0]))

    def child_ref(self, children: list[Any]) -> VarRef:
        return VarRef(str(children[0]), str(children[1]), self._tspan(children[0]))

    def interleaved_port(self, children: list[Any]) -> VarRef:
        return VarRef(None, str(children[0]), self._tspan(children[0]), True)

    def interleaved_child(self, children: list[Any]) -> VarRef:
        return VarRef(str(children[0]), str(children[1]), self._tspan(children[0]), True)

    def alias(self, children: list[Any]) -> None:
        return None

    # ---------------------------------------------------------- expressions

    def literal(self, children: list[Token]) -> Literal:
        token = children[0]
        return Literal(_literal_text(token), self._tspan(token))

    def interval(self, children: list[Token]) -> Time:
        token = children[0]
        text = str(token)
        i = 0
        while i < len(text) and text[i].isdigit():
            i += 1
        return Time(int(text[:i]) * UNITS[text[i:].strip()], self._tspan(token))

    @v_args(meta=True)
    def forever(self, meta: Any, children: list[Any]) -> Time:
        return Time(FOREVER_NS, self._span(meta))

    @v_args(meta=True)
    def never(self, meta: Any, children: list[Any]) -> Time:
        return Time(NEVER_NS, self._span(meta))

    def parameter_reference(self, children: list[Token]) -> ParamRef:
        return ParamRef(str(children[0]), self._tspan(children[0]))

    def code_expr(self, children: list[Token]) -> Code:
        return self._code(children[0])

    @v_args(meta=True)
    def bracket_list(self, meta: Any, children: list[Any]) -> ListExpr:
        return ListExpr("bracket", tuple(children), self._span(meta))

    @v_args(meta=True)
    def braced_list(self, meta: Any, children: list[Any]) -> ListExpr:
        return ListExpr("braced", tuple(children), self._span(meta))

    @v_args(meta=True)
    def paren_list(self, meta: Any, children: list[Any]) -> ListExpr:
        return ListExpr("paren", tuple(children), self._span(meta))

    @v_args(meta=True)
    def variable_width(self, meta: Any, children: list[Any]) -> Width:
        return Width((), self._span(meta), True)

    @v_args(meta=True)
    def width(self, meta: Any, children: list[Any]) -> Width:
        return Width(tuple(children), self._span(meta))

    def width_int(self, children: list[Token]) -> int:
        return int(children[0])

    def width_parameter(self, children: list[Token]) -> str:
        return str(children[0])

    def width_of(self, children: list[VarRef]) -> VarRef:
        return children[0]

    def width_code(self, children: list[Token]) -> Code:
        return self._code(children[0])

    def type_annotation(self, children: list[Any]) -> bool:
        return True

    def type(self, children: list[Any]) -> bool:
        return True

    def star(self, children: list[Any]) -> None:
        return None

    def c_array(self, children: list[Any]) -> None:
        return None


def _default_name(path: str) -> str:
    """An unnamed main reactor is named after its file, as ``lfc`` does."""
    import os

    return os.path.splitext(os.path.basename(path))[0]


def _add_member(decl: ReactorDecl, m: Any, mode: str | None) -> None:
    """File a member under its kind, tagged with the mode it is declared in."""
    if isinstance(m, tuple) and m and m[0] == "mode":
        _, mdecl, members = m
        if mode is not None:
            raise LFError(mdecl.span, "modes do not nest inside one reactor")
        decl.modes.append(mdecl)
        for inner in members:
            _add_member(decl, inner, mdecl.name)
        return
    if isinstance(m, tuple) and m and m[0] == "refused":
        decl.refused.append((m[1], m[2]))
        return
    if mode is not None and hasattr(m, "mode"):
        m = dataclasses.replace(m, mode=mode)
    if isinstance(m, Preamble):
        decl.preambles.append(m)
    elif isinstance(m, StateVar):
        if m.typed:
            decl.refused.append((m.span, "types are not allowed in the Python target"))
        decl.states.append(m)
    elif isinstance(m, MethodDecl):
        decl.methods.append(m)
    elif isinstance(m, PortDecl):
        if m.typed:
            decl.refused.append((m.span, "types are not allowed in the Python target"))
        decl.ports.append(m)
    elif isinstance(m, TimerDecl):
        decl.timers.append(m)
    elif isinstance(m, ActionDecl):
        if m.typed:
            decl.refused.append((m.span, "types are not allowed in the Python target"))
        decl.actions.append(m)
    elif isinstance(m, Instantiation):
        decl.instantiations.append(m)
    elif isinstance(m, ConnectionDecl):
        decl.connections.append(m)
    elif isinstance(m, ReactionDecl):
        decl.reactions.append(m)
