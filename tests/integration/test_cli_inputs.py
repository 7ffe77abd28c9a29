"""Every command exits 0/1/2 on bad input, with one line: time options, output paths,
options that would be ignored, manifests the program rejects, scenarios named by path."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from replaykit.cli.main import main
from tests.support.mcaptools import rewrite

ROOT = Path(__file__).resolve().parents[2]
BAD_TIMES = ("2.4x", "inf s", "1e400ms", "300", "nan ms", "-5 ms")


@pytest.fixture(scope="module")
def stop(tmp_path_factory: pytest.TempPathFactory) -> str:
    path = tmp_path_factory.mktemp("inputs") / "stop.mcap"
    assert main(["run", "stop_sign", "--llm", "policy", "-o", str(path), "--json"]) == 0
    return str(path)


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The one ``replay: error:`` line of the last command (argparse also prints usage)."""
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("replay:")]
    assert len(err) == 1, err
    assert "Traceback" not in err[0] and "internal error" not in err[0]
    return err[0]


# --------------------------------------------------------------------------- times

TIME_OPTIONS: list[Callable[[str, str], list[str]]] = [
    lambda t, v: ["run", "stop_sign", "--llm", "policy", "--deadline", v],
    lambda t, v: ["fuzz", "stop_sign", "--runs", "1", "--deadline", v],
    lambda t, v: ["fuzz", "stop_sign", "--runs", "1", "--time-budget", v],
    lambda t, v: ["explain", t, "--tag", v],
    lambda t, v: ["timeline", t, "--around", v],
    lambda t, v: ["sweep", t, "--deadline", f"{v}..2s"],
    lambda t, v: ["sweep", t, "--deadline", f"100ms..{v}"],
    lambda t, v: ["sweep", t, "--deadline", "100ms..2s", "--tolerance", v],
    lambda t, v: ["whatif", t, "--set", f"deadline={v}"],
    lambda t, v: ["whatif", t, "--set", f"latency@0.5s={v}"],
    lambda t, v: ["whatif", t, "--set", f"latency@{v}=10ms"],
]


