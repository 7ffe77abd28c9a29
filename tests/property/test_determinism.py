"""Determinism of the executor on randomly generated reactor programs.

Hypothesis generates a program as plain data (:class:`ReactorSpec` trees); :func:`build`
instantiates it, optionally with every reactor's children created and its connections
declared in a permuted order. Three properties follow from LF semantics:

(a) one program run twice produces the same sequence of port writes;
(b) the order in which siblings are instantiated and connections declared does not change
    which values are written at which tag (LF leaves reactions in one level unordered, so
    records are compared per tag, as sorted lists), when reactions take no time: with costs,
    which of two tied reactions runs first (declaration order) decides which one is late;
(c) on a :class:`SimulatedClock`, reactions that model their duration with ``elapse`` get the
    same deadline decisions run after run. (Which of two tied reactions is charged time first
    follows the declaration order, so a permuted build may decide differently; names never
    decide: see test_renaming.)

Generated wiring is acyclic by construction: every port and every reaction gets a distinct
rank, a reaction reads only ports ranked below it and writes only ports ranked above it, the
reactions of one reactor are ranked in declaration order, and a zero-delay connection goes
from a lower to a higher rank. Every zero-delay dependency then climbs in rank, so none can
close a loop; delayed connections (including ``after 0``) may go anywhere. Reaction bodies
stop writing, scheduling and switching modes past microstep ``MAX_MICROSTEP``, so loops
through delays and actions die out at each time, and a timeout bounds logical time.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replaykit.reactor import (
    MSEC,
    Environment,
    LogicalAction,
    Mode,
    Observer,
    Port,
    Reaction,
    Reactor,
    SimulatedClock,
    Tag,
    Trigger,
)

MAX_DEPTH = 3
MAX_MICROSTEP = 3
TIMEOUT = 600 * MSEC
MASK = 0xFFFF_FFFF

# --------------------------------------------------------------------------- the data


#: An element seen from a reactor: ``("", name)`` is its own, ``(child, name)`` a child's port.
Ref = tuple[str, str]


@dataclass(frozen=True)
class TimerSpec:
    name: str
    offset: int
    period: int
    mode: int | None


@dataclass(frozen=True)
class ActionSpec:
    name: str
    min_delay: int
    min_spacing: int
    policy: str
    mode: int | None


@dataclass(frozen=True)
class ConnectionSpec:
    source: Ref
    destination: Ref
    after: int | None


@dataclass(frozen=True)
class ReactionSpec:
    name: str
    mode: int | None
    triggers: tuple[Ref, ...]
    sources: tuple[Ref, ...]
    writes: tuple[Ref, ...]
    #: (action name, extra delay).
    schedules: tuple[tuple[str, int], ...]
    #: (target mode index, history).
    transition: tuple[int, bool] | None
    elapse: int
    deadline: int | None
    check_deadline: bool


@dataclass(frozen=True)
class ReactorSpec:
    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    timers: tuple[TimerSpec, ...]
    actions: tuple[ActionSpec, ...]
    modes: tuple[str, ...]
    children: tuple[ReactorSpec, ...]
    #: The mode of this reactor each child lives in (None: outside modes).
    child_modes: tuple[int | None, ...]
    connections: tuple[ConnectionSpec, ...]
    reactions: tuple[ReactionSpec, ...]


#: Per reactor path: (order of children, order of connections) to instantiate them in.
Orders = dict[tuple[str, ...], tuple[tuple[int, ...], tuple[int, ...]]]

# --------------------------------------------------------------------- the strategy

DELAYS = st.sampled_from([0, 10 * MSEC, 25 * MSEC])
AFTERS = st.sampled_from([None, None, None, 0, 10 * MSEC, 40 * MSEC])
ELAPSE = st.sampled_from([0, 0, 1 * MSEC, 4 * MSEC, 15 * MSEC, 60 * MSEC])
DEADLINES = st.sampled_from([None, None, 0, 2 * MSEC, 10 * MSEC, 50 * MSEC])


@dataclass
class _Node:
    """A reactor while it is being generated."""

    path: tuple[str, ...]
    inputs: list[str]
    outputs: list[str]
    timers: list[TimerSpec]
    actions: list[ActionSpec]
    modes: list[str]
    children: list[_Node]
    child_modes: list[int | None]
    reaction_modes: list[int | None]


def _skeleton(draw: st.DrawFn, path: tuple[str, ...], depth: int) -> _Node:
    top = depth == 1
    n_modes = draw(st.sampled_from([0, 0, 0, 2, 3]))
    mode_choice = st.sampled_from([None, *range(n_modes)]) if n_modes else st.just(None)
    timers = [
        TimerSpec(
            f"t{i}",
            draw(st.sampled_from([0, 0, 10 * MSEC, 50 * MSEC])),
            draw(st.sampled_from([0, 50 * MSEC, 100 * MSEC, 150 * MSEC])),
            draw(mode_choice),
        )
        for i in range(draw(st.integers(1 if top else 0, 2)))
    ]
    actions = [
        ActionSpec(
            f"a{i}",
            draw(st.sampled_from([0, 0, 10 * MSEC, 20 * MSEC])),
            draw(st.sampled_from([0, 0, 20 * MSEC, 50 * MSEC])),
            draw(st.sampled_from(["defer", "drop", "replace"])),
            draw(mode_choice),
        )
        for i in range(draw(st.integers(0, 2)))
    ]
    n_children = draw(st.integers(1 if top else 0, 3 if top else 2)) if depth < MAX_DEPTH else 0
    children = [_skeleton(draw, (*path, f"c{i}"), depth + 1) for i in range(n_children)]
    return _Node(
        path=path,
        inputs=[] if top else [f"i{i}" for i in range(draw(st.integers(0, 2)))],
        outputs=[] if top else [f"o{i}" for i in range(draw(st.integers(0, 2)))],
        timers=timers,
        actions=actions,
        modes=[f"m{i}" for i in range(n_modes)],
        children=children,
        child_modes=[draw(mode_choice) for _ in children],
        reaction_modes=[draw(mode_choice) for _ in range(draw(st.integers(1, 3)))],
    )


def _walk(node: _Node) -> list[_Node]:
    out = [node]
    for c in node.children:
        out.extend(_walk(c))
    return out


@st.composite
def programs(draw: st.DrawFn) -> ReactorSpec:
    """A random, well-formed, acyclic, terminating program, as plain data."""
    root = _skeleton(draw, ("main",), 1)
    nodes = _walk(root)
    # One rank per port and per reaction (see the module docstring).
    keys: list[tuple[str, ...]] = []
    for n in nodes:
        keys += [(*n.path, p) for p in (*n.inputs, *n.outputs)]
        keys += [(*n.path, f"#r{k}") for k in range(len(n.reaction_modes))]
    order = draw(st.permutations(keys))
    rank = {k: i for i, k in enumerate(order)}
    for n in nodes:
        reaction_keys = [(*n.path, f"#r{k}") for k in range(len(n.reaction_modes))]
        for key, r in zip(reaction_keys, sorted(rank[k] for k in reaction_keys), strict=True):
            rank[key] = r
    return _finish(draw, root, rank)


def _finish(draw: st.DrawFn, node: _Node, rank: dict[tuple[str, ...], int]) -> ReactorSpec:
    def key(ref: Ref) -> tuple[str, ...]:
        return (*node.path, ref[1]) if ref[0] == "" else (*node.path, ref[0], ref[1])

    # Connections: each destination is fed at most once.
    sources: list[Ref] = [("", p) for p in node.inputs]
    destinations: list[Ref] = [("", p) for p in node.outputs]
    for c in node.children:
        name = c.path[-1]
        sources += [(name, p) for p in c.outputs]
        destinations += [(name, p) for p in c.inputs]
    connections: list[ConnectionSpec] = []
    fed: set[Ref] = set()
    for dst in destinations:
        if not sources or not draw(st.booleans()):
            continue
        after = draw(AFTERS)
        candidates = sources
        if after is None:
            candidates = [s for s in sources if rank[key(s)] < rank[key(dst)]]
            if not candidates:
                after = draw(st.sampled_from([0, 10 * MSEC]))
                candidates = sources
        connections.append(ConnectionSpec(draw(st.sampled_from(candidates)), dst, after))
        fed.add(dst)
    # Reactions.
    reactions: list[ReactionSpec] = []
    for k, mode in enumerate(node.reaction_modes):
        rho = rank[(*node.path, f"#r{k}")]
        in_scope = (None,) if mode is None else (None, mode)
        events: list[Ref] = [("", "startup"), ("", "shutdown")]
        if mode is not None:
            events.append(("", "reset"))
        events += [("", t.name) for t in node.timers if t.mode in in_scope]
        events += [("", a.name) for a in node.actions if a.mode in in_scope]
        readable = [s for s in sources if rank[key(s)] < rho]
        writable = [d for d in destinations if d not in fed and rank[key(d)] > rho]
        triggers = draw(
            st.lists(st.sampled_from(events + readable), min_size=1, max_size=3, unique=True)
        )
        rest = [s for s in readable if s not in triggers]
        reads = draw(st.lists(st.sampled_from(rest), max_size=1, unique=True)) if rest else []
        writes = (
            draw(st.lists(st.sampled_from(writable), max_size=2, unique=True)) if writable else []
        )
        schedulable = [a.name for a in node.actions if a.mode in in_scope]
        schedules = (
            draw(
                st.lists(
                    st.tuples(st.sampled_from(schedulable), DELAYS),
                    max_size=2,
                    unique_by=lambda s: s[0],
                )
            )
            if schedulable
            else []
        )
        transition = None
        if mode is not None and draw(st.booleans()):
            # Mostly to another mode; to its own mode is a reset (or, with history, nothing).
            others = [i for i in range(len(node.modes)) if i != mode]
            target = draw(st.sampled_from([*others, *others, *others, mode]))
            transition = (target, draw(st.booleans()))
        deadline = draw(DEADLINES)
        reactions.append(
            ReactionSpec(
                name=f"r{k}",
                mode=mode,
                triggers=tuple(triggers),
                sources=tuple(reads),
                writes=tuple(writes),
                schedules=tuple(schedules),
                transition=transition,
                elapse=draw(ELAPSE),
                deadline=deadline,
                check_deadline=deadline is not None and draw(st.booleans()),
            )
        )
    return ReactorSpec(
        name=node.path[-1],
        inputs=tuple(node.inputs),
        outputs=tuple(node.outputs),
        timers=tuple(node.timers),
        actions=tuple(node.actions),
        modes=tuple(node.modes),
        children=tuple(_finish(draw, c, rank) for c in node.children),
        child_modes=tuple(node.child_modes),
        connections=tuple(connections),
        reactions=tuple(reactions),
    )


def identity_orders(spec: ReactorSpec) -> Orders:
    """Instantiate everything in the order the description lists it."""
    orders: Orders = {}

    def visit(s: ReactorSpec, path: tuple[str, ...]) -> None:
        orders[path] = (tuple(range(len(s.children))), tuple(range(len(s.connections))))
        for c in s.children:
            visit(c, (*path, c.name))

    visit(spec, (spec.name,))
    return orders


@st.composite
def permuted_orders(draw: st.DrawFn, spec: ReactorSpec) -> Orders:
    """For every reactor, a permuted order of its children and of its connections."""
    orders: Orders = {}

    def visit(s: ReactorSpec, path: tuple[str, ...]) -> None:
        children = draw(st.permutations(range(len(s.children))))
        connections = draw(st.permutations(range(len(s.connections))))
        orders[path] = (tuple(children), tuple(connections))
        for c in s.children:
            visit(c, (*path, c.name))

    visit(spec, (spec.name,))
    return orders


# ---------------------------------------------------------------------- the builder


def _mix(acc: int, x: int) -> int:
    return (acc * 1_000_003 + x + 0x9E37) & MASK


class Generated(Reactor):
    """A reactor instantiated from a :class:`ReactorSpec`."""

    def __init__(
        self, spec: ReactorSpec, parent: Reactor | None, orders: Orders, salt: int
    ) -> None:
        super().__init__(spec.name, parent)
        path: tuple[str, ...] = (spec.name,) if parent is None else (*_path(parent), spec.name)
        self.spec = spec
        self.elements: dict[str, Any] = {
            "startup": self.startup,
            "shutdown": self.shutdown,
            "reset": self.reset,
        }
        for name in spec.inputs:
            self.elements[name] = self.input(name)
        for name in spec.outputs:
            self.elements[name] = self.output(name)
        modes = [self.mode(m, initial=(i == 0)) for i, m in enumerate(spec.modes)]
        self.modes_ = modes
        self.count = 0
        for i, m in enumerate(modes):
            with m:
                self.reset_state(f"count_{i}", 0)
        for t in spec.timers:
            with _in_mode(modes, t.mode):
                self.elements[t.name] = self.timer(t.name, t.offset, t.period)
        for a in spec.actions:
            with _in_mode(modes, a.mode):
                self.elements[a.name] = self.logical_action(
                    a.name,
                    a.min_delay,
                    a.min_spacing,
                    a.policy,  # type: ignore[arg-type]
                )
        child_order, connection_order = orders[path]
        self.kids: dict[str, Generated] = {}
        for i in child_order:
            with _in_mode(modes, spec.child_modes[i]):
                child = Generated(spec.children[i], self, orders, salt)
            self.kids[child.name] = child
        for i in connection_order:
            c = spec.connections[i]
            self.connect(self._ref(c.source), self._ref(c.destination), after=c.after)
        for k, r in enumerate(spec.reactions):
            with _in_mode(modes, r.mode):
                self._declare(r, salt * 7919 + k)

    def _ref(self, ref: Ref) -> Any:
        owner, name = ref
        return self.elements[name] if owner == "" else self.kids[owner].elements[name]

    def _declare(self, r: ReactionSpec, seed: int) -> None:
        triggers = [self._ref(t) for t in r.triggers]
        sources = [self._ref(s) for s in r.sources]
        writes: list[Port] = [self._ref(w) for w in r.writes]
        schedules: list[tuple[LogicalAction, int]] = [
            (self.elements[a], extra) for a, extra in r.schedules
        ]
        target: tuple[Mode, bool] | None = None
        if r.transition is not None:
            target = (self.modes_[r.transition[0]], r.transition[1])
        effects: list[Any] = [*writes, *(a for a, _ in schedules)]
        if target is not None:
            effects.append(target[0])
        counter = "count" if r.mode is None else f"count_{r.mode}"
        observed = [*triggers, *sources]

        def digest(extra: int) -> int:
            tag = self.tag
            acc = _mix(_mix(seed, tag.time // MSEC), tag.microstep)
            for t in observed:
                acc = _mix(acc, _value(t))
            return _mix(acc, extra)

        def body() -> None:
            setattr(self, counter, getattr(self, counter) + 1)
            acc = digest(getattr(self, counter))
            if r.elapse:
                self.elapse(r.elapse)
            if r.check_deadline:
                self.check_deadline()
            if self.tag.microstep >= MAX_MICROSTEP:
                return
            for i, port in enumerate(writes):
                port.set(_mix(acc, i))
            for i, (action, extra) in enumerate(schedules):
                action.schedule(extra, _mix(acc, 100 + i))
            if target is not None and acc % 3 == 0:
                self.set_mode(target[0], history=target[1])

        def handler() -> None:
            acc = digest(-1)
            if self.tag.microstep < MAX_MICROSTEP and writes:
                writes[0].set(-acc)

        self.reaction(
            body,
            triggers=triggers,
            sources=sources,
            effects=effects,
            deadline=r.deadline,
            handler=handler if r.deadline is not None else None,
            name=r.name,
        )


def _path(r: Reactor) -> tuple[str, ...]:
    return (r.name,) if r.parent is None else (*_path(r.parent), r.name)


class _NoMode:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


def _in_mode(modes: Sequence[Mode], index: int | None) -> Mode | _NoMode:
    return _NoMode() if index is None else modes[index]


def _value(t: Trigger) -> int:
    """A trigger's contribution to a digest: presence and (for ports and actions) value."""
    v = t.value
    return (1 if t.is_present else 0) + 2 * (v if isinstance(v, int) else 0)


