"""Assembly: validate a program and derive what the scheduler needs.

Run once, before the first tag. It checks the wiring (connections between the right levels
of the hierarchy, effects a reaction may legally have, exactly one initial mode, no
zero-delay cycles, no attribute hiding the reactor API) and raises a
:class:`ValidationError` naming the culprit. It then resolves zero-delay connections into
per-port fan-out lists and physical connections into links, and orders the reactions.

The order is reactor-c's: among the reactions ready at a tag, the one with the earliest
*inferred deadline* runs first, then the lower *level*. A reaction's level is the longest
chain of upstream dependencies (port dependencies and declaration order within a reactor);
its inferred deadline is the smallest deadline of itself and of everything downstream of it
(LF's ``assignInferredDeadlines``), capped as ``lf_combine_deadline_and_level`` caps it, so
precedence always holds. What ties on both runs in the order the program declares things:
reactors in instantiation order (depth first), a reactor's reactions in declaration order.
Names never decide anything: renaming a reactor cannot change what a program does.

A port may be fed by several connections, or by connections and reactions, when each sits
in its own mode of one reactor (LF's mutually exclusive feeders). As lfc does, assembly turns
each such connection into a forwarding reaction in its mode, so only the active mode's
connection carries values.
"""

from __future__ import annotations

import itertools
from collections import defaultdict
from dataclasses import dataclass, field
from operator import attrgetter
from types import MethodType
from typing import TYPE_CHECKING, Any

from ..errors import CycleError, ValidationError
from .action import Action
from .connection import Connection, PhysicalLink
from .mode import Mode
from .port import Input, Output, Port
from .reaction import Reaction
from .reactor import Reactor, check_names, checked_classes
from .reads import READ, check_reads
from .tag import FOREVER
from .timer import Timer
from .trigger import Reset, Shutdown, Startup, Trigger

#: reactor-c keeps a deadline in the top 48 bits of a reaction's index
#: (``lf_combine_deadline_and_level``): longer deadlines all rank as this one.
DEADLINE_CAP = (2**64 - 1) >> 16

if TYPE_CHECKING:
    from .scheduler import Environment


@dataclass
class Assembly:
    """What assembly derived from a program."""

    reactors: list[Reactor] = field(default_factory=list)
    reactions: list[Reaction] = field(default_factory=list)
    triggers: list[Trigger] = field(default_factory=list)
    timers: list[Timer] = field(default_factory=list)
    startups: list[Startup] = field(default_factory=list)
    shutdowns: list[Shutdown] = field(default_factory=list)
    ports: list[Port] = field(default_factory=list)
    #: Whether any connection is delayed (if not, a tag's clean-up need not look for one).
    delayed: bool = False
    #: Whether any reaction has a deadline (if not, none needs inferring).
    deadlines: bool = False


def assemble(main: Reactor, env: Environment) -> Assembly:
    """Validate ``main`` and everything under it; bind it to ``env``."""
    if main.parent is not None:
        raise ValidationError(f"{main.fqn} is not a top-level reactor")
    if main._env is not None:
        raise ValidationError(f"{main.fqn} is already assembled into an environment")
    asm = Assembly()
    _collect(main, asm)
    _resolve_connections(asm)
    _check_reactions(asm)
    _order(asm)
    for r in asm.reactors:
        r._env = env
    for t in asm.triggers:
        t._env = env
    return asm


