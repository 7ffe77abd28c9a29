"""docs/api.md: its program runs as written, and its reference is ``replaykit.__all__``."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import replaykit

ROOT = Path(__file__).resolve().parents[2]
API = ROOT / "docs" / "api.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", API.read_text(), flags=re.S)


def test_the_pages_code_runs_as_written(tmp_path: Path) -> None:
    blocks = _blocks()
    assert blocks[0].startswith("# thermostat.py\n") and len(blocks) >= 7
    (tmp_path / "thermostat.py").write_text(blocks[0])
    (tmp_path / "page.py").write_text("\n\n".join(blocks[1:]))
    # A fresh interpreter in a fresh folder, as a reader would run it (and the advisor's
    # HTTP server and the in-process registration end with it).
    r = subprocess.run(
        [sys.executable, "page.py"], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.splitlines()[0] == "61 tags, 2 deadline misses"
    assert re.fullmatch(
        r"call advisor took 1\d\d(\.\d+)? ms -> \[\('main.controller.heat', False\)\]",
        r.stdout.splitlines()[1],
    ), r.stdout
    for name in ("thermostat", "tampered", "prompt", "scripted"):
        assert (tmp_path / f"{name}.mcap").is_file()


def _reference() -> list[str]:
    text = API.read_text()
    table = text[text.index("| for | names |") :]
    table = table[: table.index("\n\n")]
    return [n for row in table.splitlines()[2:] for n in re.findall(r"`([A-Za-z_]+)`", row)]


def test_the_reference_lists_exactly_all() -> None:
    names = _reference()
    assert len(names) == len(set(names)), "a name is listed twice"
    assert sorted(names) == sorted(replaykit.__all__)
    assert len(replaykit.__all__) == len(set(replaykit.__all__))


def test_every_public_name_resolves_and_is_documented() -> None:
    for name in replaykit.__all__:
        value = getattr(replaykit, name)
        if inspect.isclass(value) or inspect.isfunction(value):
            assert inspect.getdoc(value), f"{name} has no docstring"
    assert callable(replaykit.replay) and replaykit.replay.__module__ == "replaykit.replay.session"
    assert set(dir(replaykit)) >= set(replaykit.__all__)


def test_importing_replaykit_loads_nothing_heavy() -> None:
    code = textwrap.dedent(
        """
        import sys
        import replaykit
        heavy = [m for m in ("mcap", "pydantic", "rich", "replaykit.replay.session",
                             "replaykit.reactor") if m in sys.modules]
        print(heavy)
        replaykit.verify
        print("replaykit.replay.session" in sys.modules, replaykit.replay.__name__)
        """
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.splitlines() == ["[]", "True replay"], r.stdout + r.stderr
