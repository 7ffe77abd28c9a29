"""The deterministic reactor executor, with Lingua Franca semantics (stdlib only).

A program is a tree of :class:`Reactor` objects (with :class:`Bank` rows of them and
:class:`Multiport` rows of ports); an :class:`Environment` assembles and runs it. Physical
time comes from a :class:`Clock` and every nondeterministic observation passes through a
:class:`Boundary`; every value a reaction sets is reported to an
:class:`Observer`. Nothing here reads the wall clock, randomness or the network itself.
"""

# First: native chooses between the compiled and the interpreted modules (native.select).
from . import native as _native
from .action import LogicalAction, PhysicalAction
from .bank import Bank
from .boundary import Boundary
from .clock import Clock, RealClock, SimulatedClock
from .connection import Connection, WidthWarning
from .mode import Mode
from .multiport import Channels, Multiport, interleaved
from .mutable import MutableInput
from .observer import Observer, Observers, SharedValueMutated, SharingCheck
from .port import Input, Output, Port
from .reaction import Reaction
from .reactor import Reactor
from .scheduler import Environment, ProgramExit, ReactionError
from .tag import (
    FOREVER,
    HOUR,
    MINUTE,
    MSEC,
    NSEC,
    SEC,
    USEC,
    Tag,
    format_time,
    msec,
    nsec,
    parse_time,
    sec,
    usec,
)
from .timer import Timer
from .trigger import Reset, Shutdown, Startup, Trigger

# Compiled classes lose their docstrings; the build kept them (native.py).
_native.restore_docs()

__all__ = [
    "FOREVER",
    "HOUR",
    "MINUTE",
    "MSEC",
    "NSEC",
    "SEC",
    "USEC",
    "Bank",
    "Boundary",
    "Channels",
    "Clock",
    "Connection",
    "Environment",
    "Input",
    "LogicalAction",
    "Mode",
    "Multiport",
    "MutableInput",
    "Observer",
    "Observers",
    "Output",
    "PhysicalAction",
    "Port",
    "ProgramExit",
    "Reaction",
    "ReactionError",
    "Reactor",
    "RealClock",
    "Reset",
    "SharedValueMutated",
    "SharingCheck",
    "Shutdown",
    "SimulatedClock",
    "Startup",
    "Tag",
    "Timer",
    "Trigger",
    "WidthWarning",
    "format_time",
    "interleaved",
    "msec",
    "nsec",
    "parse_time",
    "sec",
    "usec",
]
