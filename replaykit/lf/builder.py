"""Building a loaded LF program onto replaykit's executor.

Each LF reactor instance becomes a :class:`~replaykit.reactor.Reactor` holding its ports,
timers, actions and modes, plus an instance of the class generated for it (the ``self`` of
its bodies, holding parameters and state). What ``lfc`` resolves at compile time is
resolved here, before the run: parameter values, widths, banks (one reactor per member,
named ``b[i]``), multiports (one port per channel, named ``p[i]``), connections at the
channel level in LF's bank-major order (``interleaved(...)`` for channel-major, ``(...)+``
to repeat the left side), and ``reset state`` as the generated ``reaction(reset)`` the
Python target adds. Each reaction's body is its generated function bound to the instance
and its capsules (ports, actions, modes, contained reactors).
"""

from __future__ import annotations

import ast
import functools
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..errors import ReplayKitError, ValidationError
from ..reactor import (
    Input,
    LogicalAction,
    Mode,
    Multiport,
    Output,
    PhysicalAction,
    Port,
    Reactor,
    Timer,
    WidthWarning,
)
from .codegen import Compiled, Members, compile_program
from .errors import LFError
from .model import (
    Code,
    Expr,
    Instantiation,
    ListExpr,
    Literal,
    ParamRef,
    ReactionDecl,
    ReactorDecl,
    Span,
    StateVar,
    Time,
    Transition,
    VarRef,
    Width,
)
from .program import Program
from .runtime import Context, Make, ModeCapsule
from .runtime import Multiport as MultiportCapsule

POLICIES = ("defer", "drop", "replace")


class LFInput(Input):
    """An input port; a reaction of its own reactor may also set it (the Python target's
    capsules allow it: PersistentInputs.lf sets an input it only reads). Such a write
    changes the value and presence seen at this tag and wakes nothing."""

    __slots__ = ()

    def set(self, value: Any) -> None:
        env = self._env
        reaction = env.current_reaction if env is not None else None
        if reaction is not None and reaction.reactor is self.container:
            assert env is not None
            self.value = value
            if not self.is_present:
                self.is_present = True
                env._touched.append(self)
            return
        Input.set(self, value)


class LFReactor(Reactor):
    """An LF reactor instance on the executor (a bank member is named ``b[i]``)."""

    def __init__(self, name: str, parent: Reactor | None) -> None:
        super().__init__(name, parent)
        self.lf: Instance | None = None


def _input(reactor: Reactor, name: str, width: int | None, mutable: bool) -> Any:
    """An input port or multiport; a plain one is an :class:`LFInput`."""
    if mutable:
        return reactor.input(name, width, mutable=True)
    if width is None:
        return LFInput(name, reactor)
    return Multiport(
        name, reactor, [LFInput(f"{name}[{i}]", reactor, claim=False) for i in range(width)]
    )


@dataclass
class Instance:
    """One LF reactor instance while it is being built."""

    decl: ReactorDecl
    chain: list[ReactorDecl]
    reactor: LFReactor
    obj: Any
    ports: dict[str, list[Port]] = field(default_factory=dict)
    #: Ports declared with a width (a multiport), even of width 1.
    multiports: set[str] = field(default_factory=set)
    timers: dict[str, Timer] = field(default_factory=dict)
    actions: dict[str, LogicalAction | PhysicalAction] = field(default_factory=dict)
    modes: dict[str, Mode] = field(default_factory=dict)
    children: dict[str, list[Instance]] = field(default_factory=dict)
    banks: set[str] = field(default_factory=set)


