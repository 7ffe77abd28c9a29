"""The environment: the scheduler that executes a program with LF semantics.

Each step processes one tag in three phases, as reactor-uc and reactor-cpp do:

1. pop every event at the next tag and fire its trigger (timers, actions, delayed
   connections, startup, shutdown);
2. run the triggered reactions in order of their global index (level first), each once;
   a port written at this tag wakes the reactions downstream of it;
3. clean up: clear presence, schedule delayed and physical connections with the tag's
   final values, apply mode transitions.

Physical time is never read here directly: the scheduler asks its :class:`Clock` to wait,
and every reading made on the program's behalf goes through its :class:`Boundary`.
"""

from __future__ import annotations

import copy
import heapq
import threading
from heapq import heapify
from typing import Any, Final

from ..errors import PhaseError, ReplayKitError, ValidationError
from .action import PhysicalAction
from .assembly import assemble
from .boundary import Boundary
from .clock import Clock, RealClock, SimulatedClock
from .event import TAG, TRIGGER, VALUE, push
from .mode import Mode
from .observer import Observer
from .port import Port
from .reaction import Reaction
from .reactor import B, Reactor
from .tag import Tag
from .timer import TimerGroup, start_events
from .trigger import Shutdown, Startup, Trigger

# Final: the compiled build keeps these in C statics, not module-dict lookups.
_new_tag: Final = tuple.__new__
_TAG: Final = Tag
_heappush: Final = heapq.heappush
_heappop: Final = heapq.heappop


class ReactionError(ReplayKitError):
    """A reaction body raised; names the reaction and tag."""

    def __init__(self, reaction: str, tag: Tag, error: BaseException) -> None:
        self.reaction = reaction
        self.tag = tag
        self.error = error
        super().__init__(f"reaction {reaction} at tag {tag} raised {type(error).__name__}: {error}")


class ProgramExit(Exception):
    """Raised by a reaction to end the run at once with ``status`` (LF's ``exit(n)``).

    The tag's other reactions and the shutdown reactions do not run; the tag itself ends
    (its values are kept, as a process that exits keeps what it printed) and the run
    returns normally with :attr:`Environment.exit_status` set.
    """

    def __init__(self, status: int) -> None:
        self.status = status
        super().__init__(f"the program exited with status {status}")


