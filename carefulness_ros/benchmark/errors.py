"""The error of a measurement that could not be taken."""

from __future__ import annotations


class BenchError(Exception):
    """A measurement could not be taken (a node failed, the graph never got ready, a peer process failed)."""
