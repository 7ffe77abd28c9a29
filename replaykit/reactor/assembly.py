"""Assembly: validate a program and derive what the scheduler needs.

Run once, before the first tag. It checks the wiring (connections between the right levels
of the hierarchy, effects a reaction may legally have, exactly one initial mode, no
zero-delay cycles) and raises a :class:`ValidationError` naming the culprit. It then resolves
zero-delay connections into per-port fan-out lists, computes each reaction's level (longest
chain of upstream dependencies, counting declaration order within a reactor) and gives every
reaction a global index ordered by (level, reactor name, position), so the execution order
never depends on the order in which siblings were instantiated or connected.
"""

from __future__ import annotations

import itertools
from collections import defaultdict
from dataclasses import dataclass, field
from operator import attrgetter
from typing import TYPE_CHECKING

from ..errors import CycleError, ValidationError
from .action import Action
from .mode import Mode
from .port import Input, Output, Port
from .reaction import Reaction
from .reactor import Reactor
from .timer import Timer
from .trigger import Reset, Shutdown, Startup, Trigger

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
    parent = reactor.parent
    chain = parent._mode_chain if parent is not None else ()
    if reactor._enclosing_mode is not None:
        chain = (*chain, reactor._enclosing_mode)
    reactor._mode_chain = chain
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
                isinstance(src, Output) and src.container.parent is reactor
            )
            ok_dst = (isinstance(dst, Output) and dst.container is reactor) or (
                isinstance(dst, Input) and dst.container.parent is reactor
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
            if c.delay is None:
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
                    isinstance(e, Input) and e.container.parent is owner
                )
                if not legal:
                    raise ValidationError(
                        f"reaction {reaction.fqn} cannot write {e.fqn}: an effect must be an "
                        f"output of {owner.fqn} or an input of one of its children"
                    )
                if e._fed_by is not None:
                    raise ValidationError(
                        f"port {e.fqn} is written by {reaction.fqn} and also fed by "
                        f"{e._fed_by[0].fqn}"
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


def _readable(owner: Reactor, t: object, trigger: bool) -> bool:
    if isinstance(t, Input):
        return t.container is owner
    if isinstance(t, Output):
        return t.container.parent is owner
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
    """Levels, cycle detection, global execution order, and per-trigger wake lists."""
    readers = _readers(asm)
    edges = _edges(asm, readers, labelled=False)
    indeg = dict.fromkeys(asm.reactions, 0)
    for outs in edges.values():
        for b in outs:
            indeg[b] += 1
    ready = [r for r in asm.reactions if indeg[r] == 0]
    done = 0
    while ready:
        r = ready.pop()
        done += 1
        level = r.level + 1
        for b in edges[r]:
            if b.level < level:
                b.level = level
            indeg[b] -= 1
            if indeg[b] == 0:
                ready.append(b)
    if done != len(asm.reactions):
        labelled = _edges(asm, readers, labelled=True)
        raise CycleError(_find_cycle(labelled, {r for r, d in indeg.items() if d > 0}))
    ordered = sorted(asm.reactions, key=lambda r: (r.level, r.reactor.fqn, r.position))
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
