"""The front end's configuration: its stages' settings, the named presets, which node declares which part, the
model card's record of it, and the differences between two (reading a parameter file: io.params_file)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from carefulness_ros.core.early import EarlyConfig
from carefulness_ros.core.errors import ConfigError
from carefulness_ros.core.flow import FlowConfig
from carefulness_ros.core.segmentation import SegmentationConfig
from carefulness_ros.core.velocity import RegionConfig


@dataclass(frozen=True)
class FrontEndConfig:
    """Everything that turns frames into V(t), movements and provisional labels (one section per stage)."""

    flow: FlowConfig = field(default_factory=FlowConfig)
    region: RegionConfig = field(default_factory=RegionConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    early: EarlyConfig = field(default_factory=EarlyConfig)


# Which node declares which section, under the section's name as its parameter prefix (ros/optical_flow.py,
# velocity.py, segmentation.py build their stages from these).
NODE_SECTIONS: dict[str, tuple[str, ...]] = {
    "carefulness_optical_flow": ("flow",),
    "carefulness_velocity": ("region",),
    "carefulness_segmentation": ("segmentation", "early"),
}
SECTION_TYPES: dict[str, type[Any]] = {f.name: type(getattr(FrontEndConfig(), f.name))
                                       for f in dataclasses.fields(FrontEndConfig)}

# The named front ends. "default" is the dataclass defaults (the change gate, the tone curve, the 0.9-quantile
# region speed, the reversal test, following the hand with the fallback and the span); "paper" is the paper's
# rule, kept as the reference: fixed magnitude thresholds, the signed mean of u, v, tau on V from the crossing,
# no brightness compensation, no change gate, no following.
PRESETS = ("default", "paper")
_FORMER_NAMES = {"follow": "default"}  # model cards may record a preset by a name it had before


def preset(name: str, flow_method: str = "farneback") -> FrontEndConfig:
    """The named front end (see PRESETS) with the given optical-flow method."""
    name = _FORMER_NAMES.get(name, name)
    if name == "default":
        return FrontEndConfig(flow=FlowConfig(method=flow_method))
    if name == "paper":
        return FrontEndConfig(
            flow=FlowConfig(method=flow_method, brightness_compensation=False, change_gate=0.0),
            region=RegionConfig(magnitude_threshold=20.0, release_threshold=12.0, min_component_area=60,
                                min_area_fraction=0.003, region_speed="signed", reversal_test=False,
                                follow_radius=0.0),
            segmentation=SegmentationConfig(onset_lead_samples=0, follow_fallback=False))
    raise ConfigError(f"unknown front end {name!r}; use one of {', '.join(PRESETS)}")


def with_flow_method(config: FrontEndConfig, flow_method: str | None) -> FrontEndConfig:
    """`config` computing its flow with `flow_method` (None: as it is)."""
    if flow_method is None or flow_method == config.flow.method:
        return config
    return dataclasses.replace(config, flow=dataclasses.replace(config.flow, method=flow_method))


def to_record(config: FrontEndConfig) -> dict[str, dict[str, Any]]:
    """{section: {field: value}}: how a model card records the front end its features came from."""
    return dataclasses.asdict(config)


def from_sections(data: dict[str, Any], base: FrontEndConfig) -> FrontEndConfig:
    """`base` with the fields `data` ({section: {field: value}}) sets; fields this version no longer has are ignored
    and fields it has gained keep base's value. ConfigError on a malformed or invalid entry."""
    changes = {}
    for f in dataclasses.fields(base):
        section = data.get(f.name, {})
        if not isinstance(section, dict):
            raise ConfigError(f"{f.name} is not an object")
        current = getattr(base, f.name)
        known = {g.name for g in dataclasses.fields(current)}
        try:
            changes[f.name] = dataclasses.replace(current, **{k: v for k, v in section.items() if k in known})
        except (ConfigError, TypeError) as err:
            raise ConfigError(f"{f.name}.{err}") from None
    return dataclasses.replace(base, **changes)