def _collect(reactor: Reactor, asm: Assembly) -> None:
    parent = reactor._parent
    chain = parent._mode_chain if parent is not None else ()
    if reactor._enclosing_mode is not None:
        chain = (*chain, reactor._enclosing_mode)
    reactor._mode_chain = chain
    if type(reactor) not in checked_classes:
        check_names(reactor)
    if reactor._modes:
        _forward_exclusive_feeders(reactor)
    asm.reactors.append(reactor)
    # The built-in triggers a run cannot do without (see Reactor._builtin): mode entries
    # fire those of reactors with or in modes, and the top level's startup makes the start tag.
    # Through _builtin rather than the properties, which a subclass may have shadowed.
    if reactor._modes or chain:
        if reactor._startup is None:
            reactor._builtin(Startup)
        if reactor._shutdown is None:
            reactor._builtin(Shutdown)
        if reactor._reset is None:
            reactor._builtin(Reset)
    elif parent is None and reactor._startup is None:
        reactor._builtin(Startup)
    if reactor._modes:
        initial = [m for m in reactor._modes if m.initial]
        if len(initial) != 1:
            names = ", ".join(m.name for m in initial) or "none"
            raise ValidationError(
                f"modal reactor {reactor.fqn} needs exactly one initial mode (has: {names})"
            )
        reactor._current_mode = initial[0]
        if chain:
            chain[-1]._children.append(reactor)
    for mode in reactor._modes:
        mode._active = mode.initial
        mode._entered = mode.initial
    for owner, name, value in reactor._reset_states:
        target = owner or (chain[-1] if chain else None)
        if target is not None:
            target._states.append((reactor, name, value))
    for t in reactor._triggers:
        t._modes = (*chain, t._mode) if t._mode is not None else chain
        asm.triggers.append(t)
        innermost = t._modes[-1] if t._modes else None
        if isinstance(t, Port):  # the most common element, so tested first
            asm.ports.append(t)
        elif isinstance(t, Timer):
            asm.timers.append(t)
            if innermost is not None:
                innermost._timers.append(t)
        elif isinstance(t, Startup):
            asm.startups.append(t)
            if innermost is not None:
                innermost._startups.append(t)
        elif isinstance(t, Reset):
            if innermost is not None:
                innermost._resets.append(t)
        elif isinstance(t, Shutdown):
            asm.shutdowns.append(t)
    for reaction in reactor._reactions:
        m = reaction._mode
        reaction._modes = (*chain, m) if m is not None else chain
        asm.reactions.append(reaction)
        if reaction.deadline is not None:
            asm.deadlines = True
    for child in reactor._children:
        _collect(child, asm)


def _resolve_connections(asm: Assembly) -> None:
    """Check every connection's ends and compute zero-delay fan-out per port."""
    # Zero-delay successors only: delayed connections go to the source's _delayed instead.
    succ: dict[Port, list[Port]] = {}
    for reactor in asm.reactors:
        for c in reactor._connections:
            src, dst = c.source, c.destination
            ok_src = (isinstance(src, Input) and src.container is reactor) or (
                isinstance(src, Output) and src.container._parent is reactor
            )
            ok_dst = (isinstance(dst, Output) and dst.container is reactor) or (
                isinstance(dst, Input) and dst.container._parent is reactor
            )
            if not ok_src:
                raise ValidationError(
                    f"connection in {reactor.fqn}: source {src.fqn} must be an input of "
                    f"{reactor.fqn} or an output of one of its children"
                )
            if not ok_dst:
                raise ValidationError(
                    f"connection in {reactor.fqn}: destination {dst.fqn} must be an output "
                    f"of {reactor.fqn} or an input of one of its children"
                )
            if c.physical:
                src._physical = [*src._physical, PhysicalLink(dst, c.delay or 0)]
                asm.delayed = True
            elif c.delay is None:
                succ.setdefault(src, []).append(dst)
            else:
                src._delayed.append((c.delay, dst))
                asm.delayed = True
    # A port without zero-delay successors keeps the empty fan-out it was made with. The
    # walk's order is the order in which a write marks ports present (see Port.set), and so
    # the order in which their delayed connections are scheduled: keep it as it is.
    for port, first in succ.items():
        seen: list[Port] = []
        stack = list(first)
        while stack:
            p = stack.pop()
            if p in seen or p is port:
                continue
            seen.append(p)
            stack.extend(succ.get(p, ()))
        port._fanout = seen
        port._fan1 = seen[0] if len(seen) == 1 else None


def _check_reactions(asm: Assembly) -> None:
    """Each reaction may only touch what LF lets it touch; a written port has one writer."""
    writers: dict[Port, Reaction] = {}
    for reaction in asm.reactions:
        owner = reaction.reactor
        for t in reaction.triggers:
            if not _readable(owner, t, trigger=True):
                raise ValidationError(f"reaction {reaction.fqn} cannot be triggered by {_name(t)}")
            t._reactions.append(reaction)
        for s in reaction.sources:
            if not _readable(owner, s, trigger=False):
                raise ValidationError(f"reaction {reaction.fqn} cannot read {_name(s)}")
        for e in reaction.effects:
            if isinstance(e, Port):
                legal = (isinstance(e, Output) and e.container is owner) or (
                    isinstance(e, Input) and e.container._parent is owner
                )
                if not legal:
                    raise ValidationError(
                        f"reaction {reaction.fqn} cannot write {e.fqn}: an effect must be an "
                        f"output of {owner.fqn} or an input of one of its children"
                    )
                if e._feeders:
                    raise ValidationError(
                        f"port {e.fqn} is written by {reaction.fqn} and also fed by "
                        f"{e._feeders[0].source.fqn}"
                    )
                other = writers.get(e)
                if other is not None and other.reactor is not owner:
                    raise ValidationError(
                        f"port {e.fqn} is written by two reactors: {other.fqn} and {reaction.fqn}"
                    )
                writers[e] = reaction
            elif isinstance(e, Action):
                if e.container is not owner:
                    raise ValidationError(
                        f"reaction {reaction.fqn} cannot schedule {e.fqn} of another reactor"
                    )
            elif isinstance(e, Mode):
                if e.reactor is not owner:
                    raise ValidationError(
                        f"reaction {reaction.fqn} cannot switch to {e.fqn} of another reactor"
                    )
            else:
                raise ValidationError(f"reaction {reaction.fqn}: {e!r} is not a valid effect")
        if reaction.handler is not None and not callable(reaction.handler):
            raise ValidationError(f"reaction {reaction.fqn}: deadline handler is not callable")
        body = reaction.body
        # check_reads' first step, inlined: most bodies are methods already read.
        if (
            type(body) is not MethodType
            or reaction.handler is not None
            or (body.__func__, type(body.__self__)) not in READ
        ):
            check_reads(reaction)


