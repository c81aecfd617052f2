"""Errors of carefulness_ros.ml."""

from __future__ import annotations


class ModelError(Exception):
    """A model file is missing, damaged or incompatible; the message says which and what to do."""
