"""``replay programs``: the programs a trace may name, and whether each one loads."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from . import render


def add_programs(sub: Any) -> None:
    p = sub.add_parser(
        "programs",
        help="list the installed programs a trace may name (the replaykit.programs plugins)",
        description="List every program declared in the replaykit.programs entry-point group "
        "of the installed packages, loading each to check it: its id (what a trace names), "
        "the package and entry point that declare it, the modules its source digest covers. "
        "Exit 0 if every plugin loads, 2 if one does not (named on stderr).",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(handler=cmd_programs)


def cmd_programs(args: argparse.Namespace) -> int:
    from ..programs import installed

    found = installed()
    broken = [p for p in found if p.error]
    for p in broken:
        print(f"replay: error: program plugin {p.id!r} ({p.where}) {p.error}", file=sys.stderr)
    if args.json:
        render.print_json([p.to_json() for p in found])
    else:
        # Plain lines: ids are shown whole, and plugin metadata never as markup.
        for p in found:
            print(f"{p.id}  ({p.where})")
            print(f"    {p.error}" if p.error else f"    modules: {', '.join(p.modules)}")
    return 2 if broken else 0
