"""``replay plot``: the figure's artists match what the trace holds."""

from __future__ import annotations

import builtins
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from matplotlib.lines import Line2D

from replaykit.cli.main import main
from replaykit.trace.reader import read_trace
from replaykit.viz import PlotExtraMissing, plot_trace, require_matplotlib
from replaykit.viz.figure import GREEN, ORANGE, RED
from replaykit.viz.series import ACTUATION, INSTRUCTION

SCENARIOS = ("stop_sign", "speed_change", "lane_change")


def _lines(ax: Any, gid: str) -> list[Line2D]:
    return [line for line in ax.get_lines() if line.get_gid() == gid]


def _size(line: Line2D) -> int:
    return int(np.asarray(line.get_xdata()).size)


def _points(ax: Any, gid: str) -> int:
    return sum(_size(line) for line in _lines(ax, gid))


def _counts(path: Path) -> dict[str, int]:
    """Instructions, actuations and misses, counted straight from the trace's records."""
    t = read_trace(str(path))
    return {
        "instructions": sum(p.record.port == INSTRUCTION for p in t.ports),
        "actuations": sum(p.record.port == ACTUATION for p in t.ports),
        "start": sum(d.where == "start" for d in t.deadlines),
        "check": sum(d.where == "check" for d in t.deadlines),
    }


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_markers_match_trace(scenario: str, coach_trace: Callable[[str], Path]) -> None:
    path = coach_trace(scenario)
    fig, series = plot_trace(str(path))
    want = _counts(path)
    assert want["instructions"] and want["start"] + want["check"]
    ax_d, ax_t, ax_l = fig.axes[:3]
    for ax in (ax_d, ax_t):
        assert _points(ax, "instructions") == want["instructions"]
        assert _points(ax, "actuations") == want["actuations"]
        assert _points(ax, "misses-start") == want["start"]
        assert _points(ax, "misses-check") == want["check"]
        # The markers are what the paper uses: green and orange triangles, red crosses.
        for gid, colour, markers in (
            ("instructions", GREEN, "^"),
            ("actuations", ORANGE, "v"),
            ("misses-start", RED, "x"),
            ("misses-check", RED, "+"),
        ):
            for line in _lines(ax, gid):
                assert line.get_color() == colour and str(line.get_marker()) in markers
        # Every green/orange/red marker on the panel is one of those series.
        coloured = sum(
            _size(line) for line in ax.get_lines() if line.get_color() in (GREEN, ORANGE, RED)
        )
        assert coloured == sum(want.values())
    assert _points(ax_l, "lag-misses-start") == want["start"]
    assert _points(ax_l, "lag-misses-check") == want["check"]
    # The latency panel has one bar per LLM call, and percentiles in its title.
    latency_bars = [c for c in ax_l.containers if str(c.get_label()).startswith("LLM latency")]
    assert len(latency_bars) == 1 and len(latency_bars[0]) == len(series.calls)
    title = ax_l.get_title(loc="left")
    assert "p50" in title and "p99" in title and "slack" in title


def test_misses_carry_their_cause(coach_trace: Callable[[str], Path]) -> None:
    _, series = plot_trace(str(coach_trace("stop_sign")))
    assert {m.where for m in series.misses} == {"start", "check"}
    assert all(m.label for m in series.misses)
    cascaded = [m for m in series.misses if m.origin is not None]
    assert cascaded and all("cascade" in m.label for m in cascaded)
    # each cascade is one call's: the misses it contributed most to, the longest first
    assert series.cascades and {m.origin[0] / 1e9 for m in cascaded if m.origin} <= {
        c.origin_t for c in series.cascades
    }
    lengths = [c.length for c in series.cascades]
    assert lengths == sorted(lengths, reverse=True)


def test_series_geometry(coach_trace: Callable[[str], Path]) -> None:
    _, series = plot_trace(str(coach_trace("stop_sign")))
    first, *rest = series.samples
    assert (first.t, first.travelled, first.v) == (0.0, 0.0, 10.0)
    # Distance travelled integrates v·dt; before the sign it is what the road says is left.
    travelled = 0.0
    for s in rest:
        travelled += s.v * 0.1
        assert s.travelled == pytest.approx(travelled)
        assert s.travelled == pytest.approx(series.distance - s.remaining)
    # Actuations are placed where the command reaches the car: 200 ms after it was sent.
    assert series.actuations
    for a in series.actuations:
        assert a.t == pytest.approx(a.sent_t + 0.2)


