"""Run docs/tutorial.md's commands exactly as written."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def commands() -> list[tuple[str, int]]:
    text = (ROOT / "docs" / "tutorial.md").read_text()
    out = []
    for block in re.findall(r"```console\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            if line.startswith("$ "):
                cmd, _, comment = line[2:].partition("  # ")
                m = re.search(r"exits (\d+)", comment)
                out.append((cmd.strip(), int(m.group(1)) if m else 0))
    return out


def test_tutorial_commands_run_as_written(tmp_path: Path) -> None:
    (tmp_path / "tools").symlink_to(ROOT / "tools")
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    # `replay` and `python` are the ones of the interpreter running the tests, whatever
    # the caller's PATH says (a fresh virtualenv need not be activated).
    bin_dir = str(Path(sys.executable).parent)
    path = os.pathsep.join([bin_dir, os.environ.get("PATH", "")])
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = path
    assert (Path(bin_dir) / "replay").exists(), "replaykit's console script is not installed"
    cmds = commands()
    assert len(cmds) >= 20
    for cmd, expected in cmds:
        if cmd.startswith("python "):  # the interpreter running the tests
            cmd = shlex.quote(sys.executable) + cmd[len("python") :]
        r = subprocess.run(
            cmd, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
        )
        assert r.returncode == expected, f"{cmd}\n{r.stdout}\n{r.stderr}"
        if expected:
            assert "Traceback" not in r.stderr
