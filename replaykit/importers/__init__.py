"""Importers: runs recorded outside replaykit, turned into traces that ``verify`` proves.

Each importer reads another runtime's record of a run (a log), writes down what the outside
world did in it as a :class:`~replaykit.replay.script.Script`, runs the matching program on
that script and compares the run with the record. ``lflog``: the console logs of the paper
authors' Lingua Franca coach programs (``replay import lf-log``).
"""
