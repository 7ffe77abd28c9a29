"""What a reaction body reads: LF's compile-time rule that a reaction sees only the ports it
declares, checked at assembly.

In LF a reaction's ports are its parameters, so reading one it did not declare is a compile
error. Here a body reaches ports through its reactor (``self.inp.value``), so assembly reads
the body's bytecode instead: every chain of attribute loads that starts at ``self`` (of a
bound method) or at a closure variable (of a lambda or nested function) and reaches, through
child reactors, a port followed by ``.value`` or ``.is_present``, or a multiport used in any
way but ``.width``, is a read. A read of a port that is none of the reaction's triggers,
sources or effects is a :class:`ValidationError` naming reaction and port.

A body is read once per kind of reactor (see ``READ``), as LF checks a reactor class once.
What this does not see: ports reached through containers, locals, default arguments or
helper methods the body calls, and a later reaction with an already read body that declares
less than the first did. Those reads are not refused; they are still not declared.
"""

from __future__ import annotations

from types import CodeType, FunctionType, MethodType
from typing import TYPE_CHECKING, Any

from ..errors import ValidationError
from .multiport import Multiport
from .port import Port
from .reactor import API, Reactor

if TYPE_CHECKING:
    from .reaction import Reaction

#: Per code object, the reads it may make: (root variable, attribute path, whether a port
#: there is read; a multiport there always is).
Candidate = tuple[str, tuple[str, ...], bool]
_CANDIDATES: dict[CodeType, tuple[Candidate, ...]] = {}
#: The bodies already read: a function, or a method with the class of its reactor, each
#: with the classes of its closure's contents. As in LF, where declarations belong to a
#: reactor class, a body is read for the first reaction that has it; later reactions with
#: the same body in the same kind of reactor are assumed to declare alike, so that a
#: program built a thousand times is read once.
READ: set[tuple[Any, ...]] = set()
_ROOTS = frozenset({"LOAD_FAST", "LOAD_DEREF", "LOAD_CLOSURE"})
_ATTRS = frozenset({"LOAD_ATTR", "LOAD_METHOD"})
_READS = frozenset({"value", "is_present"})


def check_reads(reaction: Reaction) -> None:
    """Refuse a body or deadline handler that reads a port its reaction does not declare."""
    _check(reaction, reaction.body)
    if reaction.handler is not None:
        _check(reaction, reaction.handler)


def _check(reaction: Reaction, body: Any) -> None:
    if type(body) is MethodType:
        this: Any = body.__self__
        key: tuple[Any, ...] = (body.__func__, type(this))
        cells: Any = ()
    elif type(body) is FunctionType:
        this, cells = None, body.__closure__ or ()
        key = (body.__code__, *[type(_contents(c)) for c in cells])
    else:
        return  # a partial, a callable object: nothing to read
    if key in READ:
        return
    for root, path, port_read in _learn(body, this, cells):
        obj = _resolve(this if root is None else _contents(cells[root]), path)
        if port_read and isinstance(obj, Port):
            if not _declares(reaction, obj):
                _refuse(reaction, obj)
        elif isinstance(obj, Multiport) and not any(_declares(reaction, p) for p in obj):
            _refuse(reaction, obj)
    READ.add(key)


def _refuse(reaction: Reaction, port: Port | Multiport[Any]) -> None:
    raise ValidationError(
        f"reaction {reaction.fqn} reads {port.fqn}, which it does not declare: "
        f"add it to the reaction's triggers or sources"
    )


def _learn(
    body: Any, this: Any, cells: Any
) -> tuple[tuple[int | None, tuple[str, ...], bool], ...]:
    """The candidates of ``body`` that reach a port or a multiport from these roots, as
    (root: None for a method's ``self``, else a closure cell's index; path; port read)."""
    func = body.__func__ if this is not None else body
    code = getattr(func, "__code__", None)
    if code is None:
        return ()
    roots: dict[str, tuple[int | None, Any]] = {}
    if this is not None and code.co_argcount:
        roots[code.co_varnames[0]] = (None, this)
    for i, (name, cell) in enumerate(zip(code.co_freevars, cells, strict=False)):
        roots.setdefault(name, (i, _contents(cell)))
    candidates = _CANDIDATES.get(code)
    if candidates is None:
        candidates = _CANDIDATES[code] = _candidates(code)
    out = []
    for root, path, port_read in candidates:
        if root in roots:
            index, obj = roots[root]
            if isinstance(_resolve(obj, path), Port | Multiport):
                out.append((index, path, port_read))
    return tuple(out)


def _contents(cell: Any) -> Any:
    try:
        return cell.cell_contents
    except ValueError:  # an empty cell
        return None


def _resolve(obj: Any, path: tuple[str, ...]) -> Any:
    """Follow ``path`` from ``obj`` through reactors' own attributes (None if it leaves)."""
    for name in path:
        if not isinstance(obj, Reactor) or name in API or name[0] == "_":
            return None  # the reactor API (tag, startup...) leads to no port
        # getattr, not __dict__: reading an instance's __dict__ makes CPython build it,
        # which slows every later attribute access on that reactor.
        obj = getattr(obj, name, None)
    return obj


def _declares(reaction: Reaction, port: Port) -> bool:
    return port in reaction.triggers or port in reaction.sources or port in reaction._effect_set


def _candidates(code: CodeType) -> tuple[Candidate, ...]:
    """The paths in ``code`` (and the code nested in it) that read a port if they reach one:
    ``root.a.b`` followed by ``.value`` or ``.is_present``, and (a multiport) ``root.a.b``
    ending a chain of attribute loads."""
    out: list[Candidate] = []
    for chain in _chains(code):
        root, names = chain[0], chain[1:]
        for i in range(len(names)):
            follows = names[i + 1] if i + 1 < len(names) else None
            if follows is None or follows in _READS:
                out.append((root, names[: i + 1], follows is not None))
    return tuple(dict.fromkeys(out))


def _chains(code: CodeType) -> list[tuple[str, ...]]:
    """Every ``root.a.b...`` chain of attribute loads in ``code`` and in the code nested in
    it (comprehensions, inner lambdas), whose free variables are the outer ones."""
    import dis  # here, not at the top: only a body not read before needs it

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
    return out
