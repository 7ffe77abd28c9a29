"""The paper's coach figure, drawn with matplotlib from :class:`~.series.CoachSeries`.

One column per run (several runs side by side share their axes' ranges, as the paper's
Fig. 3 compares models), three panels each:

1. velocity against distance travelled, with the safety envelope band and the desired
   velocity; coach instructions as green triangles, actuation commands as orange
   triangles (where they reach the car), deadline misses as red crosses (``x`` caught at
   reaction start, ``+`` caught mid-reaction by the body's deadline check);
   distance travelled integrates v·dt, so a car that runs the sign is drawn past it, and
   the overrun is marked;
2. the same against logical time; for a lane change, both velocity panels carry a strip of
   the car's steering position and one of the driver's head position (each colour border
   is a change: the "check right" step is where the head strip turns to Right);
3. every LLM call: the lag the reaction started with and the call's latency, stacked, so
   the bar's top is the lag at the mid-reaction check, against the deadline (slack is the
   gap between the two); misses as red crosses at their lag, the longest cascade's origin
   annotated. Latency percentiles are in the panel's title.

The figure is a plain :class:`matplotlib.figure.Figure` (no pyplot state, no GUI
backend), so tests can inspect its artists; each marker series carries a ``gid``.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from . import require_matplotlib
from .series import CoachSeries, Marker

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

GREEN = "#2ca02c"
ORANGE = "#ff7f0e"
RED = "#d62728"
BLUE = "#1f77b4"
BAND = "#9fd5a0"

#: Height of the misses strip below zero velocity, as a fraction of the axis' top; its rows.
_STRIP = 0.22
_STRIP_START = -0.07
_STRIP_CHECK = -0.15

#: What the sign or point at the initial distance is called, per scenario kind.
_POINT = {"stop": "stop sign", "speed": "speed sign", "lane": "lane change point"}


def coach_figure(series: CoachSeries | Sequence[CoachSeries]) -> Figure:
    """The figure of one coach run, or of several side by side (one column each)."""
    require_matplotlib()
    from matplotlib.figure import Figure

    runs = [series] if isinstance(series, CoachSeries) else list(series)
    if not runs:
        raise ValueError("no run to draw")
    n = len(runs)
    fig = Figure(figsize=(13, 12) if n == 1 else (3 + 6 * n, 12), layout="constrained")
    grid = fig.add_gridspec(3, n, height_ratios=[1.0, 1.0, 0.9])
    limits = _Limits(runs)
    for col, run in enumerate(runs):
        ax_d = fig.add_subplot(grid[0, col])
        ax_t = fig.add_subplot(grid[1, col])
        ax_l = fig.add_subplot(grid[2, col], sharex=ax_t)
        _velocity_panel(ax_d, run, "travelled", limits)
        _velocity_panel(ax_t, run, "t", limits)
        _latency_panel(ax_l, run, legend=col == n - 1, title_width=200 if n == 1 else 60)
        ax_t.set_xlim(0, limits.t_end)
        ax_l.set_ylim(0, limits.lag_top)
        if n > 1:
            head = textwrap.fill(f"{_run_title(run)} · {_outcome(run)}", 70)
            ax_d.set_title(head, fontsize=9, loc="left")
        if col == n - 1:
            handles, labels = ax_d.get_legend_handles_labels()
            ax_d.legend(
                handles,
                labels,
                loc="upper left",
                bbox_to_anchor=(1.01, 1.0),
                fontsize=9,
                frameon=False,
            )
    if n == 1:
        fig.suptitle(f"{_run_title(runs[0])}\n{_outcome(runs[0])}", fontsize=12)
    else:
        fig.suptitle(f"{n} runs compared (logical time; shared axes)", fontsize=12)
    return fig


def _run_title(series: CoachSeries) -> str:
    name = series.path.rsplit("/", 1)[-1]
    return (
        f"{name}: {series.scenario.name} · driver {series.driver} · model {series.model} · "
        f"deadline {series.deadline_ms:g} ms"
    )


class _Limits:
    """Axis ranges shared by every column, so runs compare at a glance."""

    def __init__(self, runs: Sequence[CoachSeries]) -> None:
        values: list[float] = []
        for r in runs:
            values += [s.v for s in r.samples]
            for rem in (0.0, r.distance):
                values += list(r.band(rem))
        values = values or [0.0, 1.0]
        # Velocities that reach (near) zero keep 0 on the axis; a lane change around 18 m/s
        # zooms in on its band.
        self.lo = 0.0 if min(values) < 3.0 else float(int(min(values) - 1.0))
        self.hi = max(values) + 0.08 * (max(values) - self.lo) + 0.3
        self.x_end = max(
            [r.distance for r in runs] + [s.travelled for r in runs for s in r.samples]
        )
        self.t_end = max([s.t for r in runs for s in r.samples] or [1.0])
        lags = [(c.start_lag_ms or 0.0) + c.latency_ms for r in runs for c in r.calls] + [
            r.deadline_ms for r in runs
        ]
        self.lag_top = 1.08 * max(lags or [1.0])


def image_formats() -> dict[str, str]:
    """The file extensions a figure can be saved as (``png``: ``Portable Network Graphics``)."""
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    formats: dict[str, str] = FigureCanvasAgg(Figure()).get_supported_filetypes()
    return formats


def save_figure(fig: Figure, path: str, dpi: int = 120, format: str | None = None) -> None:
    """Write ``fig`` to ``path`` (format from the extension, or ``format``), without a GUI
    backend."""
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=dpi, format=format)


def _outcome(series: CoachSeries) -> str:
    if not series.samples:
        return "no car samples"
    last = series.samples[-1]
    misses = series.misses
    start = sum(m.where == "start" for m in misses)
    point = _POINT[series.scenario.kind]
    where = (
        f"{series.offset:.1f} m short of the {point}"
        if series.offset >= 0
        else f"{-series.offset:.1f} m past the {point}"
    )
    return (
        f"final v {last.v:.2f} m/s, {where} · {len(series.instructions)} instructions, "
        f"{len(series.actuations)} actuations, {len(misses)} deadline misses "
        f"({start} at start, {len(misses) - start} mid-reaction)"
    )


def _xs(markers: Sequence[Any], against: str) -> list[float]:
    return [getattr(m, against) for m in markers]


def _velocity_panel(ax: Axes, series: CoachSeries, against: str, limits: _Limits) -> None:
    samples = series.samples
    x = [getattr(s, against) for s in samples]
    v = [s.v for s in samples]
    distance = series.distance
    if against == "travelled":
        end = limits.x_end
        grid = [end * i / 400 for i in range(401)]
        remaining = [max(distance - g, 0.0) for g in grid]
        ax.axvline(distance, color="0.3", linestyle=":", linewidth=1)
        ax.text(
            distance,
            1.0,
            f" {_POINT[series.scenario.kind]}",
            color="0.3",
            fontsize=8,
            transform=ax.get_xaxis_transform(),
            va="top",
            ha="left",
        )
        if series.offset < 0 and series.scenario.kind == "stop":
            ax.axvspan(distance, distance - series.offset, color=RED, alpha=0.08, gid="overrun")
            ax.text(
                distance - series.offset,
                0.55,
                f"ran the {_POINT[series.scenario.kind]} by {-series.offset:.1f} m ",
                color=RED,
                fontsize=9,
                transform=ax.get_xaxis_transform(),
                va="top",
                ha="right",
                gid="overrun-label",
            )
        ax.set_xlim(0, end * 1.01)
        ax.set_xlabel("distance travelled (m), integrated from v·dt")
        ax.set_title("velocity against distance travelled", fontsize=10, loc="left")
    else:
        grid = x
        remaining = [s.remaining for s in samples]
        ax.set_xlabel("logical time (s)")
        ax.set_title("velocity against logical time", fontsize=10, loc="left")
    band = [series.band(r) for r in remaining]
    ax.fill_between(
        grid,
        [b[0] for b in band],
        [b[1] for b in band],
        color=BAND,
        alpha=0.45,
        linewidth=0,
        label="safety envelope",
        gid="band",
    )
    ax.plot(
        grid,
        [series.desired(r) for r in remaining],
        color="0.35",
        linestyle="--",
        linewidth=1,
        label="desired velocity",
        gid="desired",
    )
    ax.plot(x, v, color=BLUE, linewidth=1.8, label="velocity", gid="velocity", zorder=3)
    lo, hi = limits.lo, limits.hi
    span = hi - lo
    _markers(ax, series, against, lo, span)
    top = hi
    extra: list[tuple[float, str]] = []
    strips = (
        (series.steer_positions, "steer", _STEER_COLOURS),
        (series.head_positions, "head", _HEAD_COLOURS),
    )
    for positions, name, colours in strips:
        if positions:
            y = top + 0.015 * span
            _position_strip(ax, series, positions, against, y, 0.07 * span, colours, name)
            extra.append((y + 0.035 * span, name))
            top += 0.1 * span
    ax.set_ylabel("velocity (m/s)")
    ax.set_ylim(bottom=lo - _STRIP * span, top=top)
    ticks = [y for y in ax.get_yticks() if lo <= y <= hi]
    labels = [
        (lo + _STRIP_CHECK * span, "misses: mid-reaction"),
        (lo + _STRIP_START * span, "misses: at start"),
        *extra,
    ]
    ax.set_yticks(
        [y for y, _ in labels] + ticks, [t for _, t in labels] + [f"{y:g}" for y in ticks]
    )
    for i, label in enumerate(ax.get_yticklabels()[: len(labels)]):
        label.set_color(RED if i < 2 else "0.3")
        label.set_fontsize(8)
    ax.axhspan(lo - _STRIP * span, lo, color=RED, alpha=0.04, linewidth=0)
    ax.grid(True, alpha=0.3)


#: Colours of the steering positions in the lane-change strip (left cool, right warm).
_STEER_COLOURS = {
    "Leftmost": "#3b4cc0",
    "Left": "#8db0fe",
    "Center": "#dddddd",
    "Right": "#f4987a",
    "Rightmost": "#b40426",
}
#: Colours of the head positions, the same scale.
_HEAD_COLOURS = {"Left": "#8db0fe", "Center": "#dddddd", "Right": "#f4987a"}


def _position_strip(
    ax: Axes,
    series: CoachSeries,
    positions: Sequence[Marker],
    against: str,
    y: float,
    height: float,
    colours: dict[str, str],
    name: str,
) -> None:
    """A position over the run as coloured segments; each border is a change."""
    end = getattr(series.samples[-1], against)
    seen: set[str] = set()
    for i, p in enumerate(positions):
        x0 = getattr(p, against)
        x1 = getattr(positions[i + 1], against) if i + 1 < len(positions) else end
        label = None if p.label in seen else f"{name} {p.label}"
        seen.add(p.label)
        ax.broken_barh(
            [(x0, max(x1 - x0, 1e-6))],
            (y, height),
            facecolors=colours.get(p.label, "0.5"),
            edgecolor="white",
            linewidth=0.6,
            label=label,
            gid=name,
        )


def _markers(ax: Axes, series: CoachSeries, against: str, lo: float, span: float) -> None:
    def plot(items: Sequence[Marker], ys: list[float], gid: str, label: str, **style: Any) -> None:
        if items:
            ax.plot(
                _xs(items, against),
                ys,
                linestyle="none",
                gid=gid,
                label=f"{label} ({len(items)})",
                zorder=5,
                **style,
            )

    # Misses go on a strip below zero velocity, one row per cause, so that they do not
    # hide the curve and the other markers (a cascade makes nearly every reaction miss).
    start = [m for m in series.misses if m.where == "start"]
    check = [m for m in series.misses if m.where == "check"]
    plot(
        start,
        [lo + _STRIP_START * span] * len(start),
        "misses-start",
        "deadline miss at reaction start (handler ran instead of the body)",
        marker="x",
        color=RED,
        markersize=6,
        markeredgewidth=1.4,
    )
    plot(
        check,
        [lo + _STRIP_CHECK * span] * len(check),
        "misses-check",
        "deadline miss mid-reaction (late reply: handler, then body)",
        marker="+",
        color=RED,
        markersize=8,
        markeredgewidth=1.6,
    )
    plot(
        series.instructions,
        [m.v for m in series.instructions],
        "instructions",
        "coach instruction",
        marker="^",
        color=GREEN,
        markeredgecolor="#145214",
        markersize=10,
    )
    plot(
        series.actuations,
        [m.v for m in series.actuations],
        "actuations",
        "actuation command (placed where it reaches the car)",
        marker="v",
        color=ORANGE,
        markeredgecolor="#8a4500",
        markersize=10,
    )


def _latency_panel(
    ax: Axes, series: CoachSeries, legend: bool = True, title_width: int = 200
) -> None:
    calls = series.calls
    width = 0.07
    t = [c.t for c in calls]
    start = [c.start_lag_ms or 0.0 for c in calls]
    latency = [c.latency_ms for c in calls]
    if calls:
        ax.bar(t, start, width=width, color="0.75", label="lag at reaction start", gid="start-lag")
        ax.bar(
            t,
            latency,
            width=width,
            bottom=start,
            color=BLUE,
            alpha=0.8,
            label="LLM latency (bar top: lag at the deadline check)",
            gid="latency",
            edgecolor=[RED if c.missed else BLUE for c in calls],
            linewidth=0.8,
        )
    ax.axhline(
        series.deadline_ms,
        color=RED,
        linestyle="--",
        linewidth=1.2,
        label=f"deadline {series.deadline_ms:g} ms",
    )
    for where, marker, size, label in (
        ("start", "x", 7, "miss at start (its lag)"),
        ("check", "+", 10, "miss mid-reaction (lag at check)"),
    ):
        items = [m for m in series.misses if m.where == where]
        if items:
            ax.plot(
                [m.t for m in items],
                [m.lag_ms for m in items],
                linestyle="none",
                marker=marker,
                color=RED,
                markersize=size,
                markeredgewidth=1.6,
                label=f"{label} ({len(items)})",
                gid=f"lag-misses-{where}",
                zorder=5,
            )
    if series.cascades:
        c = series.cascades[0]
        top = next(
            (x.check_lag_ms or x.latency_ms for x in calls if x.t == c.origin_t),
            c.origin_latency_ms,
        )
        ax.plot(
            [c.origin_t],
            [top],
            linestyle="none",
            marker="o",
            markersize=14,
            markerfacecolor="none",
            markeredgecolor="black",
            markeredgewidth=1.5,
            gid="cascade-origin",
            zorder=6,
            label=f"cascade origin: call at {c.origin_t:.1f} s took "
            f"{c.origin_latency_ms:.0f} ms;\n{c.length} later executions started late",
        )
    lat = series.latency_ms
    if lat:
        slack = (
            ""
            if series.min_slack_ms is None
            else f" · min slack {series.min_slack_ms:.0f} ms (= deadline - lag at check)"
        )
        title = (
            f"LLM calls ({len(calls)}): latency min {lat['min']:.0f} · p50 {lat['p50']:.0f}"
            f" · p90 {lat['p90']:.0f} · p99 {lat['p99']:.0f} · max {lat['max']:.0f} ms" + slack
        )
    else:
        title = "no LLM calls"
    ax.set_title(textwrap.fill(title, title_width), fontsize=10, loc="left")
    ax.set_xlabel("logical time (s)")
    ax.set_ylabel("ms")
    ax.grid(True, axis="y", alpha=0.3)
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False)
