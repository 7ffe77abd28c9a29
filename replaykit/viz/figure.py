"""The paper's coach figure, drawn with matplotlib from :class:`~.series.CoachSeries`.

Three panels:

1. velocity against distance travelled, with the safety envelope band and the desired
   velocity; coach instructions as green triangles, actuation commands as orange
   triangles (where they reach the car), deadline misses as red crosses (``x`` caught at
   reaction start, ``+`` caught mid-reaction by the body's deadline check);
2. the same against time; for a lane change, both velocity panels carry a strip of the
   car's steering position (each colour border is a steer change);
3. every LLM call: the lag the reaction started with and the call's latency, stacked, so
   the bar's top is the lag at the mid-reaction check, against the deadline (slack is the
   gap between the two); misses as red crosses at their lag, the longest cascade's origin
   annotated. Latency percentiles are in the panel's title.

The figure is a plain :class:`matplotlib.figure.Figure` (no pyplot state, no GUI
backend), so tests can inspect its artists; each marker series carries a ``gid``.
"""

from __future__ import annotations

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


def coach_figure(series: CoachSeries) -> Figure:
    """The three-panel figure of one coach run."""
    require_matplotlib()
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 12), layout="constrained")
    grid = fig.add_gridspec(3, 1, height_ratios=[1.0, 1.0, 0.9])
    ax_d = fig.add_subplot(grid[0])
    ax_t = fig.add_subplot(grid[1])
    ax_l = fig.add_subplot(grid[2], sharex=ax_t)
    _velocity_panel(ax_d, series, against="travelled")
    _velocity_panel(ax_t, series, against="t")
    _latency_panel(ax_l, series)
    handles, labels = ax_d.get_legend_handles_labels()
    ax_d.legend(
        handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False
    )
    s = series.scenario
    fig.suptitle(
        f"{s.name} · driver {series.driver} · model {series.model} · deadline "
        f"{series.deadline_ms:g} ms\n{_outcome(series)}",
        fontsize=12,
    )
    return fig


def save_figure(fig: Figure, path: str, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` (format from the extension), without a GUI backend."""
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=dpi)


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


def _velocity_panel(ax: Axes, series: CoachSeries, against: str) -> None:
    samples = series.samples
    x = [getattr(s, against) for s in samples]
    v = [s.v for s in samples]
    distance = series.distance
    if against == "travelled":
        end = max([distance, *x]) if x else distance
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
        ax.set_xlabel("distance travelled (m)")
        ax.set_title("velocity against distance travelled", fontsize=10, loc="left")
    else:
        grid = x
        remaining = [s.remaining for s in samples]
        ax.set_xlabel("time (s)")
        ax.set_title("velocity against time", fontsize=10, loc="left")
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
    values = [*v, *(b[0] for b in band), *(b[1] for b in band)] or [0.0, 1.0]
    # Velocities that reach (near) zero keep 0 on the axis; a lane change around 18 m/s
    # zooms in on its band.
    lo = 0.0 if min(values) < 3.0 else float(int(min(values) - 1.0))
    hi = max(values) + 0.08 * (max(values) - lo) + 0.3
    span = hi - lo
    _markers(ax, series, against, lo, span)
    top = hi
    extra: list[tuple[float, str]] = []
    if series.steer_positions:
        top = hi + 0.1 * span
        _steer_strip(ax, series, against, hi + 0.015 * span, 0.07 * span)
        extra.append((hi + 0.05 * span, "steer"))
    ax.set_ylabel("velocity (m/s)")
    ax.set_ylim(bottom=lo - _STRIP * span, top=top)
    ticks = [y for y in ax.get_yticks() if lo <= y <= hi]
    strips = [
        (lo + _STRIP_CHECK * span, "misses: mid-reaction"),
        (lo + _STRIP_START * span, "misses: at start"),
        *extra,
    ]
    ax.set_yticks(
        [y for y, _ in strips] + ticks, [t for _, t in strips] + [f"{y:g}" for y in ticks]
    )
    for i, label in enumerate(ax.get_yticklabels()[: len(strips)]):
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


def _steer_strip(ax: Axes, series: CoachSeries, against: str, y: float, height: float) -> None:
    """The car's steering position over the run as coloured segments; a change is a border."""
    positions = series.steer_positions
    end = getattr(series.samples[-1], against)
    seen: set[str] = set()
    for i, p in enumerate(positions):
        x0 = getattr(p, against)
        x1 = getattr(positions[i + 1], against) if i + 1 < len(positions) else end
        label = None if p.label in seen else f"steer {p.label}"
        seen.add(p.label)
        ax.broken_barh(
            [(x0, max(x1 - x0, 1e-6))],
            (y, height),
            facecolors=_STEER_COLOURS.get(p.label, "0.5"),
            edgecolor="white",
            linewidth=0.6,
            label=label,
            gid="steer",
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


def _latency_panel(ax: Axes, series: CoachSeries) -> None:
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
    ax.set_title(title, fontsize=10, loc="left")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("ms")
    ax.set_ylim(bottom=0)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False)
