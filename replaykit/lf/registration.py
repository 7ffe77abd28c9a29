"""LF programs in replaykit's allow-list: identified by source digest, supplied by the user.

A built-in program is registered by code; an LF program is registered for a process when
the user names its file (``replay run FILE.lf``, ``--source FILE.lf``). Its program id is
``lf:<digest>``, the digest covering the main file, every file it imports and every file
its ``files`` property names. A trace records that id and digest (and each ``.lf`` file's
text as an attachment, for people to read); nothing in a trace is ever executed. A replay runs
only the file the user named, and only if its digest is the trace's: a trace of another
program, or of another version of this one, finds no registered program and is refused
(exit 2) with both digests named.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .. import programs
from ..errors import ReplayKitError
from ..llm.latency import latency_model
from ..programs import Built, ProgramSpec
from .builder import build
from .codegen import module_name
from .interpose import CHAT_CALL, GENERATE_CALL
from .program import Program, load
from .runtime import Context
from .world import LiveWorld

#: Program ids of LF programs start with this.
PREFIX = programs.SOURCE_PREFIX

#: The media type of an LF source file attached to a trace.
MEDIA_TYPE = "text/x-lingua-franca"

#: LF programs registered in this process, by id.
_SOURCES: dict[str, Program] = {}


class NoModel(ReplayKitError):
    """A counterfactual run asks a call the trace cannot answer and no model stands for."""


@dataclass(frozen=True)
class LFProgramSpec(ProgramSpec):
    """An allow-listed LF program: the file the user named, and its digest."""

    path: str = ""
    digest: str = ""

    def source_digest(self) -> str:
        """The digest of the LF sources (not of replaykit's modules)."""
        return self.digest

    def attachments(self) -> list[tuple[str, str, bytes]]:
        """The program's ``.lf`` files as parsed (what the digest covers), the main file
        first, each named by its path relative to the main file's folder, to read: a replay
        runs only the file the user names."""
        program = _SOURCES.get(self.id)
        if program is None:
            return []
        base = os.path.dirname(program.path)
        return [
            (os.path.relpath(path, base).replace(os.sep, "/"), MEDIA_TYPE, text.encode())
            for path, text in program.texts.items()
        ]


def program_id(digest: str) -> str:
    return PREFIX + digest


def register_source(path: str) -> LFProgramSpec:
    """Load ``path`` and allow its program (by digest) for this process."""
    program = load(path)
    pid = program_id(program.digest)
    _SOURCES[pid] = program
    module = module_name(program)

    def builder(config: Mapping[str, Any], backend: Any) -> Built:
        return build_program(program, config, backend)

    spec = LFProgramSpec(
        pid,
        builder,
        (module,),
        primary_call=CHAT_CALL,
        with_deadline=_with_deadline,
        fill=_fill,
        fill_name="policy (the built-in scenario's rules, at the recorded latency)",
        latency_model=latency_model,
        path=program.path,
        digest=program.digest,
    )
    programs.supply(spec, os.path.basename(program.path))
    return spec


def config(program: Program, timeout_ns: int | None = None) -> dict[str, Any]:
    """The manifest config of a run of ``program`` (plain data; no path a replay opens)."""
    return {
        "lf": os.path.basename(program.path),
        "main": program.name,
        "timeout_ns": timeout_ns if timeout_ns is not None else program.timeout,
    }


def build_program(program: Program, cfg: Mapping[str, Any], live: Any) -> Built:
    """Build ``program`` for a run; ``live`` is the :class:`LiveWorld` (None in replay)."""
    if live is not None and not isinstance(live, LiveWorld):
        raise TypeError("an LF program's live world must be a LiveWorld")
    ctx = Context(
        program.path, program.package_dir, live, program.properties.get("tracing") is True
    )
    deadline = cfg.get("deadline_ns")
    main = build(program, ctx, None if deadline is None else int(deadline))
    timeout = cfg.get("timeout_ns", program.timeout)
    return Built(
        main,
        timeout=None if timeout is None else int(timeout),
        keepalive=program.keepalive,
    )


def _with_deadline(cfg: Mapping[str, Any], ns: int) -> dict[str, Any]:
    """A what-if on the deadline: every reaction's deadline becomes ``ns``."""
    return {**cfg, "deadline_ns": ns}


def _fill(cfg: Mapping[str, Any]) -> Any:
    """The declared model of a counterfactual run of an LF program.

    A question to the LLM the trace cannot answer gets the policy model's answer (the rules
    of the built-in scenario whose prompt it is), with the recorded latency of the call it
    stands in for, or the median of the requested model's latency model. Other calls
    (files, ``input()``, entropy) have no model: the trace must answer them.
    """
    from ..llm.policy import split_tokens, spread_tokens
    from ..llm.protocol import Reply
    from .world import chat_request, policy_rule

    def fill(name: str, request: Any, recorded: int | None) -> tuple[Any, int]:
        if name not in (CHAT_CALL, GENERATE_CALL):
            raise NoModel(f"a counterfactual run has no model for the call {name}")
        req = chat_request(dict(request), {})
        if recorded is not None:
            latency = recorded
        else:
            latency = round(latency_model(req.model or "llama3-8b").quantile_ms(0.5) * 1e6)
        text = policy_rule(req)
        reply = Reply(text, spread_tokens(split_tokens(text), latency), latency)
        return reply.to_json(), latency

    return fill


def registered(pid: str) -> Program | None:
    """The registered LF program with id ``pid``."""
    return _SOURCES.get(pid)
