"""Purpose-made buggy variants of the coach, registered in the allow-list under test ids.

Each is built from the real program by parameters or by rebinding one reaction body, so
replaykit/coach stays untouched:

- ``no-throttle``: the planner's warning throttle set to 0 (it speaks every WARNING);
- ``lenient-parser``: LLMInference keeps a lower-case token as written (``actuate``) instead
  of upper-casing it, so the planner never recognises it.
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from typing import Any

from replaykit.coach.parsing import parse_reply
from replaykit.coach.program import LLM_CALL, LLMInference
from replaykit.coach.prompt import build_request
from replaykit.coach.registration import build as build_coach
from replaykit.llm.protocol import Reply
from replaykit.programs import Built, ProgramSpec, register

NO_THROTTLE = "tests.fuzz:no-throttle"
LENIENT_PARSER = "tests.fuzz:lenient-parser"


def build_no_throttle(cfg: Mapping[str, Any], live: Any) -> Built:
    built = build_coach(cfg, live)
    built.main.coach.planner.throttle = 0  # type: ignore[attr-defined]
    return built


def lenient_parse(text: str, parsing: Any) -> tuple[str, str]:
    """The real parser, except that a lower-case token is passed on as written (the bug)."""
    token, message = parse_reply(text, parsing)
    raw = (text or "").strip()
    if raw:
        written = raw.splitlines()[0].split("|", 1)[0].strip()
        if written.upper() == token and written != token:
            return written, message
    return token, message


def _lenient_infer(self: LLMInference) -> None:
    rd, v, head, steer = self._inputs()
    if rd <= 0.0:
        self.control.set("NONE")
        self.instruction.set("")
        return
    request = build_request(self.scenario, self.model, rd, v, head, steer)
    answer, duration = self.timed_call(LLM_CALL, request.to_json(), self._perform(request))
    reply = Reply.from_json(answer)
    self.latency.set(duration)
    missed = self.check_deadline()
    if reply.error is not None:
        if not missed:
            self.fallback()
        return
    token, message = lenient_parse(reply.text, self.scenario.parsing)
    self.control.set(token)
    self.instruction.set(message)


def build_lenient_parser(cfg: Mapping[str, Any], live: Any) -> Built:
    built = build_coach(cfg, live)
    llm = built.main.coach.llm  # type: ignore[attr-defined]
    for reaction in llm._reactions:
        if getattr(reaction.body, "__func__", None) is LLMInference.infer:
            reaction.body = types.MethodType(_lenient_infer, llm)
    return built


register(ProgramSpec(NO_THROTTLE, build_no_throttle, ("replaykit.coach", "fuzz_variants")))
register(ProgramSpec(LENIENT_PARSER, build_lenient_parser, ("replaykit.coach", "fuzz_variants")))
