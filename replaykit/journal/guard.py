"""The determinism guard: catch a reaction that reads the world behind the journal's back.

A replay is only a proof if every nondeterministic observation of the program went through
the journal boundary (DESIGN.md, consequence 2). A reaction that reads the wall clock, draws
from the global random generator, reads OS entropy or the environment, or opens a socket
itself gets an answer the journal never saw: a live run records one value, a replay gets
another, and verify may or may not notice, depending on whether the value reached an output.

:class:`DeterminismGuard` makes such a read an error at the moment it happens. While it is
entered, the functions below are replaced by thin wrappers; a wrapper called on the guarded
thread (the one running the environment) while a reaction runs (``env.current_reaction`` is set)
and no boundary, clock or observer method is active raises :class:`DeterminismLeak`, which
names the reaction, its reactor, the tag and the function:

- the clock: ``time.time``, ``time.monotonic``, ``time.perf_counter`` and their ``_ns``
  variants, ``time.localtime``/``gmtime``/``ctime``/``strftime`` without a time argument,
  ``datetime.now``/``utcnow``/``today`` and ``date.today`` (see below);
- randomness: every module-level function of :mod:`random` (they share one global
  generator seeded from the OS), ``random.Random()`` or ``.seed()`` without a seed (an
  instance seeded from the OS; a generator seeded with a value is deterministic and
  allowed), :class:`random.SystemRandom`, ``os.urandom``, ``os.getrandom`` and
  :mod:`secrets`;
- the environment: ``os.environ`` (item access, ``get``, ``in``, iteration, ``len``,
  ``copy``) and ``os.getenv``;
- the network: creating a ``socket.socket``, ``socket.create_connection``,
  ``socket.getaddrinfo`` and ``socket.gethostbyname``.

Everything the executor does on the program's behalf is allowed: the environment's boundary
(so an LLM call performed inside ``call`` may open sockets and time itself), its clock, its
observer (the recorder, the verifier), the scheduler between reactions, other threads, and
the :mod:`logging` module (a log record's timestamp is not an input to the program).

Functions imported by name (``from time import time``, ``from datetime import datetime``,
``import datetime``) are also caught in the modules of the program: those named by the
caller (a program spec's ``modules``) and the modules defining the reactions' bodies and
handlers, whose globals are rebound for the guarded window. ``datetime`` is a C type whose
methods cannot be replaced, so ``datetime.now()`` is caught only there, not in library code
the program calls. An RNG created unseeded *before* the run and drawn from in a reaction is
not caught (its creation happened outside any reaction).

Cost: nothing at all when no guard is entered (nothing is patched). While one is, entering
and leaving cost about 1.5 ms, a patched function pays a thread-id lookup, and each boundary,
clock and observer call the environment makes during a reaction one extra Python frame:
verifying a golden stop-sign trace takes about 48 ms instead of 45 ms.
"""

from __future__ import annotations

import datetime as _dt
import functools
import os
import random
import secrets
import socket
import sys
import threading
import time
import types
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from ..errors import ReplayKitError
from ..reactor import Environment, Tag

#: What each kind of leak is called in the message.
KINDS: dict[str, str] = {
    "clock": "read the wall clock",
    "random": "drew from the global random generator",
    "seed": "seeded a random generator from the OS",
    "entropy": "read OS entropy",
    "environment": "read the environment",
    "socket": "opened a socket",
}

#: Modules whose calls are never leaks (their reads do not reach the program's outputs).
ALLOWED_CALLERS: tuple[str, ...] = ("logging",)

# The methods the environment calls while a reaction runs (the others, such as
# ``tag_ended`` or ``wait_until``, only run between reactions, where nothing is guarded).
_BOUNDARY_METHODS = ("read_clock", "call", "random", "physical_action")
_CLOCK_METHODS = ("now", "sleep", "advance", "set")
_OBSERVER_METHODS = ("reaction_started", "reaction_resumed", "port_set", "deadline_missed")


class DeterminismLeak(ReplayKitError):
    """A reaction read the clock, randomness, entropy, the environment or the network
    outside the journal boundary. Exit code 1, like any other divergence."""

    exit_code = 1

    def __init__(self, reaction: str, reactor: str, tag: Tag, kind: str, call: str) -> None:
        self.reaction = reaction
        self.reactor = reactor
        self.tag = tag
        self.kind = kind
        self.call = call
        super().__init__(
            f"reaction {reaction} at tag {tag} {KINDS[kind]} ({call}) outside the journal boundary"
        )


class _Watch:
    """The guarded thread's state: its environment, how deep in allowed code, the leak."""

    __slots__ = ("depth", "env", "leak")

    def __init__(self, env: Environment) -> None:
        self.env = env
        self.depth = 0
        self.leak: DeterminismLeak | None = None


