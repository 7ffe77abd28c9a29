"""``replay plot``: the paper's figure of coach traces.

matplotlib (the ``plot`` extra) is imported only when a figure is drawn.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from ..outputs import atomic_output, check_output
from . import render
from .options import count, refuse

Sub = Any


# -------------------------------------------------------------------------- plot


#: Resolution bounds of ``--dpi``, and the largest image drawn (pixels).
DPI_RANGE = (10, 600)
MAX_PIXELS = 150_000_000


def add_plot(sub: Sub) -> None:
    """Register ``replay plot``."""
    p = sub.add_parser(
        "plot",
        help="draw the paper's figure of coach traces (needs the `plot` extra)",
        description="Velocity against distance travelled (integrated, so a run past the "
        "sign shows how far) and against logical time with the safety envelope, coach "
        "instructions (green), actuation commands (orange, where they reach the car), "
        "deadline misses (red, by cause), for a lane change the steering and head positions, "
        "and the LLM's latency and lag per call against the deadline. Several traces are "
        "drawn side by side with shared axis ranges.",
    )
    p.add_argument(
        "traces", nargs="+", metavar="TRACE", help="MCAP traces of coach runs (one column each)"
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="FIG.png",
        help="image to write; format from the extension (default: traces/runs/<TRACE name>.png)",
    )
    p.add_argument(
        "--dpi",
        type=count(*DPI_RANGE),
        default=120,
        help=f"resolution, {DPI_RANGE[0]}..{DPI_RANGE[1]} (default 120)",
    )
    p.add_argument("--json", action="store_true", help="print the plotted series as JSON")
    p.set_defaults(handler=cmd_plot)


def _output(args: argparse.Namespace) -> tuple[str, str]:
    """(the checked output path, its image format)."""
    from ..viz.figure import image_formats

    if args.output:
        out = args.output
    else:
        stems = [os.path.splitext(os.path.basename(t))[0] for t in args.traces]
        name = stems[0] if len(stems) == 1 else f"{stems[0]}-and-{len(stems) - 1}-more"
        out = os.path.join("traces", "runs", f"{name}.png")
    ext = os.path.splitext(out)[1].lstrip(".").lower()
    formats = image_formats()
    if ext not in formats:
        refuse("-o", f"{out!r}: unknown image format {ext!r} (use {', '.join(sorted(formats))})")
    check_output(out, inputs=tuple(args.traces))
    return out, ext


def cmd_plot(args: argparse.Namespace) -> int:
    """Draw and save the figure; print where it went (or the series with --json)."""
    from ..viz import plot_traces
    from ..viz.figure import save_figure

    out, ext = _output(args)
    fig, runs = plot_traces(args.traces)
    width, height = fig.get_size_inches()
    if width * height * args.dpi**2 > MAX_PIXELS:
        refuse(
            "--dpi",
            f"{args.dpi} makes a {width * args.dpi:.0f} x {height * args.dpi:.0f} "
            f"pixel image (more than {MAX_PIXELS:,}); use a smaller --dpi",
        )
    with atomic_output(out) as tmp:
        save_figure(fig, tmp, dpi=args.dpi, format=ext)
    if args.json:
        summaries = [s.summary() for s in runs]
        data = (
            {"figure": out, **summaries[0]}
            if len(runs) == 1
            else {
                "figure": out,
                "runs": summaries,
            }
        )
        render.print_json(data)
        return 0
    con = render.console()
    for series in runs:
        misses = series.misses
        start = sum(m.where == "start" for m in misses)
        con.print(
            f"{series.path}: {series.scenario.name}, {len(series.samples)} samples, "
            f"{len(series.instructions)} instructions, {len(series.actuations)} actuations, "
            f"{len(misses)} deadline misses ({start} at start, {len(misses) - start} "
            f"mid-reaction), {len(series.calls)} LLM calls",
            markup=False,
            highlight=False,
        )
    con.print(f"-> {out}", markup=False, highlight=False)
    return 0
