"""The deterministic reactor executor, with Lingua Franca semantics (stdlib only).

A program is a tree of :class:`Reactor` objects; an :class:`Environment` assembles and runs
it. Physical time comes from a :class:`Clock` and every nondeterministic observation passes
through a :class:`Boundary`; every value a reaction sets is reported to an
:class:`Observer`. Nothing here reads the wall clock, randomness or the network itself.
"""

from .action import LogicalAction, PhysicalAction
from .boundary import Boundary
from .clock import Clock, RealClock, SimulatedClock
from .mode import Mode
from .observer import Observer, Observers
from .port import Input, Output, Port
from .reaction import Reaction
from .reactor import Connection, Reactor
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

__all__ = [
    "FOREVER",
    "HOUR",
    "MINUTE",
    "MSEC",
    "NSEC",
    "SEC",
    "USEC",
    "Boundary",
    "Clock",
    "Connection",
    "Environment",
    "Input",
    "LogicalAction",
    "Mode",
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
    "Shutdown",
    "SimulatedClock",
    "Startup",
    "Tag",
    "Timer",
    "Trigger",
    "format_time",
    "msec",
    "nsec",
    "parse_time",
    "sec",
    "usec",
]
