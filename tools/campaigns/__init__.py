"""Robustness campaigns: corrupted traces (``corruption``) and killed recordings (``crash``).

Run them from the repository root::

    python -m tools.campaigns.corruption            # full size: 5,000 mutations
    python -m tools.campaigns.crash                 # full size: 24 kills + SIGINT

``tests/slow`` runs reduced versions of both in the normal suite.
"""