def _readable(owner: Reactor, t: object, trigger: bool) -> bool:
    if isinstance(t, Input):
        return t.container is owner
    if isinstance(t, Output):
        return t.container._parent is owner
    if isinstance(t, Trigger):
        return t.container is owner
    return False


def _name(t: object) -> str:
    return t.fqn if isinstance(t, Trigger) else repr(t)


def _readers(asm: Assembly) -> dict[Port, list[Reaction]]:
    readers: dict[Port, list[Reaction]] = {}
    for reaction in asm.reactions:
        for t in (*reaction.triggers, *reaction.sources):
            if isinstance(t, Port):
                readers.setdefault(t, []).append(reaction)
    return readers


def _edges(
    asm: Assembly, readers: dict[Port, list[Reaction]], labelled: bool
) -> dict[Reaction, dict[Reaction, list[str]]]:
    """Edges between reactions: same-reactor order and port dependencies.

    ``labelled``: each edge keeps the ports that carry the dependency, which only a cycle
    error shows, so a program that has none is assembled without building them.
    """
    edges: dict[Reaction, dict[Reaction, list[str]]] = {r: {} for r in asm.reactions}
    unlabelled: list[str] = []
    for reactor in asm.reactors:
        rs = reactor._reactions
        for a, b in itertools.pairwise(rs):
            edges[a].setdefault(b, [])
    for reaction in asm.reactions:
        out = edges[reaction]
        for e in reaction.effects:
            if not isinstance(e, Port):
                continue
            for q in (e, *e._fanout) if e._fanout else (e,):
                for r2 in readers.get(q, ()):
                    if r2.reactor is reaction.reactor and _exclusive(reaction, r2):
                        continue
                    if r2 is not reaction:
                        if labelled:
                            out.setdefault(r2, [e.fqn] if q is e else [e.fqn, q.fqn])
                        elif r2 not in out:
                            out[r2] = unlabelled
                    elif q is not e:
                        raise CycleError([reaction.fqn, e.fqn, q.fqn, reaction.fqn])
    return edges


def _order(asm: Assembly) -> None:
    """Levels, inferred deadlines, cycle detection, global execution order, wake lists."""
    readers = _readers(asm)
    edges = _edges(asm, readers, labelled=False)
    indeg = dict.fromkeys(asm.reactions, 0)
    for outs in edges.values():
        for b in outs:
            indeg[b] += 1
    ready = [r for r in asm.reactions if indeg[r] == 0]
    topo: list[Reaction] = []
    while ready:
        r = ready.pop()
        topo.append(r)
        level = r.level + 1
        for b in edges[r]:
            if b.level < level:
                b.level = level
            indeg[b] -= 1
            if indeg[b] == 0:
                ready.append(b)
    if len(topo) != len(asm.reactions):
        labelled = _edges(asm, readers, labelled=True)
        raise CycleError(_find_cycle(labelled, {r for r, d in indeg.items() if d > 0}))
    # Downstream first, so that every successor's inferred deadline is final when read.
    # Without deadlines every reaction keeps FOREVER, its value since it was made, and the
    # order is that of the levels alone. The sort is stable and asm.reactions is in
    # declaration order (reactors depth first, each one's reactions by position), so what
    # ties runs in declaration order.
    if asm.deadlines:
        for r in reversed(topo):
            d = r.deadline if r.deadline is not None else FOREVER
            for b in edges[r]:
                if b.inferred_deadline < d:
                    d = b.inferred_deadline
            r.inferred_deadline = d
        ordered = sorted(
            asm.reactions, key=lambda r: (min(r.inferred_deadline, DEADLINE_CAP), r.level)
        )
    else:
        ordered = sorted(asm.reactions, key=_by_level)
    for i, r in enumerate(ordered):
        r._index = i
    asm.reactions = ordered
    for t in asm.triggers:
        # What a trigger wakes: its own readers, and for a port those of its fan-out.
        wake = t._reactions
        if isinstance(t, Port) and t._fanout:
            wake = [*wake, *(r for q in t._fanout for r in q._reactions)]
        if not wake:
            continue  # wakes nothing: keeps the empty list it was made with
        if len(wake) == 1:
            only = wake[0]
            t._downstream = [only]
            t._wake1 = only if not only._modes else None
        else:
            t._downstream = sorted(set(wake), key=_by_index)
            if len(t._downstream) == 1 and not t._downstream[0]._modes:
                t._wake1 = t._downstream[0]


