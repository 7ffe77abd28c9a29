"""LF programs in replaykit's allow-list: identified by source digest, supplied by the user.

A built-in program is registered by code; an LF program is registered for a process when
the user names its file (``replay run FILE.lf``, ``--source FILE.lf``). Its program id is
``lf:<digest>``, the digest covering the main file, every file it imports and every file
its ``files`` property names. A trace records that id and digest (and the main file's text
as an attachment, for people to read); nothing in a trace is ever executed. A replay runs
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
from ..programs import Built, ProgramSpec
from .builder import build
from .codegen import MODULE_PREFIX
from .program import Program, load
from .runtime import Context
from .world import LiveWorld

#: Program ids of LF programs start with this.
PREFIX = "lf:"

#: LF programs registered in this process, by id.
_SOURCES: dict[str, Program] = {}


class SourceMismatch(ReplayKitError):
    """A trace of an LF program whose source the user did not supply (or supplied another)."""


@dataclass(frozen=True)
class LFProgramSpec(ProgramSpec):
    """An allow-listed LF program: the file the user named, and its digest."""

    path: str = ""
    digest: str = ""
    attachment_name: str = ""

    def source_digest(self) -> str:
        """The digest of the LF sources (not of replaykit's modules)."""
        return self.digest


def program_id(digest: str) -> str:
    return PREFIX + digest


def register_source(path: str) -> LFProgramSpec:
    """Load ``path`` and allow its program (by digest) for this process."""
    program = load(path)
    pid = program_id(program.digest)
    _SOURCES[pid] = program
    module = (
        MODULE_PREFIX
        + "".join(c if c.isalnum() or c == "_" else "_" for c in program.name)
        + "_"
        + program.digest[:12]
    )

    def builder(config: Mapping[str, Any], live: Any) -> Built:
        return build_program(program, config, live)

    spec = LFProgramSpec(
        pid,
        builder,
        (module,),
        primary_call="ollama.chat",
        path=program.path,
        digest=program.digest,
        attachment_name=os.path.basename(program.path),
    )
    programs.register(spec)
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
    main = build(program, ctx)
    timeout = cfg.get("timeout_ns", program.timeout)
    return Built(
        main,
        timeout=None if timeout is None else int(timeout),
        keepalive=program.keepalive,
    )


def missing_source(pid: str) -> SourceMismatch:
    """The error for a trace of an LF program that is not registered."""
    digest = pid[len(PREFIX) :]
    if not _SOURCES:
        return SourceMismatch(
            f"the trace ran an LF program (source digest {digest[:16]}...); name its file "
            "with --source FILE.lf"
        )
    given = ", ".join(
        f"{os.path.basename(p.path)} has digest {p.digest[:16]}..." for p in _SOURCES.values()
    )
    return SourceMismatch(
        f"the trace ran an LF program with source digest {digest[:16]}..., but {given}: "
        "not the source this trace was recorded from"
    )


def registered(pid: str) -> Program | None:
    """The registered LF program with id ``pid``."""
    return _SOURCES.get(pid)
