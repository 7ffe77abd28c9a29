"""The allow-list: ProgramSpec checks, and programs declared by installed packages."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest

from replaykit import programs
from replaykit.cli.main import main
from replaykit.programs import Built, PluginError, ProgramError, ProgramSpec, UnknownProgram


def _build(config: Mapping[str, Any], live: Any) -> Built:
    raise AssertionError("not built in these tests")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"modules": ("__main__",)}, "a program defined in __main__ (a script) cannot be rebuilt"),
        ({"modules": "mypkg"}, "modules must be a tuple of module names, got 'mypkg'"),
        ({"modules": ()}, "modules must name at least one module"),
        ({"modules": ("my pkg",)}, "'my pkg' is not a module name"),
        ({"modules": ("a.class",)}, "'a.class' is not a module name"),
        ({"modules": (3,)}, "module names are non-empty strings, got 3"),
        ({"id": ""}, "a program id is a non-empty printable string"),
        ({"id": " x"}, "a program id is a non-empty printable string"),
        ({"id": "a=b"}, "a program id is a non-empty printable string"),
        ({"build": "build"}, "build must be callable"),
    ],
)
def test_misuse_of_program_spec_is_a_clear_error(kwargs: dict[str, Any], message: str) -> None:
    args = {"id": "p", "build": _build, "modules": (__name__,), **kwargs}
    with pytest.raises(ProgramError) as e:
        ProgramSpec(**args)
    assert message in str(e.value)
    assert e.value.exit_code == 2


def test_a_list_of_modules_is_kept_as_a_tuple_and_a_missing_module_is_named() -> None:
    spec = ProgramSpec("p", _build, [__name__])  # type: ignore[arg-type]
    assert spec.modules == (__name__,)
    assert len(spec.source_digest()) == 64
    gone = ProgramSpec("p", _build, ("no_such_module_anywhere",))
    with pytest.raises(
        ProgramError, match="program p: module no_such_module_anywhere has no source"
    ):
        gone.source_digest()
    with pytest.raises(ProgramError, match="register takes a ProgramSpec, got str"):
        programs.register("p")  # type: ignore[arg-type]


# A package that declares programs, made of a dist-info folder and modules on sys.path: what
# pip installs, without pip (tests/integration/test_plugin_package.py uses pip and a venv).

PLUGIN = """
from replaykit import Built, ProgramSpec, Reactor, msec


class Ping(Reactor):
    def __init__(self):
        super().__init__("main")
        self.out = self.output("out")
        self.tick = self.timer("tick", 0, msec(100))
        self.reaction(self.ping, triggers=[self.tick], effects=[self.out])

    def ping(self):
        self.out.set(self.call("pong", self.logical_time(), lambda: ("pong", msec(1))))


SPEC = ProgramSpec("fake.ping", lambda config, live: Built(Ping(), timeout=msec(300)),
                   ("fake_plugin",))
NOT_A_SPEC = "ping"
OTHER_ID = ProgramSpec("fake.other", SPEC.build, ("fake_plugin",))
"""

ENTRY_POINTS = """[replaykit.programs]
fake.ping = fake_plugin:SPEC
fake.broken = fake_plugin.missing:SPEC
fake.string = fake_plugin:NOT_A_SPEC
fake.renamed = fake_plugin:OTHER_ID
fake.twice = fake_plugin:SPEC
"""


@pytest.fixture
def plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    (tmp_path / "fake_plugin").mkdir()
    (tmp_path / "fake_plugin" / "__init__.py").write_text(PLUGIN)
    for name, extra in (("fake_plugin", ENTRY_POINTS), ("other_plugin", "")):
        info = tmp_path / f"{name}-1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
        eps = extra or "[replaykit.programs]\nfake.twice = other_plugin:SPEC\n"
        (info / "entry_points.txt").write_text(eps)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(programs, "_INSTALLED", None)
    monkeypatch.setattr(programs, "_REGISTRY", dict(programs._REGISTRY))
    yield tmp_path
    sys.modules.pop("fake_plugin", None)
    monkeypatch.setattr(programs, "_INSTALLED", None)


def test_an_installed_plugin_is_found_by_id_and_loaded_alone(plugin: Path) -> None:
    assert "fake_plugin" not in sys.modules
    assert {"fake.ping", "fake.broken", "fake.string"} <= set(programs.known())
    assert "fake_plugin" not in sys.modules  # listing ids loads nothing
    spec = programs.get("fake.ping")
    assert spec.id == "fake.ping" and spec.modules == ("fake_plugin",)
    assert "fake_plugin" in sys.modules


@pytest.mark.parametrize(
    ("program_id", "problem"),
    [
        (
            "fake.broken",
            "failed to import: ModuleNotFoundError: No module named 'fake_plugin.missing'",
        ),
        ("fake.string", "is a str, not a ProgramSpec"),
        ("fake.renamed", "names its program 'fake.other'"),
        ("fake.twice", "is declared by more than one package"),
    ],
)
def test_a_bad_plugin_is_named_with_its_package(
    plugin: Path, program_id: str, problem: str
) -> None:
    with pytest.raises(PluginError) as e:
        programs.get(program_id)
    assert str(e.value).startswith(f"program plugin {program_id!r} (package ")
    assert problem in str(e.value)
    assert "fake_plugin 1.0" in str(e.value)


def test_an_unknown_id_lists_what_is_installed(plugin: Path) -> None:
    with pytest.raises(UnknownProgram) as e:
        programs.get("os:system")
    assert "trace names program 'os:system', which is not an installed program" in str(e.value)
    assert "fake.ping" in str(e.value) and "replaykit.examples.oracle" in str(e.value)


def test_replay_programs_lists_every_plugin_and_names_the_broken_ones(
    plugin: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["programs", "--json"]) == 2
    out, err = capsys.readouterr()
    listed = {p["id"]: p for p in json.loads(out)}
    assert listed["fake.ping"]["ok"] and listed["fake.ping"]["modules"] == ["fake_plugin"]
    assert listed["fake.ping"]["where"] == "package fake_plugin 1.0, entry point fake_plugin:SPEC"
    assert not listed["fake.broken"]["ok"]
    for builtin in ("replaykit.examples.oracle", "replaykit.coach.program:build_program"):
        assert listed[builtin]["ok"] and listed[builtin]["where"].startswith("package replaykit")
    lines = err.strip().splitlines()
    assert len(lines) == 4
    assert lines[0].startswith("replay: error: program plugin 'fake.broken' (package fake_plugin")


def test_replay_programs_exits_0_when_every_plugin_loads(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["programs"]) == 0
    out = capsys.readouterr().out
    assert "replaykit.examples.oracle" in out and "replaykit.calibrate" in out


def test_verify_of_a_trace_of_a_broken_plugin_says_so(
    plugin: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from replaykit.trace.recording import record

    path = str(tmp_path / "ping.mcap")
    record("fake.ping", {}, path)
    assert main(["verify", path]) == 0
    capsys.readouterr()
    # The same trace, once the package that declares its program is broken.
    (plugin / "fake_plugin" / "__init__.py").write_text("raise ImportError('half-installed')\n")
    sys.modules.pop("fake_plugin", None)
    programs._REGISTRY.pop("fake.ping")
    assert main(["verify", path]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "replay: error: program plugin 'fake.ping' (package fake_plugin 1.0, entry point "
        "fake_plugin:SPEC) failed to import: ImportError: half-installed"
    ]
