"""The command line's LF part: ``replay run FILE.lf`` and ``--source FILE.lf``.

``replay run FILE.lf`` records a run of an LF program (its options: ``--map-path``,
``--map-model``, ``--timeout``, and the usual ``--llm``, ``--model``, ``--seed``,
``--realtime``/``--fast``, ``--record``). LF runs are always guarded: a reaction that reads
the world behind the journal's back fails the run at once (exit 1), instead of leaving a
trace that cannot verify. Every command that reads traces takes ``--source FILE.lf``, the
LF program a trace names (by digest); nothing else is ever run.

Exit codes of ``replay run FILE.lf``: 0, or the status the program passed to ``exit(n)``;
1 a reaction raised (``file:line: error: ...``) or read the world outside the journal; 2
the program cannot be built (``file:line:col: error: ...``) or an option is wrong.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Iterable
from typing import Any

from ..reactor.tag import parse_time

Sub = Any


def is_lf(name: str) -> bool:
    """Whether a ``replay run`` argument names an LF file."""
    return name.endswith(".lf")


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The options ``replay run`` has for LF programs."""
    group = p.add_argument_group("LF programs (replay run FILE.lf)")
    group.add_argument(
        "--map-path",
        action="append",
        metavar="OLD=NEW",
        help="read NEW where the program opens OLD (a file or a folder prefix; repeatable)",
    )
    group.add_argument(
        "--map-model",
        action="append",
        metavar="OLD=NEW",
        help="ask the Ollama server for model NEW where the program asks for OLD",
    )
    group.add_argument(
        "--timeout",
        metavar="TIME",
        help="end the run at this logical time, e.g. '13 s' (default: the target's timeout)",
    )


def add_source_option(sub: Sub) -> None:
    """``--source FILE.lf`` on every command that reads a trace or a program."""
    for name, parser in sub.choices.items():
        if name == "run":
            continue
        parser.add_argument(
            "--source",
            action="append",
            metavar="PROGRAM.lf",
            help="the LF program a trace was recorded from (run only if its digest matches)",
        )


def register_sources(args: argparse.Namespace) -> None:
    """Allow the LF programs named with ``--source``."""
    register_files(getattr(args, "source", None) or ())


def register_files(paths: Iterable[str]) -> None:
    """Allow the LF programs of ``paths`` (files the user named), in this process: the
    command line's, and a fuzz campaign's worker process for the files its parent got."""
    if not paths:  # nothing to load: LF's parser and builder stay unimported
        return
    from .registration import register_source

    for path in paths:
        register_source(path)


def prepare(
    args: argparse.Namespace,
) -> tuple[str, dict[str, Any], Any, dict[str, Any], int, Callable[[], Any] | None]:
    """(program id, config, live world, backend identity, horizon, no outcome)."""
    from .registration import config, register_source, registered
    from .world import LiveWorld, WorldOptionError, make_backend, parse_maps

    spec = register_source(args.scenario)
    program = registered(spec.id)
    assert program is not None
    timeout = None
    if args.timeout:
        try:
            timeout = parse_time(args.timeout)
        except ValueError as e:
            raise WorldOptionError(f"--timeout: {e}") from None
    path_map = parse_maps(args.map_path, "--map-path")
    model_map = parse_maps(args.map_model, "--map-model")
    backend = None
    identity: dict[str, Any] = {"kind": "none", "note": "the program asks no LLM"}
    if uses_ollama(program):
        backend = make_backend(
            args.llm,
            model=args.model,
            host=args.host,
            seed=args.seed,
            realtime=args.realtime,
            grammar=args.grammar,
        )
        identity = {**backend.describe(), "model_map": dict(model_map)}
    identity["path_map"] = dict(path_map)
    args.guard = True
    cfg = config(program, timeout)
    horizon = int(cfg["timeout_ns"] or 0)
    if cfg["timeout_ns"] is None and program.keepalive:
        print(
            f"replay: note: {os.path.basename(program.path)} is kept alive and has no timeout: "
            "it runs until interrupted (Ctrl-C ends the recording cleanly); give --timeout",
            file=sys.stderr,
        )
    # With --json, standard output is the summary's: the program prints to stderr.
    stdout = sys.stderr if args.json else None
    world = LiveWorld(backend, path_map, model_map, stdout)
    return spec.id, cfg, world, identity, horizon, None


def uses_ollama(program: Any) -> bool:
    """Whether any file of the program imports ``ollama`` (then a backend is made)."""
    for model in program.models.values():
        for code in _code_blocks(model):
            if "ollama" in code:
                return True
    return False


def _code_blocks(model: Any) -> list[str]:
    out = [p.code.text for p in model.preambles]
    for r in model.reactors:
        out += [p.code.text for p in r.preambles]
        out += [x.code.text for x in r.reactions]
        out += [m.code.text for m in r.methods]
    return out