def build(spec: ReactorSpec, orders: Orders | None = None, salt: int = 1) -> Generated:
    """Instantiate ``spec``; ``orders`` permutes children and connections per reactor."""
    return Generated(spec, None, orders if orders is not None else identity_orders(spec), salt)


def free(spec: ReactorSpec) -> ReactorSpec:
    """``spec`` with reactions that take no time (no lag, so no deadline is ever missed)."""
    return replace(
        spec,
        children=tuple(free(c) for c in spec.children),
        reactions=tuple(replace(r, elapse=0) for r in spec.reactions),
    )


# ------------------------------------------------------------------------ observing

Record = tuple[Tag, str, Any]


class Recorder(Observer):
    """Keeps every port write and every deadline decision of a run."""

    def __init__(self) -> None:
        self.writes: list[Record] = []
        self.misses: list[tuple[Tag, str, int, str]] = []
        self.starts: list[tuple[Tag, str, bool]] = []
        self.modes: list[tuple[Tag, str, bool]] = []

    def port_set(self, tag: Tag, reaction: Reaction, port: Port, value: Any) -> None:
        self.writes.append((tag, port.fqn, value))

    def deadline_missed(self, tag: Tag, reaction: Reaction, lag: int, where: str) -> None:
        self.misses.append((tag, reaction.fqn, lag, where))

    def reaction_started(self, tag: Tag, reaction: Reaction, handler: bool) -> None:
        self.starts.append((tag, reaction.fqn, handler))

    def mode_changed(
        self, tag: Tag, reactor: Reactor, old: Mode | None, new: Mode, history: bool
    ) -> None:
        self.modes.append((tag, new.fqn, history))


