"""Scenario files: the run-length notation, loading, validation errors, variants."""

from __future__ import annotations

from pathlib import Path

import pytest

from replaykit.coach import BUILTIN, ScenarioError, load_scenario, parse_script
from replaykit.coach.rle import MAX_TICKS, ScriptSyntaxError, encode_script
from replaykit.coach.scenario import scenario_dirs
from replaykit.errors import ReplayKitError

REPO = Path(__file__).resolve().parents[2]

# REFERENCE.md section 2: the number of ticks of every driver script.
COUNTS = {
    ("stop_sign", "beginner"): 127,
    ("stop_sign", "intermediate"): 102,
    ("stop_sign", "advanced"): 102,
    ("speed_change", "beginner"): 55,
    ("speed_change", "intermediate"): 30,
    ("speed_change", "advanced"): 30,
    ("lane_change", "advanced"): 45,
    ("lane_change", "beginner"): 45,
    ("lane_change", "intermediate"): 45,
}


# ------------------------------------------------------------------------------ RLE


def test_rle_runs_groups_and_triples() -> None:
    assert parse_script("3x2 (2 1x2)x2") == [(3,), (3,), (2,), (1,), (1,), (2,), (1,), (1,)]
    assert parse_script("(2,9,14)x2 1,8,13") == [(2, 9, 14), (2, 9, 14), (1, 8, 13)]
    assert parse_script("  5 \n 6x1 ") == [(5,), (6,)]
    assert parse_script("((1 2)x2 3)x2") == [(1,), (2,), (1,), (2,), (3,)] * 2


def test_rle_stop_beginner_expands_to_the_reference_script() -> None:
    actions = parse_script(
        "3x4 2x4 3x8 2x3 1x3 2x3 1x35 (2 1x2)x5 2 1 2 1 2 1x13 2 1x4 5 6x15 1x13"
    )
    assert len(actions) == 127
    assert actions[:4] == [(3,)] * 4
    assert actions[60:66] == [(2,), (1,), (1,), (2,), (1,), (1,)]
    assert actions[98:100] == [(5,), (6,)]


@pytest.mark.parametrize(
    ("text", "column", "fragment"),
    [
        ("", 1, "empty"),
        ("3x", 3, "repeat count"),
        ("3x0", 4, "at least 1"),
        ("(1 2", 5, "unclosed"),
        ("1 2)", 4, "unmatched"),
        ("1,2", 4, "1 or 3 codes"),
        ("a", 1, "action code"),
        ("1 2x3y", 6, "space between"),
        ("()", 2, "empty group"),
        ("(1x1000)x1000", 14, "more than"),
    ],
)
def test_rle_errors_name_the_column(text: str, column: int, fragment: str) -> None:
    with pytest.raises(ScriptSyntaxError) as info:
        parse_script(text)
    assert info.value.column == column
    assert fragment in str(info.value)


def test_rle_refuses_to_expand_past_the_limit() -> None:
    with pytest.raises(ScriptSyntaxError):
        parse_script(f"((1x{MAX_TICKS})x{MAX_TICKS})x{MAX_TICKS}")


def test_rle_encode_round_trips() -> None:
    actions = parse_script("3x4 2 (1,9,14)x3 1,8,12 5")
    assert encode_script(actions) == "3x4 2 1,9,14x3 1,8,12 5"
    assert parse_script(encode_script(actions)) == actions


# -------------------------------------------------------------------------- loading


@pytest.mark.parametrize(("scenario", "driver"), sorted(COUNTS))
def test_script_counts(scenario: str, driver: str) -> None:
    assert len(load_scenario(scenario).driver(driver).actions) == COUNTS[scenario, driver]


def test_builtins_load_with_reference_constants() -> None:
    stop, speed, lane = (load_scenario(n) for n in ("stop_sign", "speed_change", "lane_change"))
    assert (stop.kind, speed.kind, lane.kind) == ("stop", "speed", "lane")
    assert [s.plant.initial_velocity for s in (stop, speed, lane)] == [10.0, 18.0, 18.0]
    for s in (stop, speed, lane):
        assert s.plant.distance == 100.0
        assert s.plant.dt == 0.1 and s.plant.period == 100_000_000
        assert s.timing.driver_delay == 500_000_000
        assert s.timing.actuation_delay == 200_000_000
        assert s.timing.warning_throttle == 1_000_000_000
        deadlines = {k: m.deadline for k, m in s.models.items()}
        assert deadlines == {
            "llama3.2-1b": 186_000_000,
            "llama3-8b": 250_000_000,
            "llama3-70b": 613_000_000,
        }
        assert s.prompt.temperature == 0.0 and s.prompt.num_predict == 30


