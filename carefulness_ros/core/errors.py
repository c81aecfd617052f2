"""Errors raised by the core stages."""

from __future__ import annotations


class CoreError(Exception):
    """Base of the errors of carefulness_ros.core."""


class ConfigError(CoreError, ValueError):
    """A stage configuration value is out of range; the message names the field and the range."""
