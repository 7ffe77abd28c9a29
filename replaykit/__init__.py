"""replaykit: record-and-replay verification for reactor-model cyber-physical systems.

A run of a reactor program is a pure function of the program, its configuration and the
journal of nondeterministic inputs it observed. replaykit records that journal from live
runs into MCAP traces, replays it on a deterministic executor with Lingua Franca
semantics, and proves that a replay's outputs are bit-identical.
"""

from .errors import ReplayKitError

__version__ = "0.1.0"

__all__ = ["ReplayKitError", "__version__"]
