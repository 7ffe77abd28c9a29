"""A program plugin installed by pip into a virtualenv: the CLI and the pytest plugin use it.

A throwaway package declares a program in the ``replaykit.programs`` entry-point group (and
a second entry whose module is missing). pip installs it into a fresh venv that sees this
environment's replaykit through a ``.pth`` file. In that venv, a trace of the program is
recorded, ``replay programs`` lists both entries and names the broken one, ``replay verify``
proves the trace, and pytest collects it (and a tampered copy) as regression tests. Outside
the venv, where the package is not installed, the same trace names an unknown program.
"""

from __future__ import annotations

import json
import site
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from replaykit.cli.main import main
from tests.support.mcaptools import rewrite

PYPROJECT = """\
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "thermo-plugin"
version = "0.3"

[project.entry-points."replaykit.programs"]
"thermo" = "thermo_plugin:SPEC"
"thermo.broken" = "thermo_plugin.missing:SPEC"
"""

PROGRAM = '''\
"""A thermostat: one call a tick to a heater that answers after 2 ms."""

from replaykit import Built, ProgramSpec, Reactor, msec


class Thermo(Reactor):
    def __init__(self, ticks):
        super().__init__("main")
        self.ticks = ticks
        self.temperature = 18.0
        self.out = self.output("temperature")
        self.tick = self.timer("tick", 0, msec(100))
        self.reaction(self.step, triggers=[self.tick], effects=[self.out])

    def step(self):
        heat = self.call("heater", self.temperature, lambda: (self.temperature < 20, msec(2)))
        self.temperature += 0.5 if heat else -0.25
        self.out.set(self.temperature)


def build(config, live):
    return Built(Thermo(config["ticks"]), timeout=msec(100) * config["ticks"])


SPEC = ProgramSpec("thermo", build, ("thermo_plugin",))
'''


def _venv(tmp_path: Path) -> Path:
    """A venv with the plugin installed by pip, seeing this environment's packages."""
    pkg = tmp_path / "pkg"
    (pkg / "thermo_plugin").mkdir(parents=True)
    (pkg / "pyproject.toml").write_text(PYPROJECT)
    (pkg / "thermo_plugin" / "__init__.py").write_text(PROGRAM)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    # replaykit, pip and pytest come from this environment (its .pth files included, so an
    # editable replaykit works too); the plugin is the venv's own.
    dirs = [*site.getsitepackages(), site.getusersitepackages()]
    outer = [p for p in dirs if Path(p).is_dir()]
    lines = [f"import site; site.addsitedir({p!r})" for p in outer]
    (Path(purelib) / "outer.pth").write_text("\n".join(lines) + "\n")
    r = subprocess.run(
        [str(python), "-m", "pip", "install", "--quiet", "--no-deps", str(pkg)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert (Path(purelib) / "thermo_plugin" / "__init__.py").is_file()
    return python


def _in(python: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(python), *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


def test_an_installed_plugin_is_verified_by_the_cli_and_the_pytest_plugin(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    python = _venv(tmp_path)
    work = tmp_path / "work"
    (work / "corpus").mkdir(parents=True)
    record = textwrap.dedent(
        """
        import replaykit as rk
        run = rk.record("thermo", {"ticks": 20}, "corpus/thermo.mcap")
        print(run.summary.tags, run.manifest.program.id)
        """
    )
    r = _in(python, work, "-c", record)
    assert r.returncode == 0 and r.stdout.split() == ["21", "thermo"], r.stdout + r.stderr

    cli = ("-m", "replaykit.cli.main")
    r = _in(python, work, *cli, "programs", "--json")
    listed = {p["id"]: p for p in json.loads(r.stdout)}
    assert r.returncode == 2
    assert listed["thermo"]["ok"] and listed["thermo"]["modules"] == ["thermo_plugin"]
    assert listed["thermo"]["where"] == "package thermo-plugin 0.3, entry point thermo_plugin:SPEC"
    assert not listed["thermo.broken"]["ok"]
    assert r.stderr.strip().splitlines() == [
        "replay: error: program plugin 'thermo.broken' (package thermo-plugin 0.3, entry point "
        "thermo_plugin.missing:SPEC) failed to import: ModuleNotFoundError: No module named "
        "'thermo_plugin.missing'"
    ]

    r = _in(python, work, *cli, "verify", "corpus/thermo.mcap")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "identical: 21 tags" in r.stdout

    def warmer(topic: str, msg: dict) -> dict:
        if topic == "/port/main.temperature" and msg["time"] == 500_000_000:
            return {**msg, "value": msg["value"] + 1}
        return msg

    assert rewrite(str(work / "corpus/thermo.mcap"), str(work / "corpus/bad.mcap"), warmer) == 1
    r = _in(
        python, work, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir", ".", "corpus"
    )
    assert r.returncode == 1, r.stdout + r.stderr
    assert "1 failed, 1 passed" in r.stdout
    assert "bad.mcap: diverges at tag (500000000, 0)" in r.stdout

    # Where the package is not installed, its traces name an unknown program.
    assert main(["verify", str(work / "corpus/thermo.mcap")]) == 2
    err = capsys.readouterr().err
    assert "trace names program 'thermo', which is not an installed program" in err