def test_package_copies_are_identical_to_the_repository_files() -> None:
    repo_dir, package_dir = scenario_dirs()
    assert repo_dir == REPO / "scenarios"
    assert package_dir == REPO / "replaykit" / "scenarios"
    for name in BUILTIN:
        assert (repo_dir / f"{name}.toml").read_bytes() == (
            package_dir / f"{name}.toml"
        ).read_bytes(), name
    assert sorted(p.name for p in package_dir.glob("*.toml")) == sorted(
        p.name for p in repo_dir.glob("*.toml")
    )


def test_load_by_path(tmp_path: Path) -> None:
    target = tmp_path / "copy.toml"
    target.write_bytes((REPO / "scenarios" / "stop_sign.toml").read_bytes())
    assert load_scenario(target).name == "stop_sign"
    assert load_scenario(str(target)).name == "stop_sign"


def test_timeout_covers_script_delay_and_settle() -> None:
    s = load_scenario("stop_sign")
    assert s.timeout("beginner") == 127 * 100_000_000 + 500_000_000 + 1_000_000_000


# ------------------------------------------------------------------ errors and variants


def _variant(tmp_path: Path, body: str, name: str = "x.toml") -> Path:
    path = tmp_path / name
    path.write_text(body)
    return path


def _error(path: Path | str) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert isinstance(info.value, ReplayKitError)
    return message


def test_unknown_builtin_lists_the_known_ones() -> None:
    message = _error("nope")
    assert message.startswith("nope: ") and "stop_sign" in message


def test_missing_file(tmp_path: Path) -> None:
    assert "no such file" in _error(tmp_path / "absent.toml")


def test_invalid_toml(tmp_path: Path) -> None:
    assert "invalid TOML" in _error(_variant(tmp_path, "name = \n"))


@pytest.mark.parametrize(
    ("body", "key", "fragment"),
    [
        ('[drivers.novice]\nscript = "3x"\n', "drivers.novice.script", "column 3"),
        ('[drivers.novice]\nscript = "3x2"\nticks = 3\n', "drivers.novice", "2 ticks"),
        ('[drivers.novice]\nscript = "9"\n', "drivers.novice.script", "tick 0"),
        ('[drivers.novice]\nscript = "1,9,14"\n', "drivers.novice.script", "single"),
        ("[plant]\ncolour = 1\n", "plant.colour", "unknown key"),
        ('[timing]\ndriver_delay = "soon"\n', "timing.driver_delay", "not a time"),
        ("[plant]\ndt = -1\n", "plant.dt", "greater than 0"),
        ('[prompt]\nuser = "{rd.__class__}"\n', "prompt.user", "template field"),
        ('default_model = "gpt"\n', "", "default_model 'gpt'"),
        ('[[planner.commands]]\ncommand = "Fly"\n', "planner.commands.0.command", "Fly"),
        ('[[fallback]]\ntoken = "NOTIFY"\n', "fallback.0.token", "NONE"),
        ('[[fallback]]\ntoken = "WARNING"\n', "fallback.0", "needs a message"),
        ('[envelope]\nkind = "band"\nlower = 1\n', "envelope.upper", "required"),
    ],
)
def test_bad_files_name_the_key(tmp_path: Path, body: str, key: str, fragment: str) -> None:
    path = _variant(tmp_path, 'extends = "stop_sign"\n' + body)
    message = _error(path)
    assert message.startswith(f"{path.name}: " if path.parent == Path.cwd() else str(path))
    if key:
        assert f": {key}: " in message, message
    assert fragment in message, message


def test_lane_scripts_must_be_triples(tmp_path: Path) -> None:
    path = _variant(tmp_path, 'extends = "lane_change"\n[drivers.x]\nscript = "1,9,15"\n')
    assert "drivers.x.script: tick 0: steer code 15" in _error(path)


def test_a_variant_adds_a_driver_profile_without_python(tmp_path: Path) -> None:
    path = _variant(
        tmp_path,
        'extends = "stop_sign"\nname = "stop_sign_cautious"\n'
        '[drivers.cautious]\nscript = "1x20 5x30"\nticks = 50\n'
        '[timing]\nsettle = "2 s"\n',
    )
    s = load_scenario(path)
    assert s.name == "stop_sign_cautious"
    assert set(s.drivers) == {"beginner", "beginner_1b", "intermediate", "advanced", "cautious"}
    assert s.timing.driver_delay == 500_000_000  # merged from the base
    assert s.timeout("cautious") == 50 * 100_000_000 + 500_000_000 + 2_000_000_000


def test_variant_of_a_variant_and_cycles(tmp_path: Path) -> None:
    _variant(tmp_path, 'extends = "stop_sign"\n[plant]\ninitial_velocity = 9.0\n', "a.toml")
    b = _variant(tmp_path, 'extends = "a.toml"\n[plant]\ndistance = 80.0\n', "b.toml")
    s = load_scenario(b)
    assert (s.plant.initial_velocity, s.plant.distance, s.plant.dt) == (9.0, 80.0, 0.1)
    c = _variant(tmp_path, 'extends = "c.toml"\n', "c.toml")
    assert "extends: extends itself" in _error(c)
