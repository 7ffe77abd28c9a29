"""The one percentile definition every report uses (explain, calibrate, run summaries, plots).

The ``i``-th of ``n`` quantiles of ``k`` sorted values is the linear interpolation between
order statistics at position ``(k - 1) * i / n``: the ``inclusive`` method of
:func:`statistics.quantiles` (and numpy's default). The median is the 1st of 2 quantiles,
which equals :func:`statistics.median`. Integer inputs are interpolated exactly, with one
rounding at the end, so the same calls give the same figure in every command.
"""

from __future__ import annotations

from collections.abc import Sequence


def quantile(xs: Sequence[int], i: int, n: int) -> float:
    """The ``i``-th of ``n`` quantiles of the sorted integers ``xs`` (``0 <= i <= n``)."""
    if not xs:
        raise ValueError("no values")
    if not 0 <= i <= n or n <= 0:
        raise ValueError(f"quantile {i} of {n} does not exist")
    m = len(xs) - 1
    j, delta = divmod(i * m, n)
    if delta == 0:
        return float(xs[j])
    return (xs[j] * (n - delta) + xs[j + 1] * delta) / n


def median(xs: Sequence[int]) -> float:
    """The median of the sorted integers ``xs`` (as :func:`statistics.median`)."""
    return quantile(xs, 1, 2)


#: The percentiles reports show, as (name, i, n).
PERCENTILES = (("p50", 1, 2), ("p90", 9, 10), ("p95", 19, 20), ("p99", 99, 100))


def summary(values: Sequence[int]) -> dict[str, int] | None:
    """min, p50, p90, p95, p99, max and mean of integer values (ns), rounded to integers."""
    if not values:
        return None
    xs = sorted(values)
    out = {"min": xs[0]}
    for name, i, n in PERCENTILES:
        out[name] = round(quantile(xs, i, n))
    out["max"] = xs[-1]
    out["mean"] = round(sum(xs) / len(xs))
    return out
