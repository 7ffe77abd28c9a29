"""A trace as its MCAP records, editable, written back exactly as it was laid out.

The tamper campaign and the tests forge traces with these (every CRC valid, the framing
faithful, one statement changed); they live in :mod:`replaykit.trace.rewrite`, with
``replay tamper``, and are re-exported here for the campaigns.
"""

from __future__ import annotations

from replaykit.trace.rewrite import Item, Layout, Record, dumps, load, loads, write

__all__ = ["Item", "Layout", "Record", "dumps", "load", "loads", "write"]