class Builder:
    """Builds one program for one run."""

    def __init__(self, program: Program, ctx: Context, deadline: int | None = None) -> None:
        self.program = program
        self.ctx = ctx
        self.deadline = deadline
        self.compiled: Compiled = compile_program(program, _classes_in_use(program), ctx)
        self.ns = self.compiled.namespace

    def build(self) -> LFReactor:
        """The top-level reactor, named after the main reactor."""
        main = self.program.main
        name = main.name if main.name.isidentifier() else "main"
        inst = self._instance(main, name, None, {})
        self.ctx.main = inst.reactor
        return inst.reactor

    # ----------------------------------------------------------- evaluation

    def evaluate(
        self, expr: Expr, obj: Any, file: str, bank_index: int | None = None, time: bool = False
    ) -> Any:
        """The value of an LF expression; ``obj`` is the ``self`` parameters refer to."""
        if isinstance(expr, Time):
            return expr.ns
        if isinstance(expr, Literal):
            try:
                value = _literal(expr.text)
            except (ValueError, SyntaxError):
                raise LFError(expr.span, f"invalid literal {expr.text}") from None
            if time and isinstance(value, int) and value != 0:
                raise LFError(expr.span, f"missing time unit after {expr.text}")
            return value
        if isinstance(expr, ParamRef):
            if expr.name == "bank_index" and obj is not None:
                return obj.bank_index
            params = {p.name for d in getattr(obj, "_lf_chain", ()) for p in d.parameters}
            if obj is None or expr.name not in params:
                raise LFError(expr.span, f"unknown parameter '{expr.name}'")
            return getattr(obj, "_" + expr.name)
        if isinstance(expr, Code):
            local = {
                "self": obj,
                "bank_index": obj.bank_index if bank_index is None and obj else bank_index,
            }
            try:
                return eval(_expression(expr.text, file), self.ns, local)
            except SyntaxError as e:
                raise LFError(expr.span, f"invalid Python expression: {e.msg}") from None
            except Exception as e:
                raise LFError(expr.span, f"expression raised {type(e).__name__}: {e}") from None
        if isinstance(expr, ListExpr):
            items = [self.evaluate(x, obj, file, bank_index) for x in expr.items]
            if expr.kind == "bracket":
                return items
            if expr.kind == "paren" and len(items) == 1:
                return items[0]
            raise LFError(expr.span, f"a {expr.kind} list is not a Python expression; use [...]")
        raise AssertionError(expr)

    def _time(self, expr: Expr | None, obj: Any, file: str, default: int = 0) -> int:
        if expr is None:
            return default
        value = self.evaluate(expr, obj, file, time=True)
        if isinstance(value, bool) or not isinstance(value, int):
            raise LFError(_span(expr), f"expected a time, got {value!r}")
        return value

    def _width(self, width: Width | None, inst: Instance | None, obj: Any, file: str) -> int | None:
        if width is None:
            return None
        if width.variable:
            raise LFError(width.span, "widths inferred from connections ([]) are not supported")
        total = 0
        for term in width.terms:
            if isinstance(term, int):
                total += term
            elif isinstance(term, str):
                value = self.evaluate(ParamRef(term, width.span), obj, file)
                if not isinstance(value, int):
                    raise LFError(width.span, f"width parameter '{term}' is {value!r}, not an int")
                total += value
            elif isinstance(term, VarRef):
                if inst is None:
                    raise LFError(width.span, "widthof() is not allowed here")
                total += len(self._endpoint(inst, term))
            else:
                value = self.evaluate(term, obj, file)
                if not isinstance(value, int):
                    raise LFError(width.span, f"width is {value!r}, not an int")
                total += value
        return total

    # ------------------------------------------------------------- instances

    def _instance(
        self,
        decl: ReactorDecl,
        name: str,
        parent: Instance | None,
        overrides: dict[str, Any],
    ) -> Instance:
        for span, message in decl.refused:
            raise LFError(span, message)
        chain = self.program.linearize(decl)
        cls = self.compiled.classes[id(decl)]
        reactor = LFReactor(name, parent.reactor if parent else None)
        obj: Any = object.__new__(cls)
        obj._lf_reactor = reactor
        obj._lf_ctx = self.ctx
        obj._lf_chain = chain
        obj._bank_index = reactor.bank_index
        inst = Instance(decl, chain, reactor, obj)
        reactor.lf = inst
        self._parameters(inst, overrides)
        self._states(inst)
        members = Members.of(chain)
        # Modes first, so that what is declared in them can be put in them.
        for d in chain:
            for m in d.modes:
                if m.name not in inst.modes:
                    inst.modes[m.name] = reactor.mode(m.name, initial=m.initial)
        for d in chain:
            for p in d.ports:
                if p.name in inst.ports:
                    continue
                width = self._width(p.width, None, obj, d.file)
                if p.kind == "input":
                    port = _input(reactor, p.name, width, p.mutable)
                else:
                    port = reactor.output(p.name, width)
                if width is None:
                    inst.ports[p.name] = [port]
                else:
                    inst.multiports.add(p.name)
                    inst.ports[p.name] = list(port)
            for t in d.timers:
                with self._mode(inst, t.mode):
                    offset = self._time(t.offset, obj, d.file)
                    period = self._time(t.period, obj, d.file)
                    inst.timers[t.name] = reactor.timer(t.name, offset, period)
            for a in d.actions:
                policy = a.policy or "defer"
                if policy not in POLICIES:
                    raise LFError(a.span, f"action policy '{policy}' is not supported")
                with self._mode(inst, a.mode):
                    delay = self._time(a.min_delay, obj, d.file)
                    spacing = self._time(a.min_spacing, obj, d.file)
                    make_action = (
                        reactor.physical_action
                        if a.origin == "physical"
                        else reactor.logical_action
                    )
                    inst.actions[a.name] = make_action(a.name, delay, spacing, policy)  # type: ignore[arg-type]
        for d in chain:
            for i in d.instantiations:
                self._children(inst, i, d)
        for d in chain:
            for c in d.connections:
                self._connect(inst, c, d)
        self._reactions(inst, members)
        return inst

    def _parameters(self, inst: Instance, overrides: dict[str, Any]) -> None:
        obj = inst.obj
        seen: dict[str, Any] = {}
        for d in inst.chain:
            for p in d.parameters:
                seen[p.name] = (p, d)  # a subclass's default wins
        for pname, (p, d) in seen.items():
            if pname in overrides:
                value = overrides[pname]
            elif pname == "bank_index":
                value = obj._bank_index
            elif p.default is None:
                raise LFError(p.span, f"parameter '{pname}' has no default value")
            else:
                value = self.evaluate(p.default, obj, d.file)
            setattr(obj, "_" + pname, value)
        for name in overrides:
            if name not in seen and name != "bank_index":
                raise LFError(
                    inst.decl.span, f"reactor '{inst.decl.name}' has no parameter '{name}'"
                )
        if "bank_index" in overrides:
            obj._bank_index = overrides["bank_index"]

    def _states(self, inst: Instance) -> None:
        for d in inst.chain:
            for s in d.states:
                setattr(inst.obj, s.name, self._state_value(s, inst.obj, d.file))

    def _state_value(self, s: StateVar, obj: Any, file: str) -> Any:
        return None if s.init is None else self.evaluate(s.init, obj, file)

    def _mode(self, inst: Instance, mode: str | None) -> Any:
        import contextlib

        if mode is None:
            return contextlib.nullcontext()
        return inst.modes[mode]

    def _children(self, inst: Instance, i: Instantiation, d: ReactorDecl) -> None:
        child_decl = self.program.resolve(d.file, i.reactor, i.span)
        width = self._width(i.width, inst, inst.obj, d.file)
        members: list[Instance] = []

        def member(name: str, parent: Reactor, index: int = 0) -> LFReactor:
            # In an assignment, code sees the new member's bank_index; a bare parameter
            # name is the container's parameter.
            overrides = {
                a.name: self.evaluate(a.value, inst.obj, d.file, bank_index=index)
                for a in i.assignments
            }
            child = self._instance(child_decl, name, inst, overrides)
            members.append(child)
            return child.reactor

        with self._mode(inst, i.mode):
            if width is None:
                member(i.name, inst.reactor)
            else:
                inst.reactor.bank(i.name, width, member, each=lambda k: {"index": k})
                inst.banks.add(i.name)
        inst.children[i.name] = members

    # ----------------------------------------------------------- connections

    def _endpoint(self, inst: Instance, ref: VarRef) -> list[Port]:
        """The channels a reference denotes, in LF's order."""
        if ref.container is None:
            ports = inst.ports.get(ref.name)
            if ports is None:
                raise LFError(ref.span, f"'{ref.name}' is not a port of {inst.decl.name}")
            return list(ports)
        members = inst.children.get(ref.container)
        if members is None:
            raise LFError(ref.span, f"unknown reactor instance '{ref.container}'")
        per_member = []
        for m in members:
            ports = m.ports.get(ref.name)
            if ports is None:
                raise LFError(ref.span, f"'{ref.name}' is not a port of {m.decl.name}")
            per_member.append(ports)
        if ref.interleaved:
            width = len(per_member[0]) if per_member else 0
            return [pm[c] for c in range(width) for pm in per_member]
        return [p for pm in per_member for p in pm]

    def _connect(self, inst: Instance, c: Any, d: ReactorDecl) -> None:
        if c.serializer is not None:
            raise LFError(c.span, "serializers are only for federated programs")
        left = [p for ref in c.left for p in self._endpoint(inst, ref)]
        right = [p for ref in c.right for p in self._endpoint(inst, ref)]
        delay = None if c.delay is None else self._time(c.delay, inst.obj, d.file)
        with self._mode(inst, c.mode), warnings.catch_warnings():
            # LF warns about widths that do not match and connects what fits; so does the
            # executor, and the program still runs: the warning is not an error here.
            warnings.simplefilter("ignore", WidthWarning)
            try:
                inst.reactor.connect(
                    left, right, after=delay, physical=c.physical, broadcast=c.iterated
                )
            except ValidationError as e:
                raise LFError(c.span, str(e)) from None

    # -------------------------------------------------------------- reactions

    def _reactions(self, inst: Instance, members: Members) -> None:
        for d in inst.chain:
            infos = self.compiled.reactions[id(d)]
            resets = [s for s in d.states if s.reset and s.mode is None]
            if resets:
                self._reset_reaction(inst, resets, None, d)
            mode_resets = {
                m.name: [s for s in d.states if s.reset and s.mode == m.name] for m in d.modes
            }
            for k, (r, info) in enumerate(zip(d.reactions, infos, strict=True)):
                if r.mode is not None and mode_resets.get(r.mode):
                    self._reset_reaction(inst, mode_resets.pop(r.mode), r.mode, d)
                self._reaction(inst, r, info, k, d)
            for mode, states in mode_resets.items():
                if states:
                    self._reset_reaction(inst, states, mode, d)

    def _reset_reaction(
        self, inst: Instance, states: list[StateVar], mode: str | None, d: ReactorDecl
    ) -> None:
        obj = inst.obj

        def reset() -> None:
            for s in states:
                setattr(obj, s.name, self._state_value(s, obj, d.file))

        with self._mode(inst, mode):
            inst.reactor.reaction(
                reset,
                triggers=[inst.reactor.reset],
                name=f"reset_state_{mode}" if mode else "reset_state",
            )

    def _reaction(
        self,
        inst: Instance,
        r: ReactionDecl,
        info: tuple[str, str | None, list[str]],
        k: int,
        d: ReactorDecl,
    ) -> None:
        reactor, obj = inst.reactor, inst.obj
        fname, hname, params = info
        triggers: list[Any] = []
        sources: list[Any] = []
        effects: list[Any] = []
        capsules: dict[str, Any] = {}
        for t in r.triggers:
            if t.builtin is not None:
                triggers.append(getattr(reactor, t.builtin))
            else:
                assert t.ref is not None
                triggers.extend(self._trigger_objects(inst, t.ref, capsules))
        if not r.triggers:
            for name, ports in inst.ports.items():
                if ports and isinstance(ports[0], Input):
                    triggers.extend(ports)
                    capsules.setdefault(name, self._port_capsule(inst, name))
        for s in r.sources:
            sources.extend(self._trigger_objects(inst, s, capsules))
        for e in r.effects:
            if isinstance(e, Transition):
                mode = inst.modes[e.mode]
                effects.append(mode)
                capsules[e.mode] = ModeCapsule(reactor, mode, e.history)
            elif e.container is None and e.name in inst.modes and e.name not in inst.ports:
                mode = inst.modes[e.name]
                effects.append(mode)
                capsules[e.name] = ModeCapsule(reactor, mode, False)
            else:
                effects.extend(self._trigger_objects(inst, e, capsules))
        # The Python target lets a reaction schedule an action it is triggered by.
        effects.extend(a for a in triggers if isinstance(a, LogicalAction | PhysicalAction))
        args = [capsules[p] for p in params]
        # The declaring class's own functions: a subclass's reaction_function_0 is another.
        cls = self.compiled.classes[id(d)]
        body_fn = cls.__dict__[fname]
        body: Callable[[], Any] = functools.partial(body_fn, obj, *args)
        deadline = None
        handler = None
        if r.deadline is not None and hname is not None:
            deadline = self._time(r.deadline.delay, obj, d.file)
            if self.deadline is not None:
                deadline = self.deadline
            if deadline < 0:
                raise LFError(r.deadline.span, "a deadline must not be negative")
            handler_fn = cls.__dict__[hname]
            handler = functools.partial(handler_fn, obj, *args)
        name = r.name or f"reaction_{k + 1}"
        with self._mode(inst, r.mode):
            try:
                reactor.reaction(
                    body,
                    triggers=_unique(triggers),
                    sources=_unique(sources),
                    effects=_unique(effects),
                    deadline=deadline,
                    handler=handler,
                    name=name,
                )
            except ReplayKitError as e:
                raise LFError(r.span, str(e)) from None

    def _port_capsule(self, inst: Instance, name: str) -> Any:
        ports = inst.ports[name]
        return MultiportCapsule(ports) if name in inst.multiports else ports[0]

    def _trigger_objects(
        self,
        inst: Instance,
        ref: VarRef,
        capsules: dict[str, Any],
    ) -> list[Any]:
        """What a reference among triggers, sources or effects makes the reaction use,
        filling in the capsule the body receives for it."""
        if ref.container is None:
            name = ref.name
            if name in inst.timers:
                return [inst.timers[name]]
            if name in inst.actions:
                capsules[name] = inst.actions[name]
                return [inst.actions[name]]
            if name in inst.ports:
                capsules.setdefault(name, self._port_capsule(inst, name))
                return list(inst.ports[name])
            raise LFError(ref.span, f"'{name}' is not a port, timer or action of {inst.decl.name}")
        members = inst.children.get(ref.container)
        if members is None:
            raise LFError(ref.span, f"unknown reactor instance '{ref.container}'")
        bank = ref.container in inst.banks
        holder: Any = capsules.get(ref.container)
        if holder is None:
            holder = [Make() for _ in members] if bank else Make()
            capsules[ref.container] = holder
        out: list[Any] = []
        flat: list[Any] = []
        for j, m in enumerate(members):
            if ref.name not in m.ports:
                raise LFError(ref.span, f"'{ref.name}' is not a port of {m.decl.name}")
            target = holder[j] if bank else holder
            capsule = self._port_capsule(m, ref.name)
            setattr(target, ref.name, capsule)
            flat.append(capsule)
            out.extend(m.ports[ref.name])
        capsules[f"{ref.container}_{ref.name}"] = flat if bank else flat[0]
        return out


