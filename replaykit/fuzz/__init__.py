"""Fuzzing LLM latency, replies and driver actions against properties (issue: fuzzing).

- :mod:`.strategies`: Hypothesis strategies for latencies, replies, driver actions and
  physical-action jitter, composed into a :class:`FuzzCase` (plain data);
- :mod:`.case`: the case and the model (:class:`CaseModel`) that answers a ModelSource;
- :mod:`.target`: what is fuzzed (:class:`FuzzTarget`) and one in-memory run
  (:func:`run_case`);
- :mod:`.properties`: the built-in properties and the per-scenario declarations;
- :mod:`.engine`: drawing cases by (seed, run index) and shrinking with Hypothesis;
- :mod:`.campaign`: campaigns over local workers or Ray, shrinking and saving failures;
- :mod:`.recheck`: re-checking a saved failure (the pytest plugin's hook);
- :mod:`.shrink_trace`: minimising a recorded failing trace with counterfactual edits;
- :mod:`.jitter`: physical-action timing jitter for programs that have physical actions.
"""

from .campaign import CampaignReport, CampaignSpec, Failure, fuzz, run_campaign
from .case import Answer, CaseModel, FuzzCase
from .properties import PROPERTIES, SCENARIO_PROPERTIES, Checker, Property, declare, register
from .recheck import recheck
from .shrink_trace import shrink_trace
from .target import FuzzRun, FuzzTarget, coach_target, run_case

__all__ = [
    "PROPERTIES",
    "SCENARIO_PROPERTIES",
    "Answer",
    "CampaignReport",
    "CampaignSpec",
    "CaseModel",
    "Checker",
    "Failure",
    "FuzzCase",
    "FuzzRun",
    "FuzzTarget",
    "Property",
    "coach_target",
    "declare",
    "fuzz",
    "recheck",
    "register",
    "run_campaign",
    "run_case",
    "shrink_trace",
]