_by_index = attrgetter("_index")
_by_level = attrgetter("level")


def _forward_exclusive_feeders(reactor: Reactor) -> None:
    """LF's treatment of feeders in mutually exclusive modes (``transformConflictingConnections
    InModalReactors``): a connection that shares its destination with another feeder, where
    no feeder is outside the modes and each mode has one feeder or only reactions, becomes a
    reaction in its mode that forwards what is present. One reaction per ``connect`` call."""
    connections: dict[Port, list[Connection]] = {}
    for c in reactor._connections:
        connections.setdefault(c.destination, []).append(c)
    writers: dict[Port, list[Reaction]] = {}
    for r in reactor._reactions:
        for e in r.effects:
            if isinstance(e, Port):
                writers.setdefault(e, []).append(r)
    forwarded: list[Connection] = []
    for port, feeders in connections.items():
        modes: dict[Mode | None, list[Any]] = {}
        for c in feeders:
            modes.setdefault(c.mode, []).append(c)
        for r in writers.get(port, ()):
            modes.setdefault(r._mode, []).append(r)
        if sum(len(w) for w in modes.values()) < 2 or None in modes:
            continue  # one feeder, or one outside the modes: validation decides
        if all(len(w) == 1 or all(isinstance(x, Reaction) for x in w) for w in modes.values()):
            forwarded.extend(feeders)
    if not forwarded:
        return
    statements: dict[int, list[Connection]] = {}
    for c in forwarded:
        if c.delay is not None or c.physical:
            raise ValidationError(
                f"{c!r} shares its destination with a feeder in another mode: only a "
                f"connection without delay can (as in LF)"
            )
        statements.setdefault(c.statement, []).append(c)
        c.destination._feeders = [f for f in c.destination._feeders if f is not c]
    reactor._connections = [c for c in reactor._connections if c not in forwarded]
    for statement, group in statements.items():
        pairs = [(c.source, c.destination) for c in group]
        reactor._declaring_mode = group[0].mode
        try:
            reactor.reaction(
                _forwarder(pairs),
                triggers=list(dict.fromkeys(s for s, _ in pairs)),
                effects=list(dict.fromkeys(d for _, d in pairs)),
                name=f"connection_{statement}",
            )
        finally:
            reactor._declaring_mode = None


def _forwarder(pairs: list[tuple[Port, Port]]) -> Any:
    def forward() -> None:
        for source, destination in pairs:
            if source.is_present:
                destination.set(source.value)

    return forward


def _exclusive(a: Reaction, b: Reaction) -> bool:
    """Reactions in two different modes of one reactor never run at the same tag.

    So, as in LF, a port dependency between them is no ordering edge: modes break cycles.
    """
    return (
        a.reactor is b.reactor
        and a._mode is not None
        and b._mode is not None
        and a._mode is not b._mode
    )


def _find_cycle(edges: dict[Reaction, dict[Reaction, list[str]]], left: set[Reaction]) -> list[str]:
    """Render one cycle among the reactions Kahn's algorithm could not order.

    Every reaction left over has a predecessor that is also left over, so walking
    predecessors must revisit one: that loop, reversed, is a cycle.
    """
    preds: dict[Reaction, list[Reaction]] = defaultdict(list)
    for a, outs in edges.items():
        if a in left:
            for b in outs:
                if b in left:
                    preds[b].append(a)
    node = min(left, key=lambda r: r.fqn)
    walk: list[Reaction] = []
    seen: dict[Reaction, int] = {}
    while node not in seen:
        seen[node] = len(walk)
        walk.append(node)
        node = min(preds[node], key=lambda r: r.fqn)
    cycle = list(reversed(walk[seen[node] :]))
    cycle.append(cycle[0])
    names: list[str] = []
    for a, b in itertools.pairwise(cycle):
        names.append(a.fqn)
        names.extend(edges[a][b])
    names.append(cycle[-1].fqn)
    return names