@functools.lru_cache(maxsize=4096)
def _literal(text: str) -> Any:
    """An LF literal's value (a str, int, float or bool: immutable, so shared)."""
    return ast.literal_eval(text)


@functools.lru_cache(maxsize=4096)
def _expression(text: str, file: str) -> Any:
    """A ``{= ... =}`` expression, compiled once."""
    return compile(text, file, "eval")


def _unique(items: list[Any]) -> list[Any]:
    out: list[Any] = []
    seen: set[int] = set()
    for x in items:
        if id(x) not in seen:
            seen.add(id(x))
            out.append(x)
    return out


def _span(expr: Expr) -> Span:
    return expr.span


def _classes_in_use(program: Program) -> list[ReactorDecl]:
    """Reactor classes reachable from main, each after its superclasses and children."""
    order: list[ReactorDecl] = []
    visiting: list[ReactorDecl] = []

    def visit(decl: ReactorDecl) -> None:
        if decl in order:
            return
        if decl in visiting:
            raise LFError(decl.span, f"reactor '{decl.name}' contains itself")
        visiting.append(decl)
        for sup in decl.extends:
            visit(program.resolve(decl.file, sup, decl.span))
        for d in program.linearize(decl):
            for i in d.instantiations:
                visit(program.resolve(d.file, i.reactor, i.span))
        visiting.pop()
        order.append(decl)

    visit(program.main)
    return order


def build(program: Program, ctx: Context, deadline: int | None = None) -> LFReactor:
    """Build ``program`` for one run; ``ctx`` links it to the run's journal.

    ``deadline`` (ns), if given, replaces every reaction's deadline (a what-if's edit).
    """
    return Builder(program, ctx, deadline).build()


__all__ = ["Builder", "Instance", "LFReactor", "Output", "build"]
