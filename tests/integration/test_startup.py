"""Start-up: a command line builds only its command's parser and imports only its modules,
and ``replay --help`` and ``replay CMD --help`` still say everything they said."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from replaykit.cli import commands, render
from replaykit.cli.main import build_parser, invoked
from tools.gen_cli_docs import subcommands

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "traces" / "stop_sign-policy-beginner.mcap"


def test_the_top_level_help_lists_every_command_with_its_line() -> None:
    full = build_parser()
    text = full.format_help()
    assert list(subcommands(full)) == list(commands.COMMANDS)
    for action in full._subparsers._group_actions:  # type: ignore[union-attr]
        for choice in action._choices_actions:  # the one-line help of each command
            assert choice.help and f"{choice.dest}" in text
            assert " ".join(choice.help.split()[:3]) in " ".join(text.split())
    assert len(commands.COMMANDS) == 19


@pytest.mark.parametrize("name", list(commands.COMMANDS))
def test_a_command_line_builds_that_command_alone_with_the_same_help(name: str) -> None:
    one = subcommands(build_parser([name, "x"]))
    assert list(one) == [name]
    assert one[name].format_help() == subcommands(build_parser())[name].format_help()


def test_invoked_reads_the_command_past_top_level_flags_only() -> None:
    assert invoked(["verify", "a.mcap"]) == "verify"
    assert invoked(["--version"]) is None
    assert invoked(["info", "-h"]) == "info"
    assert invoked(["-h", "info"]) is None  # the top level's help: every command
    assert invoked(["nosuch", "verify"]) is None  # an unknown command: the full parser
    assert invoked(["--", "verify"]) is None
    assert invoked([]) is None


def test_the_top_level_help_before_a_command_still_lists_every_command() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "replaykit.cli.main", "--help", "verify"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert all(f"    {name}" in r.stdout for name in commands.COMMANDS)


def test_an_unknown_command_is_refused_with_every_choice() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "replaykit.cli.main", "nosuch"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert r.returncode == 2
    assert "invalid choice: 'nosuch'" in r.stderr
    assert all(f"'{name}'" in r.stderr for name in commands.COMMANDS)


def test_verify_from_the_shell_imports_neither_other_commands_nor_rich() -> None:
    probe = (
        "import sys, json; from replaykit.cli.main import main; code = main(['verify', "
        f"{str(GOLDEN)!r}]); print(json.dumps([code, sorted(sys.modules)]))"
    )
    r = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert r.returncode == 0, r.stderr
    first, last = r.stdout.splitlines()
    assert first.startswith(f"✓ {GOLDEN}: identical: ")
    code, modules = json.loads(last)
    assert code == 0
    for heavy in ("rich", "hypothesis", "lark", "replaykit.fuzz", "replaykit.lf.registration"):
        assert not any(m == heavy or m.startswith(heavy + ".") for m in modules), heavy
    assert "replaykit.cli.forensics" not in modules


@pytest.mark.parametrize("message", [" t.mcap: identical: 3 tags", " [bold]x[/] \x1b[31mred\t ok"])
def test_a_piped_mark_line_is_what_a_piped_rich_console_prints(
    message: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rich.text import Text

    plain = io.StringIO()
    monkeypatch.setattr(sys, "stdout", plain)
    render.mark_line("✓", "green", message)
    rich_out = io.StringIO()
    monkeypatch.setattr(sys, "stdout", rich_out)
    render.console().print(Text.assemble(("✓", "green"), render.clean(message)))
    assert plain.getvalue() == rich_out.getvalue()
    assert plain.getvalue() == "✓" + render.clean(message) + "\n"