class Environment:
    """Runs one program once.

    ``timeout`` (ns) ends the run at tag (timeout, 0). ``fast`` skips waiting for physical
    time. ``keepalive`` keeps a run with an empty event queue waiting for physical actions.
    ``clock`` defaults to a :class:`RealClock`; ``boundary`` to the direct boundary.
    """

    def __init__(
        self,
        main: Reactor,
        *,
        timeout: int | None = None,
        fast: bool = False,
        keepalive: bool = False,
        clock: Clock | None = None,
        boundary: Boundary | None = None,
        observer: Observer | None = None,
    ) -> None:
        self.main = main
        self.timeout = timeout
        # LF's ``fast`` target property; named apart from the CLI's --fast (the simulated
        # clock) and the manifest's field.
        self.skip_waits = fast
        self.keepalive = keepalive
        self.clock: Clock = clock if clock is not None else RealClock()
        self.boundary: Boundary = boundary if boundary is not None else Boundary()
        self.observer = observer
        #: The tag being processed (the start tag before the run).
        self.tag = Tag(0, 0)
        self._started = False
        self._finished = False
        # True while the final tag is processed.
        self._final = False
        self._events: list[list[Any]] = []
        #: The next event's sequence number (event.py).
        self._seq = 0
        self._queue: list[int] = []
        self._touched: list[Trigger] = []
        self._current: Reaction | None = None
        self._transitions: dict[Reactor, tuple[Mode, bool]] = {}
        # Each reactor's place in the declaration order, to apply transitions by (lazily).
        self._places: dict[Reactor, int] | None = None
        self._stop_tag: Tag | None = Tag(timeout, 0) if timeout is not None else None
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._inbox: list[tuple[Tag, PhysicalAction, Any]] = []
        self._assembly = assemble(main, self)
        self._reactions = self._assembly.reactions
        #: Tags processed so far.
        self.tags_processed = 0
        #: Reaction bodies and handlers executed so far.
        self.reactions_executed = 0
        #: The status a reaction ended the run with (:class:`ProgramExit`), else None.
        self.exit_status: int | None = None

    # --------------------------------------------------------------- public

    @property
    def reactions(self) -> list[Reaction]:
        """Every reaction, in execution order (inferred deadline, level, declaration order)."""
        return list(self._reactions)

    @property
    def reactors(self) -> list[Reactor]:
        """Every reactor, top level first, each followed by its children in the order they
        were instantiated (depth first)."""
        return list(self._assembly.reactors)

    @property
    def triggers(self) -> list[Trigger]:
        """Every trigger of the program: ports (each channel), timers, actions, startup,
        shutdown and reset."""
        return list(self._assembly.triggers)

    @property
    def current_reaction(self) -> Reaction | None:
        """The reaction whose body or deadline handler is running; None between reactions."""
        return self._current

    def physical_time(self, reason: str = "read") -> int:
        """Physical time now (ns since start), through the boundary, which may journal it."""
        return self.boundary.read_clock(reason)

    def request_stop(self) -> None:
        """Stop at the next microstep of the current tag (safe from any thread)."""
        with self._lock:
            stop = self.tag.delay(0) if self._started else Tag(0, 0)
            if self._stop_tag is None or stop < self._stop_tag:
                self._stop_tag = stop
            self._cond.notify_all()

    def check_deadline(self) -> bool:
        """Mid-reaction deadline check for the running reaction (LF ``lf_check_deadline``).

        A reaction without a deadline can never miss one: False, without reading the clock.
        """
        reaction = self._current
        if reaction is None:
            raise PhaseError("check_deadline() called outside a reaction")
        if reaction.deadline is None or reaction.handler is None:
            return False
        lag = self.boundary.read_clock("check_deadline") - self.tag.time
        if lag > reaction.deadline:
            obs = self.observer
            if obs is not None:
                obs.deadline_missed(self.tag, reaction, lag, "check")
                obs.reaction_started(self.tag, reaction, True)
            reaction.handler()
            if obs is not None:
                obs.reaction_resumed(self.tag, reaction)
            return True
        return False

    def update_deadline(self, deadline: int) -> None:
        """Set the running reaction's deadline (LF ``update_deadline``); see Reactor's."""
        reaction = self._current
        if reaction is None:
            raise PhaseError("update_deadline() called outside a reaction")
        if reaction.handler is None:
            raise ValidationError(
                f"update_deadline() in {reaction.fqn}: the reaction has no deadline to update"
            )
        if isinstance(deadline, bool) or not isinstance(deadline, int) or deadline < 0:
            raise ValidationError(
                f"update_deadline() in {reaction.fqn}: {deadline!r} is not a duration in ns"
            )
        reaction.deadline = deadline

    def inject(self, trigger: Trigger, tag: Tag, value: Any = None) -> None:
        """Queue an event for ``trigger`` at ``tag`` before or during a run.

        This is how a replay delivers physical actions at the tags they were assigned live.
        """
        if tag < self.tag or (self._started and tag == self.tag):
            raise PhaseError(f"cannot inject {trigger.fqn} at {tag}: it is not in the future")
        self._push(tag, trigger, value)

    def run(self, until: Tag | None = None) -> None:
        """Execute the program to its end.

        With ``until``, halt after the last tag not later than it, without shutdown: this is
        how a replay of a trace cut short (by a crash or Ctrl-C) stops where the trace does.
        """
        if self._started:
            raise PhaseError("an environment runs once; build a new one to run again")
        self._started = True
        obs = self.observer
        self.clock.start()
        self.boundary.bind(self)
        start = Tag(0, 0)
        for s in self._assembly.startups:
            if _active(s):
                self._push(start, s, None)
        for t in start_events(self._assembly.timers):
            if _active(t):
                self._push(Tag(t.offset, 0), t, None)
        if obs is not None:
            obs.started(self)
        error: BaseException | None = None
        try:
            self._loop(until)
            self.boundary.finish()
        except BaseException as e:
            error = e
            raise
        finally:
            self._finished = True
            self._current = None
            if obs is not None:
                obs.stopped(self, error)

    # ------------------------------------------------------------- the loop

    def _loop(self, until: Tag | None) -> None:
        """Process tags until the run ends, each in the three phases of the module docstring.

        This is the executor's hot loop, so it is one frame with its state in locals: per
        tag, a method call or an attribute lookup is a measurable share of a tag that runs a
        handful of reactions. What is rare (waiting, physical actions, stopping, shutdown,
        deadlines, mode transitions) leaves the loop through a call or a guarded branch.
        """
        events = self._events  # edited in place by mode changes, never rebound
        queue = self._queue
        touched = self._touched
        reactions = self._reactions
        delayed = self._assembly.delayed
        skip_waits = self.skip_waits
        # A SimulatedClock (not a subclass, which may wait otherwise) never blocks: waiting
        # for a tag is moving its time forward, which needs neither the lock nor a wake-up.
        clock = self.clock
        instant = skip_waits or type(clock) is SimulatedClock
        next_tag = self._next_tag
        while True:
            # 1. The next tag. In fast mode or on a simulated clock, with no physical action
            # to tag, it is the head event's, or the stop tag if that comes first; anything
            # else asks _next_tag.
            if instant and events and not self._inbox:
                tag: Tag = events[0][TAG]
                stop = self._stop_tag
                final = stop is not None and tag >= stop
                if final:
                    tag = stop  # type: ignore[assignment]
                if not skip_waits:
                    clock.wait_until(tag[0], self._cond, _never)
            else:
                tag, final = next_tag()
            if until is not None and tag > until:
                return
            self.tag = tag
            self.tags_processed += 1
            time, micro = tag
            # 2. Fire every event at this tag, in the order it was queued.
            while events:
                event = events[0]
                at = event[TAG]
                if at is not tag and at != tag:
                    break
                _heappop(events)
                trigger = event[TRIGGER]
                if trigger._modes and not _active(trigger):
                    # Scheduled into a mode that is not active: hold it until the mode resumes.
                    _innermost_inactive(trigger)._suspended.append((0, trigger, event[VALUE]))
                    continue
                trigger._fire(self, event[VALUE])
            if final:
                self._final = True
                for s in self._assembly.shutdowns:
                    if all(m._entered for m in s._modes):
                        s._fire(self, None)
            # 3. Run the triggered reactions by global index (level first), each once. A port
            # written here queues reactions with a higher index, so the heap only grows ahead.
            if queue:
                obs = self.observer
                executed = 0
                reaction: Reaction | None = None
                try:
                    while queue:
                        reaction = reactions[_heappop(queue)]
                        reaction._queued = False
                        self._current = reaction
                        executed += 1
                        deadline = reaction.deadline
                        if deadline is not None:
                            lag = self.boundary.read_clock("deadline") - time
                            # reactor-c: a zero deadline is missed whatever the lag.
                            if lag > deadline or deadline == 0:
                                if obs is not None:
                                    obs.deadline_missed(tag, reaction, lag, "start")
                                    obs.reaction_started(tag, reaction, True)
                                reaction.handler()  # type: ignore[misc]
                                continue
                        if obs is not None:
                            obs.reaction_started(tag, reaction, False)
                        reaction.body()
                except ReplayKitError:
                    raise
                except ProgramExit as exit_:  # not ``e``: mypyc types a name once per function
                    self.exit_status = exit_.status
                    for index in queue:
                        reactions[index]._queued = False
                    queue.clear()
                    final = True
                except Exception as e:
                    assert reaction is not None
                    raise ReactionError(reaction.fqn, tag, e) from e
                finally:
                    self._current = None
                    self.reactions_executed += executed
            # 4. Clean up: clear presence, send the tag's final values down delayed
            # connections (Tag.delay, inlined) and physical ones, apply mode transitions.
            if delayed:
                for t in touched:
                    t.is_present = False
                    if t._delayed:
                        value = t.value
                        for delay, dest in t._delayed:
                            if delay > 0:
                                push(self, _new_tag(_TAG, (time + delay, 0)), dest, value)
                            else:
                                push(self, _new_tag(_TAG, (time, micro + 1)), dest, value)
                    if t._physical:
                        self._send_physical(t)
            else:
                for t in touched:
                    t.is_present = False
            touched.clear()
            if self._transitions:
                self._apply_transitions(tag)
            obs = self.observer
            if obs is not None:
                obs.tag_ended(tag)
            if final:
                return

    def _next_tag(self) -> tuple[Tag, bool]:
        """Decide the next tag to process, waiting for physical time unless fast.

        The loop handles the common fast-mode case itself; this is everything else.
        """
        while True:
            if self._inbox:
                self._drain_inbox()
            events = self._events
            stop = self._stop_tag
            if not events:
                if self.keepalive and not self.clock.simulated and stop is None:
                    with self._cond:
                        if not self._inbox and self._stop_tag is None:
                            self._cond.wait()
                    continue
                if self.keepalive and stop is not None:
                    # Kept alive, a run ends at its stop tag, on any clock: a replay (whose
                    # physical actions are all queued) must end where the live run did.
                    nxt, final = stop, True
                else:
                    # Starvation: the run ends one microstep after the last tag.
                    nxt = self.tag.delay(0) if self.tags_processed else Tag(0, 0)
                    if stop is not None and stop < nxt:
                        nxt = stop
                    final = True
            else:
                nxt, final = events[0][TAG], False
                if stop is not None and nxt >= stop:
                    nxt, final = stop, True
            if self.skip_waits:
                return nxt, final

            def interrupted(stop: Tag | None = stop) -> bool:
                return bool(self._inbox) or self._stop_tag != stop

            with self._cond:
                reached = self.clock.wait_until(nxt.time, self._cond, interrupted)
            if reached:
                if self._inbox:
                    self._drain_inbox()
                    if self._events and self._events[0][TAG] < nxt:
                        continue
                return nxt, final

    # ----------------------------------------------------- events and ports

    def _push(self, tag: Tag, trigger: Trigger | TimerGroup, value: Any) -> list[Any]:
        # A Tag, whatever tuple the caller gave (the event's tag becomes Environment.tag).
        return push(self, tag if type(tag) is Tag else Tag(tag[0], tag[1]), trigger, value)

    def _send_physical(self, port: Trigger) -> None:
        """``port`` was set at this tag and has physical connections (LF ``~>``): tag its
        final value from one physical-clock reading, taken outside any reaction."""
        now = self.boundary.read_clock("physical_connection")
        floor = self.tag.delay(0)
        value = port.value
        for link in port._physical:
            tag = max(Tag(now + link.delay, 0), floor)
            pending = link._pending
            while tag in pending:
                tag = Tag(tag.time, tag.microstep + 1)
            pending[tag] = push(self, tag, link, value)

    def _enqueue(self, reactions: list[Reaction]) -> None:
        queue = self._queue
        for r in reactions:
            if not r._queued and (not r._modes or r._active()):
                r._queued = True
                _heappush(queue, r._index)

    def _enqueue_in_any_mode(self, reactions: list[Reaction]) -> None:
        """Queue reactions even in inactive modes (shutdown reactions of modes once entered)."""
        queue = self._queue
        for r in reactions:
            if not r._queued:
                r._queued = True
                _heappush(queue, r._index)

    def _propagate(self, port: Port, value: Any) -> None:
        touched = self._touched
        port.value = value
        if not port.is_present:
            port.is_present = True
            touched.append(port)
        for q in port._fanout:
            q.value = value
            if not q.is_present:
                q.is_present = True
                touched.append(q)
        if port._downstream:
            self._enqueue(port._downstream)

    def _schedule_physical(self, action: PhysicalAction, extra: int, value: Any) -> None:
        if not self.boundary.accepts_physical:
            # Replay: physical actions arrive from the journal at their recorded tags.
            return
        now = self.boundary.read_clock("physical_action")
        with self._cond:
            self._inbox.append((Tag(now + action.min_delay + extra, 0), action, value))
            self._cond.notify_all()

    def _drain_inbox(self) -> None:
        """Tag physical actions on the scheduler's thread, so their order is the journal's."""
        with self._lock:
            inbox, self._inbox = self._inbox, []
        for tag, action, value in inbox:
            floor = self.tag.delay(0) if self.tags_processed else Tag(0, 0)
            placed = action._place(self, max(tag, floor), value)
            if placed is not None:
                event = action._pending[placed]
                event[VALUE] = self.boundary.physical_action(action, placed, value)

    def _late_builtin(self, reactor: Reactor, cls: type[B]) -> B:
        """A reactor in no mode and without modes names its startup, shutdown or reset
        trigger after assembly (see Reactor._builtin): make it as it would have been.

        No reaction of its reactor declared it, so it wakes none. A startup is present
        during the start tag's reactions, a shutdown during the final tag's, a reset never;
        before the run, startup and shutdown join the others to be fired at their tags.
        """
        trigger = cls.__new__(cls)
        trigger._setup(trigger.kind, reactor, None)
        trigger._env = self
        asm = self._assembly
        asm.triggers.append(trigger)
        if isinstance(trigger, Startup):
            if not self._started:
                asm.startups.append(trigger)
            elif self._current is not None and self.tag == (0, 0):
                trigger.is_present = True
                self._touched.append(trigger)
        elif isinstance(trigger, Shutdown):
            asm.shutdowns.append(trigger)
            if self._final and self._current is not None:
                trigger.is_present = True
                self._touched.append(trigger)
        return trigger

    # ---------------------------------------------------------------- modes

    def _apply_transitions(self, tag: Tag) -> None:
        place = self._places
        if place is None:  # made at the first transition: most programs have none
            place = self._places = {r: i for i, r in enumerate(self._assembly.reactors)}
        pending = sorted(self._transitions.items(), key=lambda kv: place[kv[0]])
        self._transitions.clear()
        for reactor, (target, history) in pending:
            old = reactor._current_mode
            if old is target and history:
                continue
            if old is not None:
                self._suspend(old, tag)
            reactor._current_mode = target
            target._active = True
            first = not target._entered
            target._entered = True
            if history and not first:
                for remaining, trigger, value in target._suspended:
                    self._push(tag.delay(remaining), trigger, value)
                target._suspended.clear()
            else:
                self._reset(target, tag, first, not history)
            if self.observer is not None:
                self.observer.mode_changed(tag, reactor, old, target, history)

    def _suspend(self, mode: Mode, tag: Tag) -> None:
        """Leave ``mode``: move its pending events aside with their remaining delay."""
        mode._active = False
        keep: list[list[Any]] = []
        for event in self._events:
            trigger = event[TRIGGER]
            if mode in trigger._modes:
                mode._suspended.append((event[TAG][0] - tag.time, trigger, event[VALUE]))
                pending = getattr(trigger, "_pending", None)
                if pending is not None:
                    pending.pop(event[TAG], None)
            else:
                keep.append(event)
        if len(keep) != len(self._events):
            heapify(keep)
            self._events[:] = keep

    def _reset(self, mode: Mode, tag: Tag, first: bool, reset: bool = True) -> None:
        """Enter ``mode`` afresh: drop suspended events, reinitialise, restart timers.

        One microstep later, a first entry triggers the mode's startup reactions and a reset
        entry (the first one too, as in LF) its reset reactions; a first entry by history
        triggers startup only.
        """
        mode._suspended.clear()
        for reactor, name, value in mode._states:
            setattr(reactor, name, copy.deepcopy(value))
        for child in mode._children:
            for m in child._modes:
                m._suspended.clear()
                m._active = m.initial
                if m.initial:
                    child._current_mode = m
        # Cancel events still queued for this mode's timers (a reset restarts them).
        timers = set(mode._timers)
        if timers:
            keep = [e for e in self._events if e[TRIGGER] not in timers]
            if len(keep) != len(self._events):
                heapify(keep)
                self._events[:] = keep
        for timer in mode._timers:
            if _active(timer):
                self._push(tag.delay(timer.offset), timer, None)
        owner = mode.reactor
        # A modal reactor's startup and reset always exist after assembly (Reactor._builtin).
        assert owner._startup is not None and owner._reset is not None
        entries: list[tuple[Trigger, Mode | None]] = []
        if first:
            entries += [(t, None) for t in mode._startups]
            entries.append((owner._startup, mode))
        if reset:
            entries += [(t, None) for t in mode._resets]
            entries.append((owner._reset, mode))
        for trigger, only in entries:
            if _active(trigger):
                self._push(tag.delay(0), trigger, only)
        for child in mode._children:
            initial = child._current_mode
            if initial is not None:
                child_first = not initial._entered
                initial._entered = True
                self._reset(initial, tag, child_first, reset)

    def __repr__(self) -> str:
        state = "finished" if self._finished else "running" if self._started else "assembled"
        return f"<Environment {self.main.fqn} {state} at {self.tag}>"


def _never() -> bool:
    """A wait on a SimulatedClock is never interrupted (it does not wait)."""
    return False


def _active(element: Trigger | TimerGroup) -> bool:
    # A loop, not all(...): called per event and per wake, and a generator costs more.
    for mode in element._modes:  # noqa: SIM110
        if not mode._active:
            return False
    return True


def _innermost_inactive(element: Trigger) -> Mode:
    for mode in reversed(element._modes):
        if not mode._active:
            return mode
    raise AssertionError("element is active")


__all__ = ["Environment", "ProgramExit", "ReactionError"]