#: Guarded threads (by ident) and their watches; empty unless a guard is entered.
_WATCHES: dict[int, _Watch] = {}
_get_ident = threading.get_ident


def _leaking() -> _Watch | None:
    """The watch of this thread if it is inside a reaction and outside allowed code."""
    w = _WATCHES.get(_get_ident())
    if w is None or w.depth or w.env.current_reaction is None:
        return None
    return w


def _report(w: _Watch, kind: str, call: str, frame_depth: int) -> None:
    """Raise (and remember) the leak, unless the caller is an allowed module."""
    # Any allowed module on the way up counts: logging may reach the clock through a record
    # factory or handler that another library installed.
    frame: Any = sys._getframe(frame_depth)
    for _ in range(12):
        if frame is None:
            break
        caller = frame.f_globals.get("__name__", "")
        if any(caller == m or caller.startswith(m + ".") for m in ALLOWED_CALLERS):
            return
        frame = frame.f_back
    reaction = w.env.current_reaction
    assert reaction is not None
    leak = DeterminismLeak(reaction.fqn, reaction.reactor.fqn, w.env.tag, kind, call)
    if w.leak is None:
        w.leak = leak
    raise leak


def _check(kind: str, call: str) -> None:
    """Report a leak of ``kind`` if this thread is guarded and inside a reaction."""
    w = _leaking()
    if w is not None:
        # frames: 0 _report, 1 _check, 2 the wrapper, 3 its caller
        _report(w, kind, call, 3)


def _wrap(original: Callable[..., Any], kind: str, call: str) -> Callable[..., Any]:
    """A wrapper that reports a leak when called from a reaction, then calls ``original``."""

    def guarded(*args: Any, **kwargs: Any) -> Any:
        w = _leaking()
        if w is not None:
            _report(w, kind, call, 2)
        return original(*args, **kwargs)

    try:
        functools.update_wrapper(guarded, original)
    except (AttributeError, TypeError):
        guarded.__wrapped__ = original  # type: ignore[attr-defined]
    return guarded


def _wrap_if_now(original: Callable[..., Any], call: str, index: int) -> Callable[..., Any]:
    """Like :func:`_wrap` for functions that read the clock only when their time argument
    (positional ``index``) is missing or None (``time.localtime()``, ``time.strftime(f)``)."""

    def guarded(*args: Any, **kwargs: Any) -> Any:
        if len(args) <= index or args[index] is None:
            w = _leaking()
            if w is not None:
                _report(w, "clock", call, 2)
        return original(*args, **kwargs)

    functools.update_wrapper(guarded, original)
    return guarded


def _wrap_seed(original: Callable[..., Any]) -> Callable[..., Any]:
    """``Random.seed``: an unseeded (OS-seeded) generator inside a reaction is a leak."""

    def seed(self: random.Random, a: Any = None, version: int = 2) -> None:
        if a is None:
            w = _leaking()
            if w is not None:
                cls = type(self)
                _report(w, "seed", f"{cls.__module__}.{cls.__qualname__}() without a seed", 2)
        original(self, a, version)

    functools.update_wrapper(seed, original)
    return seed


# ------------------------------------------------------------------- datetime


class _GuardedType(type):
    """Metaclass that makes the guarded datetime types pass for the real ones."""

    _real: type

    def __instancecheck__(cls, obj: object) -> bool:
        return isinstance(obj, cls._real)

    def __subclasscheck__(cls, sub: type) -> bool:
        return issubclass(sub, cls._real)


class _GuardedDate(_dt.date, metaclass=_GuardedType):
    """``datetime.date`` as the program's modules see it while guarded."""

    _real = _dt.date

    def __new__(cls, *args: Any, **kwargs: Any) -> Any:
        """A real ``date``: no guarded type escapes into the program's data."""
        return _dt.date(*args, **kwargs)

    @classmethod
    def today(cls) -> Any:
        _check("clock", "date.today")
        return _dt.date.today()


class _GuardedDatetime(_dt.datetime, metaclass=_GuardedType):
    """``datetime.datetime`` as the program's modules see it while guarded."""

    _real = _dt.datetime

    def __new__(cls, *args: Any, **kwargs: Any) -> Any:
        """A real ``datetime``: no guarded type escapes into the program's data."""
        return _dt.datetime(*args, **kwargs)

    @classmethod
    def now(cls, tz: _dt.tzinfo | None = None) -> Any:
        _check("clock", "datetime.now")
        return _dt.datetime.now(tz)

    @classmethod
    def utcnow(cls) -> Any:
        _check("clock", "datetime.utcnow")
        return _dt.datetime.utcnow()

    @classmethod
    def today(cls) -> Any:
        _check("clock", "datetime.today")
        return _dt.datetime.today()


