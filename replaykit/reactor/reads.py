"""What a reaction body reads: LF's compile-time rule that a reaction sees only the ports it
declares, checked at assembly.

In LF a reaction's ports are its parameters, so reading one it did not declare is a compile
error. Here a body reaches ports through its reactor (``self.inp.value``), so assembly reads
the body's bytecode instead: every chain of attribute loads that starts at ``self`` (of a
bound method) or at a closure variable (of a lambda or nested function) and reaches, through
child reactors, a port followed by ``.value`` or ``.is_present``, or a multiport used in any
way but ``.width``, is a read. A read of a port that is none of the reaction's triggers,
sources or effects is a :class:`ValidationError` naming reaction and port.

What this does not see: ports reached through containers, locals, default arguments or
helper methods the body calls. Those reads are not refused; they are still not declared.
"""

from __future__ import annotations

import dis
from types import CodeType, FunctionType, MethodType
from typing import TYPE_CHECKING, Any

from ..errors import ValidationError
from .multiport import Multiport
from .port import Port
from .reactor import Reactor

if TYPE_CHECKING:
    from .reaction import Reaction

#: Attribute chains per code object: (root variable, attribute names...).
_CHAINS: dict[CodeType, tuple[tuple[str, ...], ...]] = {}
_ROOTS = frozenset({"LOAD_FAST", "LOAD_DEREF", "LOAD_CLOSURE"})
_ATTRS = frozenset({"LOAD_ATTR", "LOAD_METHOD"})
_READS = frozenset({"value", "is_present"})


def check_reads(reaction: Reaction) -> None:
    """Refuse a body or deadline handler that reads a port its reaction does not declare."""
    for body in (reaction.body, reaction.handler):
        if body is None:
            continue
        port = _undeclared(reaction, body)
        if port is not None:
            raise ValidationError(
                f"reaction {reaction.fqn} reads {port.fqn}, which it does not declare: "
                f"add it to the reaction's triggers or sources"
            )


def _undeclared(reaction: Reaction, body: Any) -> Port | Multiport[Any] | None:
    roots: dict[str, Any] = {}
    func = body
    if isinstance(body, MethodType):
        func = body.__func__
        code = getattr(func, "__code__", None)
        if code is None or code.co_argcount < 1:
            return None
        roots[code.co_varnames[0]] = body.__self__
    if not isinstance(func, FunctionType):
        return None  # a partial, a callable object: nothing to read
    code = func.__code__
    if func.__closure__:
        for name, cell in zip(code.co_freevars, func.__closure__, strict=False):
            try:
                roots.setdefault(name, cell.cell_contents)
            except ValueError:  # an empty cell
                continue
    chains = _CHAINS.get(code)
    if chains is None:
        chains = _CHAINS[code] = _chains(code)
    declared: set[Any] | None = None
    for chain in chains:
        obj = roots.get(chain[0])
        if obj is None:
            continue
        for i in range(1, len(chain)):
            d = getattr(obj, "__dict__", None)
            if d is None:
                break
            obj = d.get(chain[i])
            if isinstance(obj, Port):
                if i + 1 >= len(chain) or chain[i + 1] not in _READS:
                    break
                if declared is None:
                    declared = _declared(reaction)
                if obj not in declared:
                    return obj
                break
            if isinstance(obj, Multiport):
                if i + 1 < len(chain) and chain[i + 1] not in _READS:
                    break  # .width, .fqn, ...: no channel read
                if declared is None:
                    declared = _declared(reaction)
                if not any(p in declared for p in obj):
                    return obj
                break
            if not isinstance(obj, Reactor):
                break  # only child reactors lead on to ports
    return None


def _declared(reaction: Reaction) -> set[Any]:
    return {*reaction.triggers, *reaction.sources, *reaction.effects}


def _chains(code: CodeType) -> tuple[tuple[str, ...], ...]:
    """Every ``root.a.b...`` chain of attribute loads in ``code`` and in the code nested in
    it (comprehensions, inner lambdas), whose free variables are the outer ones."""
    out: list[tuple[str, ...]] = []
    chain: list[str] = []
    for ins in dis.get_instructions(code):
        if chain and ins.opname in _ATTRS:
            chain.append(ins.argval)
            continue
        if len(chain) > 1:
            out.append(tuple(chain))
        chain = [ins.argval] if ins.opname in _ROOTS else []
    if len(chain) > 1:
        out.append(tuple(chain))
    for const in code.co_consts:
        if isinstance(const, CodeType):
            out.extend(_chains(const))
    return tuple(dict.fromkeys(out))