def run(
    spec: ReactorSpec, orders: Orders | None = None, *, fast: bool = True
) -> tuple[Recorder, Environment]:
    """Build and run ``spec`` to the timeout on a fresh simulated clock."""
    recorder = Recorder()
    env = Environment(
        build(spec, orders),
        timeout=TIMEOUT,
        fast=fast,
        clock=SimulatedClock(),
        observer=recorder,
    )
    env.run()
    return recorder, env


def per_tag(records: list[Record]) -> dict[Tag, list[tuple[str, Any]]]:
    """Records grouped by tag, each group sorted (LF leaves one level unordered)."""
    groups: dict[Tag, list[tuple[str, Any]]] = defaultdict(list)
    for tag, fqn, value in records:
        groups[tag].append((fqn, value))
    return {tag: sorted(group) for tag, group in groups.items()}


# ----------------------------------------------------------------------- properties

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@SETTINGS
@given(programs())
def test_same_program_twice_writes_the_same_sequence(spec: ReactorSpec) -> None:
    first, env1 = run(spec)
    second, env2 = run(spec)
    assert first.writes == second.writes
    assert first.starts == second.starts
    assert first.modes == second.modes
    assert env1.tags_processed == env2.tags_processed
    # A starved program stops one microstep after its last tag, others at the timeout.
    assert env1.tag == env2.tag <= Tag(TIMEOUT, 0)