def _datetime_module() -> types.ModuleType:
    """A stand-in for the ``datetime`` module with the guarded types."""
    module = types.ModuleType(_dt.__name__, _dt.__doc__)
    module.__dict__.update({k: v for k, v in vars(_dt).items() if not k.startswith("__")})
    module.datetime = _GuardedDatetime  # type: ignore[attr-defined]
    module.date = _GuardedDate  # type: ignore[attr-defined]
    return module


# -------------------------------------------------------------------- patches


_MISSING = object()


class _Patches:
    """Process-wide replacements, installed by the first guard and removed by the last."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.users = 0
        self.saved: list[tuple[Any, str, Any]] = []
        #: id(original) -> wrapper, for rebinding names imported from the patched modules.
        self.by_id: dict[int, Any] = {}

    def _set(self, owner: Any, name: str, value: Any) -> None:
        if isinstance(owner, type):
            previous = owner.__dict__.get(name, _MISSING)
        else:
            previous = getattr(owner, name, _MISSING)
        if previous is not _MISSING:
            self.by_id[id(previous)] = value
        self.saved.append((owner, name, previous))
        setattr(owner, name, value)

    def _targets(self) -> Iterator[tuple[Any, str, Callable[[Any], Any]]]:
        """(owner, attribute, original -> replacement) for everything the guard patches."""
        for name in (
            "time",
            "time_ns",
            "monotonic",
            "monotonic_ns",
            "perf_counter",
            "perf_counter_ns",
        ):
            yield time, name, functools.partial(_wrap, kind="clock", call=f"time.{name}")
        for name in ("localtime", "gmtime", "ctime"):
            yield time, name, functools.partial(_wrap_if_now, call=f"time.{name}", index=0)
        yield time, "strftime", functools.partial(_wrap_if_now, call="time.strftime", index=1)
        inst = getattr(random, "_inst", None)
        for name in random.__all__:
            value = getattr(random, name, None)
            if getattr(value, "__self__", None) is inst and inst is not None:
                yield random, name, functools.partial(_wrap, kind="random", call=f"random.{name}")
        yield random.Random, "seed", _wrap_seed
        for name in ("random", "getrandbits", "randbytes"):
            yield (
                random.SystemRandom,
                name,
                functools.partial(_wrap, kind="entropy", call=f"random.SystemRandom.{name}"),
            )
        for name in ("urandom", "getrandom"):
            if hasattr(os, name):
                yield os, name, functools.partial(_wrap, kind="entropy", call=f"os.{name}")
        for name in (
            "token_bytes",
            "token_hex",
            "token_urlsafe",
            "randbelow",
            "randbits",
            "choice",
        ):
            yield secrets, name, functools.partial(_wrap, kind="entropy", call=f"secrets.{name}")
        for name in ("getenv", "getenvb"):
            if hasattr(os, name):
                yield os, name, functools.partial(_wrap, kind="environment", call=f"os.{name}")
        environ_type = type(os.environ)
        for name in ("__getitem__", "__iter__", "__len__", "__contains__", "copy"):
            yield (
                environ_type,
                name,
                functools.partial(_wrap, kind="environment", call="os.environ"),
            )
        yield (
            socket.socket,
            "__init__",
            functools.partial(_wrap, kind="socket", call="socket.socket"),
        )
        for name in ("create_connection", "getaddrinfo", "gethostbyname"):
            yield socket, name, functools.partial(_wrap, kind="socket", call=f"socket.{name}")

    def acquire(self) -> None:
        with self.lock:
            self.users += 1
            if self.users > 1:
                return
            for owner, name, make in self._targets():
                original = getattr(owner, name)
                self._set(owner, name, make(original))
            self.by_id[id(_dt.datetime)] = _GuardedDatetime
            self.by_id[id(_dt.date)] = _GuardedDate

    def release(self) -> None:
        with self.lock:
            self.users -= 1
            if self.users > 0:
                return
            for owner, name, previous in reversed(self.saved):
                if previous is _MISSING:
                    delattr(owner, name)
                else:
                    setattr(owner, name, previous)
            self.saved.clear()
            self.by_id.clear()


_PATCHES = _Patches()


def _allowed(method: Callable[..., Any], watch: _Watch, thread: int) -> Callable[..., Any]:
    """``method``, with the guarded thread marked as in allowed code while it runs."""

    def allowed(*args: Any, **kwargs: Any) -> Any:
        if _get_ident() != thread:  # another thread (a sensor, a writer): not guarded
            return method(*args, **kwargs)
        watch.depth += 1
        try:
            return method(*args, **kwargs)
        finally:
            watch.depth -= 1

    functools.update_wrapper(allowed, method)
    return allowed


def _program_globals(env: Environment, modules: Iterable[str]) -> list[dict[str, Any]]:
    """The globals of the program's modules and of the modules defining its reactions."""
    seen: dict[int, dict[str, Any]] = {}
    prefixes = tuple(modules)
    for name, module in list(sys.modules.items()):
        if module is not None and any(name == p or name.startswith(p + ".") for p in prefixes):
            seen[id(module.__dict__)] = module.__dict__
    for reaction in env.reactions:
        for fn in (reaction.body, reaction.handler):
            g = getattr(getattr(fn, "__func__", fn), "__globals__", None)
            if isinstance(g, dict):
                seen[id(g)] = g
    own = globals()
    return [g for g in seen.values() if g is not own]