# Cards written before the front end was recorded as one object name a preset (`front_end`, default paper), a flow
# method and a `pipeline` object; fields added after the first models were released read as what those models
# were trained with.
_BEFORE_FIELD = {"region": {"reversal_test": False, "follow_radius": 0.0},
                 "segmentation": {"follow_fallback": False, "follow_span_s": 0.0}}


def from_record(features: dict[str, Any]) -> FrontEndConfig:
    """The front end a model card's `features` records: `front_end` as written by to_record, or, on older cards,
    the named preset with their `flow_method` and `pipeline`. ConfigError on a malformed record."""
    recorded = features.get("front_end")
    if isinstance(recorded, dict):
        return from_sections(recorded, FrontEndConfig())
    name = {"every-blob": "default"}.get(str(recorded or "paper"), str(recorded or "paper"))  # its pipeline says how
    base = preset(name, str(features.get("flow_method", "farneback")))
    pipeline = features.get("pipeline")
    if not isinstance(pipeline, dict):
        return base
    sections = {k: dict(v) if isinstance(v, dict) else v for k, v in pipeline.items()}
    for section, olds in _BEFORE_FIELD.items():
        if isinstance(sections.get(section), dict):
            sections[section] = olds | sections[section]
    return from_sections(sections, base)


# Parameters that change nothing unless the region follows the hand (region.follow_radius > 0): without it the
# velocity node's two series are the same
ONLY_WHILE_FOLLOWING = ("segmentation.follow_fallback", "segmentation.follow_span_s")


def differences(a: FrontEndConfig, b: FrontEndConfig) -> list[tuple[str, Any, Any]]:
    """(parameter name as the nodes declare it, value in a, value in b) for every field that differs (those of
    ONLY_WHILE_FOLLOWING not, when neither follows the hand)."""
    out = []
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        out += [(f"{f.name}.{g.name}", getattr(x, g.name), getattr(y, g.name)) for g in dataclasses.fields(x)
                if getattr(x, g.name) != getattr(y, g.name)]
    if a.region.follow_radius == 0 and b.region.follow_radius == 0:
        out = [d for d in out if d[0] not in ONLY_WHILE_FOLLOWING]
    return out


def parameter_text(value: Any) -> str:
    """A value as a ROS parameter file or `-p name:=value` writes it."""
    return ("true" if value else "false") if isinstance(value, bool) else str(value)


def differences_line(model: FrontEndConfig, run: FrontEndConfig) -> str:
    """'flow.method dis (model) vs farneback (this run), ...', or '' when they agree."""
    diffs = differences(model, run)
    if not diffs:
        return ""
    (name, a, b), *rest = diffs
    return ", ".join([f"{name} {parameter_text(a)} (model) vs {parameter_text(b)} (this run)",
                      *(f"{n} {parameter_text(x)} vs {parameter_text(y)}" for n, x, y in rest)])


# The segmentation node reads the flow's rate too: the period of V(t) is 1 / flow.feature_rate_hz, no parameter
SEGMENTATION_NODE = "carefulness_segmentation"
DERIVED = ("segmentation.sample_period_s",)


def node_parameters(config: FrontEndConfig, base: FrontEndConfig | None = None) -> dict[str, list[tuple[str, str]]]:
    """node -> [(parameter, value text)] that turn nodes started with `base` (their defaults) into `config`."""
    base = base or FrontEndConfig()
    out: dict[str, list[tuple[str, str]]] = {}
    for node, sections in NODE_SECTIONS.items():
        for section in sections:
            a, b = getattr(config, section), getattr(base, section)
            for f in dataclasses.fields(a):
                name = f"{section}.{f.name}"
                if getattr(a, f.name) != getattr(b, f.name) and name not in DERIVED:
                    out.setdefault(node, []).append((name, parameter_text(getattr(a, f.name))))
    if config.flow.feature_rate_hz != base.flow.feature_rate_hz:
        out.setdefault(SEGMENTATION_NODE, []).append(("flow.feature_rate_hz",
                                                      parameter_text(config.flow.feature_rate_hz)))
    return out