@pytest.mark.parametrize("value", BAD_TIMES)
@pytest.mark.parametrize("option", range(len(TIME_OPTIONS)))
def test_every_time_option_refuses_what_is_not_an_lf_time(
    stop: str, option: int, value: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = TIME_OPTIONS[option](stop, value)
    if args[0] == "whatif":
        args += ["-o", str(tmp_path / "w.mcap")]
    if args[0] == "run":
        args += ["-o", str(tmp_path / "r.mcap")]
    assert main(args) == 2
    line = _one_line(capsys)
    assert any(
        m in line
        for m in ("no unit", "unknown time unit", "not a time", "beyond the largest", "must be")
    ), line
    assert list(tmp_path.iterdir()) == []


def test_every_lf_unit_works_on_the_command_line(
    stop: str, capsys: pytest.CaptureFixture[str]
) -> None:
    for text in ("800 msec", "0.8 sec", "800000 usecs", "0.8 seconds", "800ms"):
        assert main(["explain", stop, "--tag", text, "--json"]) == 0
        data = json.loads(capsys.readouterr().out)
        assert {m["tag"][0] for m in data["misses"]} <= {800_000_000}


# ------------------------------------------------------------------------- outputs


@pytest.fixture
def blocked(tmp_path: Path) -> Path:
    """A path under a regular file: nobody (root included) can create it."""
    f = tmp_path / "a-file"
    f.write_text("")
    return f / "out"


def test_unwritable_outputs_exit_2(
    stop: str, blocked: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cut = tmp_path / "cut.mcap"
    data = Path(stop).read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    commands = [
        ["run", "stop_sign", "--llm", "policy", "-o", f"{blocked}.mcap"],
        ["run", "oracle", "-o", f"{blocked}.mcap"],
        ["plot", stop, "-o", f"{blocked}.png"],
        ["recover", str(cut), "-o", f"{blocked}.mcap"],
        ["whatif", stop, "--set", "deadline=300ms", "-o", f"{blocked}.mcap"],
        ["sweep", stop, "--latency-scale", "1..2", "-o", str(blocked)],
        ["fuzz", "stop_sign", "--runs", "2", "-o", str(blocked)],
        ["calibrate", "--llm", "policy", "--runs", "3", "-o", f"{blocked}.mcap"],
        ["shrink", stop, "--property", "safety", "-o", f"{blocked}.mcap"],
    ]
    for args in commands:
        assert main(args) == 2, args
        assert "cannot" in _one_line(capsys), args


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-o", "fig.xyz"], "unknown image format 'xyz'"),
        (["--dpi", "0"], "out of range (10..600)"),
        (["--dpi", "100000"], "out of range (10..600)"),
        (["--dpi", "many"], "is not an integer"),
    ],
)
def test_plot_refuses_bad_formats_and_resolutions(
    stop: str, args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = ["-o", str(tmp_path / "fig.png")] if "-o" not in args else []
    args = [a.replace("fig.xyz", str(tmp_path / "fig.xyz")) for a in args]
    assert main(["plot", stop, *out, *args]) == 2
    assert message in _one_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_fuzz_refuses_a_ray_address_nothing_answers_at(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fuzz", "stop_sign", "--runs", "2", "--ray", "127.0.0.1:1"]) == 2
    line = _one_line(capsys)
    assert "--ray 127.0.0.1:1: no Ray cluster answers there" in line
    assert main(["fuzz", "stop_sign", "--runs", "2", "--ray", "nonsense"]) == 2
    assert "expected host:port" in _one_line(capsys)


# ------------------------------------------------------------- ignored options


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "stop_sign", "--llm", "policy", "--ticks", "5"], "--ticks applies to the oracle"),
        (
            ["run", "stop_sign", "--llm", "policy", "--grammar"],
            "--grammar applies to --llm embedded",
        ),
        (
            ["run", "stop_sign", "--llm", "policy", "--host", "h:1"],
            "--host applies to --llm ollama",
        ),
        (["run", "oracle", "--driver", "expert"], "--driver does not apply to the oracle"),
        (["run", "oracle", "--llm", "policy"], "--llm does not apply to the oracle"),
        (["calibrate", "--llm", "policy", "--host", "h:1"], "--host applies to --llm ollama"),
        (["calibrate", "--llm", "policy", "--grammar"], "--grammar applies to --llm embedded"),
        (["fuzz", "stop_sign", "--runs", "-1"], "out of range"),
        (["fuzz", "stop_sign", "--shrink-limit", "-1"], "out of range"),
        (["fuzz", "stop_sign", "--workers", "0"], "out of range"),
    ],
)
def test_options_that_would_be_ignored_are_refused(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(args) == 2
    assert message in _one_line(capsys)


def test_timeline_refuses_a_negative_window(stop: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["timeline", stop, "--around", "1s", "--window", "-1"]) == 2
    assert "out of range" in _one_line(capsys)


def test_reproduce_refuses_a_scenario_and_campaign_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    save = tmp_path / "fz"
    assert main(["fuzz", "stop_sign", "--runs", "4", "-o", str(save), "--json"]) == 1
    capsys.readouterr()
    (saved,) = sorted(save.glob("*liveness*.mcap"))
    assert main(["fuzz", "speed_change", "--reproduce", str(saved)]) == 2
    assert "SCENARIO does not apply with --reproduce" in _one_line(capsys)
    assert main(["fuzz", "--reproduce", str(saved), "--seed", "3"]) == 2
    assert "--seed does not apply with --reproduce" in _one_line(capsys)
    assert main(["fuzz", "--reproduce", str(saved)]) == 1


def test_an_unshrunk_failure_is_a_failure(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["fuzz", "stop_sign", "--runs", "4", "--shrink-limit", "0", "--property", "liveness"]
    assert main([*args, "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["counts"]["liveness"] == data["failing_runs"] > 0
    (f,) = data["failures"]
    assert f["shrunk"] is False and f["trace"] is None and f["message"]
    assert f["runs_failing"] == [i for i in range(4) if i in f["runs_failing"]]
    assert main(args) == 1
    text = " ".join(capsys.readouterr().out.split())
    assert f"{data['failing_runs']} failing" in text and "not shrunk" in text
    assert "held" not in text.split("liveness", 1)[1].split("│")[3]


def test_shrink_exits_0_when_the_property_holds(
    stop: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "min.mcap"
    assert main(["shrink", stop, "--property", "throttle", "-o", str(out)]) == 0
    assert "holds on this trace; nothing written" in " ".join(capsys.readouterr().out.split())
    assert not out.exists()


# ------------------------------------------------------------ manifests and scenarios


def _with_config(src: str, dst: Path, change: Callable[[dict[str, Any]], None]) -> str:
    def meta(name: str, md: dict[str, str]) -> dict[str, str]:
        if name != "replaykit.manifest":
            return md
        manifest = json.loads(md["manifest"])
        change(manifest["config"])
        return {"manifest": json.dumps(manifest, sort_keys=True, separators=(",", ":"))}

    rewrite(src, str(dst), meta=meta)
    return str(dst)


def _bad_plant(cfg: dict[str, Any]) -> None:
    cfg["scenario"]["plant"]["dt"] = "fast"


def _bad_driver(cfg: dict[str, Any]) -> None:
    cfg["driver"] = "nobody"


@pytest.mark.parametrize("change", [_bad_plant, _bad_driver])
def test_a_config_the_builder_rejects_is_exit_2_everywhere(
    stop: str,
    change: Callable[[dict[str, Any]], None],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    bad = _with_config(stop, tmp_path / "bad.mcap", change)
    commands = [
        ["verify", bad],
        ["explain", bad],
        ["timeline", bad, "--around", "1s"],
        ["whatif", bad, "--set", "deadline=300ms", "-o", str(tmp_path / "w.mcap")],
        ["whatif", bad, "--set", "latency-scale=2", "-o", str(tmp_path / "w2.mcap")],
        ["sweep", bad, "--latency-scale", "1..2", "-o", str(tmp_path / "s")],
        ["sweep", bad, "--deadline", "100ms..1s", "-o", str(tmp_path / "s")],
        ["plot", bad, "-o", str(tmp_path / "p.png")],
        ["shrink", bad, "--property", "safety", "-o", str(tmp_path / "m.mcap")],
    ]
    for args in commands:
        assert main(args) == 2, args
        line = _one_line(capsys)
        assert "bad.mcap" in line, (args, line)
        assert "is not the driving coach" not in line


AUDIT = textwrap.dedent(
    """
    import sys
    secret = sys.argv[2]
    opened = []
    def hook(event, args):
        if event == "open" and args and str(args[0]).endswith(secret):
            opened.append(str(args[0]))
    sys.addaudithook(hook)
    from replaykit.cli.main import main
    code = main(sys.argv[3:])
    print("OPENED" if opened else "CLEAN", code)
    """
)


@pytest.mark.parametrize("command", ["verify", "explain", "plot", "info-then-verify"])
def test_a_scenario_named_by_path_is_refused_and_never_opened(
    stop: str, command: str, tmp_path: Path
) -> None:
    scenario = tmp_path / "planted-scenario.toml"
    scenario.write_text((ROOT / "scenarios" / "stop_sign.toml").read_text())
    bad = _with_config(
        stop, tmp_path / "path.mcap", lambda cfg: cfg.__setitem__("scenario", str(scenario))
    )
    args = {
        "verify": ["verify", bad],
        "explain": ["explain", bad],
        "plot": ["plot", bad, "-o", str(tmp_path / "p.png")],
        "info-then-verify": ["verify", "--json", bad],
    }[command]
    r = subprocess.run(
        [sys.executable, "-c", AUDIT, "x", scenario.name, *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.stdout.split()[-2:] == ["CLEAN", "2"], r.stdout + r.stderr
    assert "is neither a table nor a built-in scenario" in r.stdout + r.stderr


def test_a_calibration_trace_naming_a_path_is_refused_too(tmp_path: Path) -> None:
    cal = tmp_path / "cal.mcap"
    assert main(["calibrate", "--llm", "policy", "--runs", "5", "-o", str(cal), "--json"]) == 0
    scenario = tmp_path / "planted-cal.toml"
    scenario.write_text((ROOT / "scenarios" / "stop_sign.toml").read_text())
    bad = _with_config(
        str(cal), tmp_path / "calpath.mcap", lambda cfg: cfg.__setitem__("scenario", str(scenario))
    )
    r = subprocess.run(
        [sys.executable, "-c", AUDIT, "x", scenario.name, "verify", bad],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.stdout.split()[-2:] == ["CLEAN", "2"], r.stdout + r.stderr


def test_fuzz_saves_outside_any_corpus_by_default(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["fuzz", "stop_sign", "--runs", "2", "--property", "liveness", "--json"]) == 1
    (f,) = json.loads(capsys.readouterr().out)["failures"]
    assert Path(f["trace"]).parent == Path("traces", "runs", "fuzz")


# ------------------------------------------------------------------ run summary


def test_the_run_summary_counts_failed_llm_calls(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import socket

    with socket.socket() as s:  # a port nobody listens on: every call is refused
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "refused.mcap"
    args = ["run", "stop_sign", "--llm", "ollama", "--host", f"127.0.0.1:{port}"]
    assert main([*args, "-o", str(out), "--json"]) == 0
    outcome = json.loads(capsys.readouterr().out)["outcome"]
    assert outcome["llm_errors"] == outcome["llm_calls"] > 0
    assert "Connection refused" in outcome["llm_error"]
    assert outcome["latency_median_ms"] is None  # no call answered: no latency to report
    assert main([*args, "-o", str(tmp_path / "again.mcap")]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"{outcome['llm_calls']}, {outcome['llm_errors']} failed" in text
    assert "no call answered" in text
    assert "executions of the LLM reaction" in text


def test_a_config_that_never_ends_is_refused_not_run_for_ever(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Found by the corruption campaign: an oracle trace whose manifest asks for 10^29 ticks.
    # A replay runs out of journal at once; a counterfactual run has a fill model that
    # would answer for ever. (Such a manifest no longer verifies, so the commands refuse it
    # first; the bound holds for any config a counterfactual run is given.)
    from replaykit.replay.counterfactual import EndlessRun
    from replaykit.replay.whatif import run_counterfactual
    from replaykit.trace.reader import read_trace

    oracle = tmp_path / "oracle.mcap"
    assert main(["run", "oracle", "-o", str(oracle), "--json"]) == 0
    capsys.readouterr()
    trace = read_trace(str(oracle))
    endless = {**trace.manifest.config, "ticks": 10**29}
    with pytest.raises(EndlessRun, match=r"did not end within 21\.6 s of logical time \(4x"):
        run_counterfactual(trace, [], endless, [], "position")
    assert EndlessRun("x").exit_code == 2
    bad = _with_config(str(oracle), tmp_path / "endless.mcap", lambda c: c.update(ticks=10**29))
    for args in (
        ["whatif", bad, "--set", "latency-scale=1.5", "-o", str(tmp_path / "w.mcap")],
        ["sweep", bad, "--latency-scale", "0.5..2", "-o", str(tmp_path / "s")],
    ):
        assert main(args) in (1, 2), args
        _one_line(capsys)
    assert not (tmp_path / "w.mcap").exists()