class DeterminismGuard:
    """Context manager: guard the reactions of ``env`` on the thread that enters it.

    Enter it on the thread that will call ``env.run()``. ``modules`` names packages or
    modules of the program whose imported names (``from time import time``) are rebound for
    the guarded window. The first leak raises :class:`DeterminismLeak` in the reaction; if
    the reaction swallows it, leaving the guard raises it again. :attr:`leak` holds it.
    """

    def __init__(self, env: Environment, modules: Iterable[str] = ()) -> None:
        self.env = env
        self.modules = tuple(modules)
        self._watch = _Watch(env)
        self._instance_saved: list[tuple[Any, str, Any]] = []
        self._globals_saved: list[tuple[dict[str, Any], str, Any, Any]] = []
        self._thread: int | None = None

    @property
    def leak(self) -> DeterminismLeak | None:
        """The first leak found, if any."""
        return self._watch.leak

    def __enter__(self) -> DeterminismGuard:
        ident = _get_ident()
        if ident in _WATCHES:
            raise RuntimeError("this thread is already guarded")
        _PATCHES.acquire()
        try:
            self._allow(self.env.boundary, _BOUNDARY_METHODS)
            self._allow(self.env.clock, _CLOCK_METHODS)
            if self.env.observer is not None:
                self._allow(self.env.observer, _OBSERVER_METHODS)
            self._rebind(_program_globals(self.env, self.modules))
        except BaseException:
            self._restore()
            _PATCHES.release()
            raise
        self._thread = ident
        _WATCHES[ident] = self._watch
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, tb: Any) -> None:
        if self._thread is not None:
            _WATCHES.pop(self._thread, None)
            self._thread = None
            self._restore()
            _PATCHES.release()
        leak = self._watch.leak
        if leak is not None and exc is not leak:
            # The reaction swallowed the leak (or failed differently because of it).
            raise leak from exc

    # ------------------------------------------------------------------ helpers

    def _allow(self, obj: Any, names: Iterable[str]) -> None:
        """Make ``obj``'s methods allowed code (instance attributes, removed on exit)."""
        for name in names:
            method = getattr(obj, name, None)
            if method is None or not callable(method):
                continue
            previous = obj.__dict__.get(name, _MISSING) if hasattr(obj, "__dict__") else _MISSING
            try:
                setattr(obj, name, _allowed(method, self._watch, _get_ident()))
            except (AttributeError, TypeError):
                continue  # a slotted object: its calls stay guarded
            self._instance_saved.append((obj, name, previous))

    def _rebind(self, namespaces: list[dict[str, Any]]) -> None:
        by_id = _PATCHES.by_id
        module = None
        for g in namespaces:
            for key, value in list(g.items()):
                if key.startswith("__"):
                    continue
                if value is _dt:
                    module = module or _datetime_module()
                    replacement: Any = module
                else:
                    replacement = by_id.get(id(value))
                    if replacement is None:
                        continue
                g[key] = replacement
                self._globals_saved.append((g, key, value, replacement))

    def _restore(self) -> None:
        for obj, name, previous in reversed(self._instance_saved):
            if previous is _MISSING:
                try:
                    delattr(obj, name)
                except AttributeError:
                    pass
            else:
                setattr(obj, name, previous)
        self._instance_saved.clear()
        for g, key, original, replacement in reversed(self._globals_saved):
            if g.get(key) is replacement:
                g[key] = original
        self._globals_saved.clear()


def guarded(env: Environment, enabled: bool, modules: Iterable[str] = ()) -> Any:
    """A :class:`DeterminismGuard` for ``env`` if ``enabled``, else a no-op context."""
    import contextlib

    return DeterminismGuard(env, modules) if enabled else contextlib.nullcontext()


__all__ = ["ALLOWED_CALLERS", "KINDS", "DeterminismGuard", "DeterminismLeak", "guarded"]