@SETTINGS
@given(st.data())
def test_instantiation_and_connection_order_do_not_matter(data: st.DataObject) -> None:
    spec = free(data.draw(programs(), label="program"))
    orders = data.draw(permuted_orders(spec), label="orders")
    reference, _ = run(spec)
    permuted, _ = run(spec, orders)
    assert per_tag(permuted.writes) == per_tag(reference.writes)


@SETTINGS
@given(programs())
def test_modelled_durations_give_the_same_deadline_decisions(spec: ReactorSpec) -> None:
    # Real-time semantics on virtual time: waiting jumps, elapse() makes later tags late.
    first, _ = run(spec, fast=False)
    second, _ = run(spec, fast=False)
    assert first.misses == second.misses
    assert first.starts == second.starts
    assert first.writes == second.writes


def test_generator_reaches_the_interesting_cases() -> None:
    """Guard against a strategy that silently stops generating what the properties need."""
    seen: dict[str, bool] = defaultdict(bool)

    @settings(
        max_examples=150,
        deadline=None,
        database=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(programs())
    def probe(spec: ReactorSpec) -> None:
        recorder, _ = run(spec, fast=False)
        specs = _all(spec)
        conns = [c for s in specs for c in s.connections]
        seen["after 0"] |= any(c.after == 0 for c in conns)
        seen["after d"] |= any(c.after for c in conns)
        seen["direct"] |= any(c.after is None for c in conns)
        seen["modes"] |= any(s.modes for s in specs)
        seen["history"] |= any(
            r.transition is not None and r.transition[1] for s in specs for r in s.reactions
        )
        seen["depth 3"] |= any(c.children for c in spec.children)
        seen["writes"] |= bool(recorder.writes)
        seen["microsteps"] |= any(t.microstep for t, _, _ in recorder.writes)
        seen["misses"] |= bool(recorder.misses)
        seen["check misses"] |= any(w == "check" for *_, w in recorder.misses)
        seen["fan-out"] |= any(
            len({c.source for c in s.connections}) < len(s.connections) for s in specs
        )
        seen["mode changes"] |= bool(recorder.modes)
        seen["history resumes"] |= any(h for _, _, h in recorder.modes)

    probe()
    missing = sorted(
        k
        for k in (
            "after 0",
            "after d",
            "direct",
            "modes",
            "history",
            "depth 3",
            "writes",
            "microsteps",
            "misses",
            "check misses",
            "fan-out",
            "mode changes",
            "history resumes",
        )
        if not seen[k]
    )
    assert not missing, f"generator never produced: {missing}"


def _all(spec: ReactorSpec) -> list[ReactorSpec]:
    out = [spec]
    for c in spec.children:
        out.extend(_all(c))
    return out
