"""Figures of recorded runs (``replay plot``); matplotlib comes from the ``plot`` extra.

:func:`plot_trace` reads a coach trace, explains its deadline misses and returns the
paper's figure (see :mod:`replaykit.viz.figure`) with the series it plots
(:mod:`replaykit.viz.series`, which needs no matplotlib); :func:`plot_traces` draws several
runs side by side. matplotlib is imported lazily;
without it, :class:`PlotExtraMissing` says which extra to install.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from ..errors import ReplayKitError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .series import CoachSeries


class PlotExtraMissing(ReplayKitError):
    """matplotlib is not installed."""

    exit_code = 2

    def __init__(self) -> None:
        super().__init__(
            "plotting needs matplotlib, which is not installed: "
            "pip install 'replaykit[plot]' (the `plot` extra)"
        )


def require_matplotlib() -> None:
    """Import matplotlib or raise :class:`PlotExtraMissing`."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise PlotExtraMissing() from None


def plot_trace(path: str) -> tuple[Figure, CoachSeries]:
    """The coach figure of the trace at ``path`` and the series it shows."""
    fig, (series,) = plot_traces([path])
    return fig, series


def plot_traces(paths: Sequence[str]) -> tuple[Figure, list[CoachSeries]]:
    """One figure with a column per trace (shared axis ranges), and the series shown."""
    require_matplotlib()
    from ..trace.reader import read_trace
    from .figure import coach_figure
    from .series import coach_series

    runs = [coach_series(read_trace(p)) for p in paths]
    return coach_figure(runs), runs


__all__ = ["PlotExtraMissing", "plot_trace", "plot_traces", "require_matplotlib"]