def test_lane_change_band_steer_and_head(coach_trace: Callable[[str], Path]) -> None:
    path = coach_trace("lane_change")
    fig, series = plot_trace(str(path))
    assert series.band(50.0) == (17.0, 20.0)  # the paper's 18.5 +- 1.5 m/s
    assert series.steer_changes
    for ax in fig.axes[:2]:
        strip = [c for c in ax.collections if c.get_gid() == "steer"]
        assert len(strip) == len(series.steer_positions) == len(series.steer_changes) + 1
        heads = [c for c in ax.collections if c.get_gid() == "head"]
        assert len(heads) == len(series.head_positions)
        labels = [t.get_text() for t in ax.get_yticklabels()]
        assert "head" in labels and "steer" in labels
    # The head strip is the trace's head port: every change, in order ("check right").
    t = read_trace(str(path))
    values = [str(p.record.value) for p in t.ports if p.record.port == "main.car.head_pos"]
    changes = [v for i, v in enumerate(values) if i == 0 or v != values[i - 1]]
    assert [m.label for m in series.head_positions] == changes and "Right" in changes


def test_a_sign_overrun_is_drawn_past_the_sign(tmp_path: Path) -> None:
    from replaykit.fuzz.campaign import check
    from replaykit.fuzz.case import Answer, FuzzCase
    from replaykit.fuzz.target import coach_target, save_run

    # Every call answers NONE on time: the coach never brakes and the car runs the sign.
    case = FuzzCase(tuple(Answer(150_000_000, "text", "NONE|") for _ in range(140)), 150_000_000)
    target = coach_target("stop_sign", "beginner")
    run, _ = check(target, case, ())
    path = tmp_path / "overrun.mcap"
    save_run(run, str(path), {"property": "", "case": case.to_json()})
    fig, series = plot_trace(str(path))
    assert series.offset < -10.0
    last = series.samples[-1]
    assert last.remaining == 0.0  # the road's distance left stops at the sign...
    assert last.travelled == pytest.approx(series.distance - series.offset)  # ...travel goes on
    ax_d = fig.axes[0]
    (velocity,) = _lines(ax_d, "velocity")
    assert max(velocity.get_xdata()) == pytest.approx(series.distance - series.offset)
    assert ax_d.get_xlim()[1] > series.distance - series.offset
    (label,) = [t for t in ax_d.texts if t.get_gid() == "overrun-label"]
    assert label.get_text().strip() == f"ran the stop sign by {-series.offset:.1f} m"
    assert [p for p in ax_d.patches if p.get_gid() == "overrun"]
    assert fig.axes[1].get_xlabel() == "logical time (s)"


def test_several_traces_side_by_side(
    coach_trace: Callable[[str], Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paths = [str(coach_trace(s)) for s in ("stop_sign", "speed_change")]
    out = tmp_path / "both.png"
    assert main(["plot", *paths, "-o", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [r["trace"] for r in data["runs"]] == paths and data["figure"] == str(out)
    from replaykit.viz import plot_traces

    fig, runs = plot_traces(paths)
    assert len(fig.axes) == 6
    # Shared ranges: both columns show the same time span and velocity scale.
    assert fig.axes[1].get_xlim() == fig.axes[4].get_xlim()
    assert fig.axes[0].get_ylim() == fig.axes[3].get_ylim()
    for col, series in enumerate(runs):
        ax_d = fig.axes[3 * col]
        assert _points(ax_d, "instructions") == len(series.instructions)
        assert Path(series.path).name in ax_d.get_title(loc="left")


def test_cli_writes_png_and_json(
    coach_trace: Callable[[str], Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = coach_trace("speed_change")
    out = tmp_path / "fig.png"
    capsys.readouterr()
    assert main(["plot", str(path), "-o", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    want = _counts(path)
    assert len(data["instructions"]) == want["instructions"]
    assert len(data["actuations"]) == want["actuations"]
    assert data["misses"]["start"] == want["start"]
    assert data["misses"]["mid_reaction"] == want["check"]
    assert data["latency_ms"]["p50"] > 0 and data["deadline_ms"] == 250.0


def test_not_a_coach_trace(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from replaykit.trace.recording import record

    path = tmp_path / "oracle.mcap"
    record("replaykit.examples.oracle", {"ticks": 5, "deadline_ms": 150, "seed": 1}, str(path))
    assert main(["plot", str(path), "-o", str(tmp_path / "x.png")]) == 2
    assert "not the driving coach" in capsys.readouterr().err


def test_missing_matplotlib_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    real = builtins.__import__

    def no_matplotlib(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError("No module named 'matplotlib'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    monkeypatch.delitem(sys.modules, "matplotlib", raising=False)
    with pytest.raises(PlotExtraMissing, match=r"replaykit\[plot\]"):
        require_matplotlib()
