"""The agentic driving coach (Prahlad, Fan and Kim, FMSys'26) as a replaykit program.

Scenarios are data (:func:`load_scenario`); :func:`build_program` wires the Driver, Car,
Environment and Coach reactors for one scenario, driver profile and LLM backend; a
:class:`CoachOutcome` observer collects what a run did and summarises it.
"""

from .outcome import CoachOutcome, CoachSummary
from .parsing import parse_reply
from .program import PROGRAM_ID, CoachProgram, build_program
from .rle import parse_script
from .scenario import BUILTIN, Scenario, ScenarioError, load_scenario

__all__ = [
    "BUILTIN",
    "PROGRAM_ID",
    "CoachOutcome",
    "CoachProgram",
    "CoachSummary",
    "Scenario",
    "ScenarioError",
    "build_program",
    "load_scenario",
    "parse_reply",
    "parse_script",
]
