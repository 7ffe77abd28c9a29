"""docs/cli.md documents every command, option and exit code, exactly as the parser has them."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

from replaykit.cli.main import build_parser
from tools.gen_cli_docs import subcommands

ROOT = Path(__file__).resolve().parents[2]


def _help(*args: str) -> str:
    r = subprocess.run(
        [sys.executable, "-m", "replaykit.cli.main", *args, "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
        env={"COLUMNS": "200", "PATH": "/usr/bin:/bin"},
    )
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_cli_md_is_generated_from_the_parser() -> None:
    r = subprocess.run(
        [sys.executable, "tools/gen_cli_docs.py", "--check"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr


def test_every_command_and_option_of_help_is_documented() -> None:
    doc = (ROOT / "docs" / "cli.md").read_text()
    top = _help()
    commands = re.findall(r"^    (\w+)\s", top, flags=re.M)
    assert len(commands) >= 10
    for command in commands:
        assert f"### replay {command}" in doc, command
        section = doc.split(f"### replay {command}")[1].split("### replay ")[0]
        for option in set(re.findall(r"(--[a-z][a-z0-9-]*)", _help(command))):
            if option == "--help":
                continue
            assert f"`{option}" in section, (command, option)


def test_exit_codes_documented_everywhere() -> None:
    doc = (ROOT / "docs" / "cli.md").read_text()
    readme = (ROOT / "README.md").read_text()
    for code in ("0", "1", "2", "3", "130"):
        assert f"| {code} |" in doc and f"| {code} |" in readme


#: Options that name a file a command reads (the only path options not spelled -o).
INPUT_FILES = {("fuzz", "--reproduce"), ("import", "--driver")}


def _options(sub: argparse.ArgumentParser) -> list[argparse.Action]:
    """The options ``--help`` shows."""
    return [a for a in sub._actions if a.option_strings and a.help != argparse.SUPPRESS]


def _writers(doc: str, kind: str) -> set[str]:
    """The commands the conventions say write ``kind`` (a file, a folder) to ``-o``."""
    rules = doc.split("## Conventions")[1].split("\n## ")[0]
    m = re.search(rf"a {kind} for ((?:`\w+`(?:,| and)? ?)+)", " ".join(rules.split()))
    assert m, kind
    return set(re.findall(r"`(\w+)`", m.group(1)))


def test_one_spelling_for_what_a_command_writes() -> None:
    """docs/cli.md's rule holds for every command: -o/--output, a file or a folder."""
    doc = (ROOT / "docs" / "cli.md").read_text()
    subs = subcommands(build_parser())
    files, folders = set(), set()
    for name, sub in subs.items():
        for action in _options(sub):
            path_like = re.search(r"FILE|DIR|OUT|\.mcap|\.png", str(action.metavar or ""))
            if (name, action.option_strings[-1]) in INPUT_FILES:
                continue
            if action.dest == "output" or path_like:
                assert action.option_strings == ["-o", "--output"], (name, action.option_strings)
                (folders if action.metavar == "DIR" else files).add(name)
            for spelling in ("--record", "--save", "--out", "--output-dir", "--dir"):
                assert spelling not in action.option_strings, (name, spelling)
    assert (
        files
        == _writers(doc, "file")
        == {
            "run",
            "calibrate",
            "recover",
            "upgrade",
            "whatif",
            "plot",
            "shrink",
            "tamper",
            "import",
            "keygen",
        }
    )
    assert folders == _writers(doc, "folder") == {"sweep", "fuzz"}


def test_old_spellings_still_parse_to_the_output() -> None:
    parser = build_parser()
    old = {
        ("run", "--record"): ["run", "stop_sign"],
        ("calibrate", "--record"): ["calibrate"],
        ("sweep", "--save"): ["sweep", "t.mcap", "--latency-scale", "1..2"],
        ("fuzz", "--save"): ["fuzz", "stop_sign"],
    }
    for (_command, spelling), argv in old.items():
        assert parser.parse_args([*argv, spelling, "x"]).output == "x"
        assert parser.parse_args([*argv, "-o", "y"]).output == "y"
    # fuzz fills its campaign defaults in after parsing (to refuse them with --reproduce);
    # its default folder is outside any corpus.
    from replaykit.cli.fuzz import CAMPAIGN_DEFAULTS

    assert parser.parse_args(["fuzz", "stop_sign"]).output is None
    assert CAMPAIGN_DEFAULTS["output"] == os.path.join("traces", "runs", "fuzz")


def test_every_command_has_json_and_help() -> None:
    for name, sub in subcommands(build_parser()).items():
        strings = {s for a in sub._actions for s in a.option_strings}
        assert {"--json", "--help"} <= strings, name
