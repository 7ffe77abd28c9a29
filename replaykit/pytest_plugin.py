"""pytest plugin: recorded traces as regression tests (filled in by the fuzzing work)."""

from __future__ import annotations
