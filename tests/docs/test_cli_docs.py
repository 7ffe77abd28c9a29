"""docs/cli.md documents every command, option and exit code, exactly as the parser has them."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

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
