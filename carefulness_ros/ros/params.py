"""Stage config dataclasses as declared ROS parameters: descriptions, ranges, validation when set."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection, Mapping
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from carefulness_ros.core.errors import ConfigError

T = TypeVar("T")


def _constrain(d: ParameterDescriptor, default: Any, low: Any, high: Any, choices: Collection[str]) -> None:
    if choices:
        d.additional_constraints = "one of: " + ", ".join(choices)
    if low is None or high is None or isinstance(default, bool):
        return
    if isinstance(default, int):
        d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
    elif isinstance(default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]


def descriptor(f: dataclasses.Field[Any], default: Any, read_only: bool = False,
               description: str | None = None) -> ParameterDescriptor:
    """The descriptor of a config field: its description, range or choices; read-only if it is start-up only."""
    meta = f.metadata
    d = ParameterDescriptor(name=f.name, description=description or meta.get("description", ""),
                            read_only=read_only)
    _constrain(d, default, meta.get("low"), meta.get("high"), meta.get("choices") or ())
    return d


def _coerce(value: Any, default: Any) -> Any:
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


class StageParameters:
    """Declares every field of a config dataclass under `prefix.` and keeps a validated instance.

    Fields named in `read_only` take effect at start-up only and are declared read-only (`ros2 param set` is
    refused); `fixed` fields are not parameters at all but held at the given value (derived from another one).
    """

    def __init__(self, node: Node, config_type: type[T], prefix: str,
                 on_change: Callable[[Any], None] | None = None, read_only: Collection[str] = (),
                 fixed: Mapping[str, Any] | None = None) -> None:
        self._node = node
        self._type = config_type
        self._prefix = prefix
        self._on_change = on_change
        self._fixed = dict(fixed or {})
        defaults = config_type()
        self._names = {}
        for f in dataclasses.fields(config_type):  # type: ignore[arg-type]
            if f.name in self._fixed:
                continue
            default = getattr(defaults, f.name)
            name = f"{prefix}.{f.name}" if prefix else f.name
            self._names[name] = f.name
            node.declare_parameter(name, default, descriptor(f, default, read_only=f.name in read_only))
        self.config = self._build({})
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _build(self, overrides: dict[str, Any]) -> Any:
        defaults = self._type()
        values = dict(self._fixed)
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


def declare_field(node: Node, config_type: type[Any], prefix: str, field_name: str, description: str) -> Any:
    """Declare one field of another stage's config, read-only (a value this node reads at start-up); its value."""
    f = next(f for f in dataclasses.fields(config_type) if f.name == field_name)
    default = getattr(config_type(), field_name)
    name = f"{prefix}.{field_name}"
    value = node.declare_parameter(name, default, descriptor(f, default, True, description)).value
    value = _coerce(value, default)
    try:
        config_type(**{field_name: value})  # the owning stage's validation
    except ConfigError as err:
        raise ConfigError(f"parameter {prefix}.{err}") from None
    return value


def declare(node: Node, name: str, default: Any, description: str, *, low: Any = None, high: Any = None,
            choices: Collection[str] = (), former: Mapping[str, str] | None = None) -> Any:
    """Declare one start-up parameter (read-only: its value is read once, here) with a description and an optional
    range or choices; returns its value. A value in `former` (an old spelling) is read as its replacement, with a
    warning."""
    d = ParameterDescriptor(name=name, description=description, read_only=True)
    _constrain(d, default, low, high, choices)
    value = node.declare_parameter(name, default, d).value
    if former and value in former:
        node.get_logger().warning(f"parameter {name}={value!r} is no longer offered; read as {former[value]!r} "
                                  f"(one of {', '.join(choices)})")
        value = former[value]
    if choices and value not in choices:
        raise ConfigError(f"parameter {name}={value!r} is not one of {', '.join(choices)}")
    return value
