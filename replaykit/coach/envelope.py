"""Safety envelopes: the velocity band a run should stay in, as a function of distance left.

REFERENCE.md section 5 and the authors' plots: a half-parabola for the stop sign, a band that
moves from far to near values along a smoothstep for the speed change, a constant band for
the lane change.
"""

from __future__ import annotations

import math

from .scenario import Band, Envelope, HalfParabola, Smoothstep


def _smoothstep(t: float) -> float:
    t = min(1.0, max(0.0, t))
    return t * t * (3.0 - 2.0 * t)


def bounds(envelope: Envelope, rd: float) -> tuple[float, float]:
    """The (lower, upper) safe velocity, m/s, with ``rd`` metres left."""
    if isinstance(envelope, HalfParabola):
        scale = 1.0 if rd >= envelope.knee else math.sqrt(max(rd, 0.0) / envelope.knee)
        return envelope.lower * scale, envelope.upper * scale
    if isinstance(envelope, Smoothstep):
        if rd >= envelope.start:
            return envelope.far
        if rd <= envelope.end:
            return envelope.near
        k = _smoothstep((envelope.start - rd) / (envelope.start - envelope.end))
        lo = envelope.far[0] + (envelope.near[0] - envelope.far[0]) * k
        hi = envelope.far[1] + (envelope.near[1] - envelope.far[1]) * k
        return lo, hi
    assert isinstance(envelope, Band)
    return envelope.lower, envelope.upper


def desired(envelope: Envelope, rd: float) -> float:
    """The desired velocity: the stop sign's own curve, else the middle of the band."""
    if isinstance(envelope, HalfParabola):
        scale = 1.0 if rd >= envelope.knee else math.sqrt(max(rd, 0.0) / envelope.knee)
        return envelope.desired * scale
    lo, hi = bounds(envelope, rd)
    return (lo + hi) / 2


def inside(envelope: Envelope, rd: float, v: float) -> bool:
    """True if velocity ``v`` is within the band at ``rd`` (bounds included)."""
    lo, hi = bounds(envelope, rd)
    return lo <= v <= hi
