"""Test doubles for replaykit's own tests and offline demos; not part of the product's API.

:mod:`replaykit.testing.ollama_server` is an Ollama-compatible HTTP server answering from
any backend (by default the embedded llama.cpp model), with injectable faults, so the
official ``ollama`` client is exercised over real HTTP without an Ollama install.
"""
