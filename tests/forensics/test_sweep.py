"""replay sweep: the recorded point is evaluated, every change is bisected, intervals whose
ends agree are reported as unexplored, and the runs on either side of a change are saved."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from replaykit.cli.main import build_parser, main
from replaykit.replay.diff import diff
from replaykit.replay.verify import verify
from replaykit.replay.whatif import DEFAULT_REUSE, sweep
from replaykit.trace.reader import read_trace
from replaykit.trace.recording import RunResult

ROOT = Path(__file__).resolve().parents[2]
#: A saved fuzz failure: the car runs the sign at the recorded latencies, but stops when
#: every latency is 10 % shorter or longer (the NONE| replies land elsewhere).
NON_MONOTONE = ROOT / "traces" / "regressions" / "stop_sign-safety-seed0-run26.mcap"
STOPS, RUNS = "stops before the sign", "does not stop before the sign"


def test_critical_latency_scale(stop_trace: RunResult, tmp_path: Path) -> None:
    res = sweep(
        read_trace(stop_trace.path),
        "latency-scale",
        1.0,
        2.0,
        tolerance=0.01,
        save_dir=str(tmp_path),
    )
    assert res.critical is not None
    lo, hi = res.critical
    assert 1.0 <= lo < hi <= 2.0 and hi - lo <= 0.01
    (c,) = res.crossings
    assert (c.below.verdict, c.above.verdict) == (STOPS, RUNS)
    assert res.points[0].recorded and res.points[0].value == 1.0
    assert len(res.saved) == 2
    for path in res.saved:
        assert verify(path).identical
    a, b = (read_trace(p) for p in res.saved)
    assert c.first_divergence == diff(a, b).first_output is not None


def test_the_recorded_point_is_evaluated_and_both_changes_found(tmp_path: Path) -> None:
    trace = read_trace(str(NON_MONOTONE))
    res = sweep(trace, "latency-scale", 0.5, 1.5, tolerance=0.01, save_dir=str(tmp_path))
    recorded = [p for p in res.points if p.recorded]
    assert [(p.value, p.verdict) for p in recorded] == [(1.0, RUNS)]
    # Comparing the ends alone (both stop) would have said "no change".
    ends = [p.verdict for p in res.points if p.value in (0.5, 1.5)]
    assert ends == [STOPS, STOPS]
    assert [(c.below.verdict, c.above.verdict) for c in res.crossings] == [
        (STOPS, RUNS),
        (RUNS, STOPS),
    ]
    (a, b), (c, d) = ((x.below.value, x.above.value) for x in res.crossings)
    assert 0.5 <= a < b <= 1.0 <= c < d <= 1.5 and b - a <= 0.01 and d - c <= 0.01
    assert res.unexplored == []
    assert len(res.saved) == 4 and all(verify(p).identical for p in res.saved)


def test_an_interval_with_equal_ends_is_reported_unexplored(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sw"
    args = ["sweep", str(NON_MONOTONE), "--latency-scale", "1.1..1.4", "-o", str(out)]
    assert main(args) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "between 1.1x and 1.4x: stops before the sign at both ends; unexplored inside" in text
    assert "no change of outcome found between 1.1x and 1.4x" in text
    assert main([*args, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["unexplored"] == [[1.1, 1.4]] and data["crossings"] == []
    assert data["recorded"] == 1.0 and not any(p["recorded"] for p in data["points"])


def test_whatif_and_sweep_share_one_reuse_default_and_print_it(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    defaults = {
        name: sub.choices[name].get_default("reuse")  # type: ignore[union-attr]
        for name in ("whatif", "sweep")
    }
    assert defaults == {"whatif": DEFAULT_REUSE, "sweep": DEFAULT_REUSE}
    line = f"answers reused by {DEFAULT_REUSE} (the default)"
    out = str(tmp_path / "w.mcap")
    assert main(["whatif", stop_trace.path, "--set", "latency-scale=1.3", "-o", out]) == 0
    whatif_text = " ".join(capsys.readouterr().out.split())
    assert line in whatif_text
    assert main(["sweep", stop_trace.path, "--latency-scale", "1..2", "-o", str(tmp_path)]) == 0
    sweep_text = " ".join(capsys.readouterr().out.split())
    assert line in sweep_text
    # One answer to "would the car still stop if the LLM were 30 % slower?": the what-if
    # at 1.3 and the sweep's critical scale agree.
    res = sweep(read_trace(stop_trace.path), "latency-scale", 1.0, 2.0, tolerance=0.01)
    assert res.critical is not None and res.critical[1] <= 1.3
    assert "outcome unchanged" not in whatif_text and "stop_offset" in whatif_text


def test_cli_json(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(["sweep", stop_trace.path, "--latency-scale", "1..2", "-o", str(tmp_path), "--json"])
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert data["parameter"] == "latency-scale" and data["reuse"] == DEFAULT_REUSE
    assert data["critical"][0] < data["critical"][1]
    assert len(data["saved"]) == 2


def test_default_outputs_go_to_traces_runs_never_beside_the_input(
    stop_trace: RunResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    folder = os.path.dirname(stop_trace.path)
    before = sorted(os.listdir(folder))
    assert main(["sweep", stop_trace.path, "--latency-scale", "1..2"]) == 0
    assert main(["whatif", stop_trace.path, "--set", "latency-scale=2"]) == 0
    assert sorted(os.listdir(folder)) == before
    runs = tmp_path / "traces" / "runs"
    assert (runs / "stop-whatif.mcap").is_file()
    assert len(list((runs / "stop-sweep").glob("*.mcap"))) == 2


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--latency-scale", "2..1", "the range must go upwards"),
        ("--latency-scale", "0..2", "finite and positive"),
        ("--latency-scale", "1..inf", "finite and positive"),
        ("--deadline", "300..400ms", "has no unit"),
        ("--deadline", "2.4x..3s", "unknown time unit"),
        ("--deadline", "1ms..1e400ms", "beyond the largest time"),
    ],
)
def test_bad_ranges_exit_2(
    stop_trace: RunResult, option: str, value: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sweep", stop_trace.path, option, value]) == 2
    assert message in capsys.readouterr().err


def test_an_unwritable_save_folder_exits_2(
    stop_trace: RunResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    args = ["sweep", stop_trace.path, "--latency-scale", "1..2", "-o", str(blocker / "d")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot create -o folder" in err[0]
