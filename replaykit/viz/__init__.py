"""Figures of recorded runs (``replay plot``); matplotlib comes from the ``plot`` extra.

:func:`plot_trace` reads a coach trace, explains its deadline misses and returns the
paper's figure (see :mod:`replaykit.viz.figure`) with the series it plots
(:mod:`replaykit.viz.series`, which needs no matplotlib). matplotlib is imported lazily;
without it, :class:`PlotExtraMissing` says which extra to install.
"""

from __future__ import annotations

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
    require_matplotlib()
    from ..trace.reader import read_trace
    from .figure import coach_figure
    from .series import coach_series

    series = coach_series(read_trace(path))
    return coach_figure(series), series


__all__ = ["PlotExtraMissing", "plot_trace", "require_matplotlib"]
