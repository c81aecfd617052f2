"""Stage config dataclasses as declared ROS parameters: descriptions, ranges, validation when set."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from carefulness_ros.core.errors import ConfigError

T = TypeVar("T")


def descriptor(f: dataclasses.Field[Any], default: Any) -> ParameterDescriptor:
    meta = f.metadata
    d = ParameterDescriptor(name=f.name, description=meta.get("description", ""))
    choices = meta.get("choices")
    if choices:
        d.additional_constraints = "one of: " + ", ".join(choices)
    low, high = meta.get("low"), meta.get("high")
    if low is not None and high is not None and not isinstance(default, bool):
        if isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
        elif isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return d


def _coerce(value: Any, default: Any) -> Any:
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


class StageParameters:
    """Declares every field of a config dataclass under `prefix.` and keeps a validated instance."""

    def __init__(self, node: Node, config_type: type[T], prefix: str,
                 on_change: Callable[[Any], None] | None = None) -> None:
        self._node = node
        self._type = config_type
        self._prefix = prefix
        self._on_change = on_change
        defaults = config_type()
        self._names = {}
        for f in dataclasses.fields(config_type):  # type: ignore[arg-type]
            default = getattr(defaults, f.name)
            name = f"{prefix}.{f.name}" if prefix else f.name
            self._names[name] = f.name
            node.declare_parameter(name, default, descriptor(f, default))
        self.config = self._build({})
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _build(self, overrides: dict[str, Any]) -> Any:
        defaults = self._type()
        values = {}
        for name, field_name in self._names.items():
            value = overrides.get(name, self._node.get_parameter(name).value)
            values[field_name] = _coerce(value, getattr(defaults, field_name))
        return self._type(**values)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        mine = {p.name: p.value for p in params if p.name in self._names}
        if not mine:
            return SetParametersResult(successful=True)
        try:
            self._build(mine)
        except (ConfigError, TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply(self, params: list[Parameter]) -> None:
        if not any(p.name in self._names for p in params):
            return
        self.config = self._build({})
        self._node.get_logger().info(f"{self._prefix or 'parameters'} updated: {self.config}")
        if self._on_change is not None:
            self._on_change(self.config)


def declare(node: Node, name: str, default: Any, description: str, **constraints: Any) -> Any:
    """Declare one plain parameter with a description (and an optional range); returns its value."""
    d = ParameterDescriptor(name=name, description=description)
    if "low" in constraints and "high" in constraints:
        if isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(constraints["low"]),
                                                         to_value=float(constraints["high"]), step=0.0)]
        elif isinstance(default, int) and not isinstance(default, bool):
            d.integer_range = [IntegerRange(from_value=int(constraints["low"]), to_value=int(constraints["high"]),
                                            step=0)]
    if "choices" in constraints:
        d.additional_constraints = "one of: " + ", ".join(constraints["choices"])
    value = node.declare_parameter(name, default, d).value
    choices = constraints.get("choices")
    if choices and value not in choices:
        raise ConfigError(f"parameter {name}={value!r} is not one of {', '.join(choices)}")
    return value
