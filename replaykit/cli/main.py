"""Entry point of the ``replay`` command.

Exit codes (also in the README and docs/cli.md):

- 0: success (identical, same outputs, healthy)
- 1: divergence (verify), different outputs (diff), a damaged trace (doctor), property
  failed (fuzz)
- 2: unusable input: a bad trace, scenario or config, a bad option
- 3: internal error (a bug in replaykit: please report it)
- 130: interrupted (Ctrl-C); a recording in progress is still finished cleanly
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..errors import ReplayKitError
from . import commands, render

EXIT_OK, EXIT_INPUT, EXIT_INTERNAL, EXIT_INTERRUPT = 0, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # One line, like every other unusable input; the usage is one --help away.
        print(f"replay: error: {message} (see `{self.prog} --help`)", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


def invoked(argv: Sequence[str]) -> str | None:
    """The command ``argv`` names, if it names one (the top level has only flags; its own
    ``--help`` lists every command, so it needs them all)."""
    for arg in argv:
        if arg in ("--", "-h", "--help"):
            return None
        if not arg.startswith("-"):
            return arg if arg in commands.COMMANDS else None
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The command-line parser: with ``argv`` naming a command, only that command's (its
    module alone is imported); otherwise every command's, as ``replay --help`` lists them
    (also used to check docs/cli.md)."""
    parser = _Parser(
        prog="replay",
        description="Record, replay and verify reactor programs with an LLM in the loop.",
        epilog="Exit codes: 0 ok, 1 divergence/difference, 2 unusable input, 3 internal "
        "error, 130 interrupted.",
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"replaykit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    command = invoked(argv) if argv is not None else None
    for name, register in commands.COMMANDS.items():
        if command is None or name == command:
            register(sub)
    from ..lf.cli import add_source_option

    add_source_option(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    if argv is None:
        argv = sys.argv[1:]
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or a bad option (exit 2, already printed)
        return e.code if isinstance(e.code, int) else EXIT_INPUT
    try:
        from ..lf.cli import register_sources

        register_sources(args)
        code: int = args.handler(args)
        return code
    except ReplayKitError as e:
        # A trace's own text reaches many messages: cleaned, it cannot break the one line.
        print(f"replay: error: {render.error_line(str(e))}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("replay: interrupted", file=sys.stderr)
        return EXIT_INTERRUPT
    except BrokenPipeError:
        return EXIT_OK
    except Exception as e:  # never a traceback for users; the one line names the bug
        print(
            f"replay: internal error: {type(e).__name__}: {render.error_line(str(e))}",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def entry() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":
    entry()
