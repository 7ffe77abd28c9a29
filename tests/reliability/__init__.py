"""Reliability: LLM faults, the determinism guard, cross-process determinism."""
