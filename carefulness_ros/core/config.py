"""Shared helpers for the frozen configuration dataclasses of the stages."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, TypeVar

from carefulness_ros.core.errors import ConfigError

T = TypeVar("T")


def field(default: Any, description: str, low: float | None = None, high: float | None = None,
          choices: tuple[str, ...] | None = None) -> Any:
    """A dataclass field carrying its description and valid range (read by the ROS nodes)."""
    meta = {"description": description, "low": low, "high": high, "choices": choices}
    return dataclasses.field(default=default, metadata=meta)


def validate(config: Any) -> None:
    """Raise ConfigError naming the first field of `config` that is outside its declared range."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        low, high, choices = f.metadata.get("low"), f.metadata.get("high"), f.metadata.get("choices")
        if choices is not None and value not in choices:
            raise ConfigError(f"{f.name}={value!r} is not one of {', '.join(choices)}.")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        if isinstance(value, float) and math.isnan(value):
            raise ConfigError(f"{f.name} is NaN; give a number.")
        if low is not None and value < low:
            raise ConfigError(f"{f.name}={value} is below its minimum {low}.")
        if high is not None and value > high:
            raise ConfigError(f"{f.name}={value} is above its maximum {high}.")


def replace(config: T, **changes: Any) -> T:
    """dataclasses.replace that validates the result."""
    new = dataclasses.replace(config, **changes)  # type: ignore[type-var]
    validate(new)
    return new
