"""Write docs/cli.md from the ``replay`` parser itself, so the reference cannot drift.

python tools/gen_cli_docs.py          # rewrite docs/cli.md
python tools/gen_cli_docs.py --check  # exit 1 if docs/cli.md is stale (the tests do this)
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

# argparse wraps usage lines to the terminal width: pin it so the page is the same anywhere.
os.environ["COLUMNS"] = "100"

from replaykit.cli.main import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "cli.md"

HEADER = """# `replay` command reference

Generated from the command's own parser by `python tools/gen_cli_docs.py`; a test checks
that this page matches `replay --help` and every `replay COMMAND --help`.

## Conventions

- Every command accepts `--help`, and `--json` for machines (one JSON document on stdout).
- **What a command writes is named by `-o` / `--output`**: a file for `run`, `calibrate`,
  `recover`, `upgrade`, `whatif`, `plot`, `shrink`, `tamper`, `import` and `keygen` (its
  `.pub` beside it); a folder for
  `sweep` and `fuzz`, which write
  several files. Without it a command that must write picks a default beside its input or
  under `traces/` (its help says where), creating missing folders. The older
  spellings `--record` (`run`, `calibrate`) and `--save` (`sweep`, `fuzz`) still work but
  are not shown.
- Results go to stdout; progress bars, warnings and errors go to stderr (an error is one
  line). On a terminal output is styled and fitted to its width; piped to a file or another
  program it is plain text: no colour or other escape codes, no line wrapped.
- Times are LF's: a number with a unit (`250ms`, `2.4s`, `1 s`).

## Exit codes

| code | meaning |
|---|---|
| 0 | success: identical (verify), same outputs (diff), healthy (doctor), properties held (fuzz) |
| 1 | divergence (verify), other outputs (diff), a damaged trace (doctor), a failed property |
| 2 | unusable input: a bad trace, scenario, config or option; one line on stderr says what |
| 3 | internal error: a bug in replaykit (one line on stderr; please report it) |
| 130 | interrupted (Ctrl-C); a recording in progress is still finished cleanly |

Signatures: `verify --key` exits 1 naming the first checkpoint whose signature fails, and
2 for a trace that is not signed; a missing, unreadable or malformed key file is exit 2.

## Time values

Every time option (`--deadline`, `--tag`, `--around`, `--time-budget`, sweep ranges, the
times in `whatif --set`) takes an LF time value: a number and one of LF's units, `nsec`,
`usec`, `msec`, `sec`, `minute`, `hour`, `day`, `week`, their plurals (`msecs`, `seconds`,
...) or short forms (`ns`, `us`, `ms`, `s`, `min`, `h`, `d`, `wk`), e.g. `250 ms` or `0.5sec`.
A unit is required (only `0` may go without); `inf`, `nan`, negative times and times beyond
about 292 years are refused with exit 2.

## Outputs

A command never writes over its input, writes a file whole or not at all (an error leaves
nothing behind), and by default writes under `traces/runs/` of the current folder (ignored
by git and pytest), never beside its input: running a command on a corpus such as `traces/`
adds nothing to it.

## Commands
"""


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subparsers of ``replay``, by name, in the order ``--help`` lists them."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices.items())
    return {}


def _option_row(action: argparse.Action) -> str | None:
    if action.help == argparse.SUPPRESS or isinstance(action, argparse._HelpAction):
        return None
    if action.option_strings:
        names = ", ".join(f"`{o}`" for o in action.option_strings)
        if action.nargs != 0 and action.metavar is not None:
            names += f" `{action.metavar}`"
        elif action.nargs != 0:
            names += f" `{action.dest.upper()}`"
        if action.choices is not None:
            names += " (" + " \\| ".join(str(c) for c in action.choices) + ")"
    else:
        names = f"`{action.metavar or action.dest}`"
    text = (action.help or "").replace("|", "\\|").replace("\n", " ")
    return f"| {names} | {text} |"


def render() -> str:
    parser = build_parser()
    out = [HEADER]
    subs = subcommands(parser)
    out.append("| command | what it does |\n|---|---|")
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                out.append(f"| [`{choice.dest}`](#replay-{choice.dest}) | {choice.help} |")
    out.append("")
    for name, sub in subs.items():
        out.append(f"### replay {name}\n")
        usage = sub.format_usage().strip().removeprefix("usage: ")
        out.append(f"```\n{usage}\n```\n")
        if sub.description:
            out.append(sub.description + "\n")
        rows = [r for r in map(_option_row, sub._actions) if r]
        if rows:
            out.append("| argument | meaning |\n|---|---|")
            out.extend(rows)
            out.append("")
        if sub.epilog:
            out.append(sub.epilog + "\n")
    return "\n".join(out).rstrip() + "\n"


def main() -> None:
    check = "--check" in sys.argv
    text = render()
    if check:
        if not DOC.exists() or DOC.read_text() != text:
            print("docs/cli.md is stale: run python tools/gen_cli_docs.py", file=sys.stderr)
            sys.exit(1)
        return
    DOC.write_text(text)
    print(f"wrote {DOC}")


if __name__ == "__main__":
    main()
