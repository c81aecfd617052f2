"""A ROS 2 parameter file read into the front end's PipelineConfig exactly as the nodes read it."""

from __future__ import annotations

import dataclasses
import difflib
import fnmatch
from pathlib import Path
from typing import Any

import yaml

from carefulness_ros.core.early import EarlyConfig
from carefulness_ros.core.errors import ConfigError
from carefulness_ros.core.pipeline import PipelineConfig, front_end
from carefulness_ros.io.errors import IoError

# Which node declares which stage configuration under which prefix (ros/optical_flow.py, velocity.py,
# segmentation.py: StageParameters(node, Config, prefix)). The PipelineConfig field named by the prefix is the
# front end; the others are valid in the file but do not change the features.
STAGES: dict[str, tuple[tuple[str, type[Any]], ...]] = {
    "optical_flow": (("flow", type(PipelineConfig().flow)),),
    "velocity": (("region", type(PipelineConfig().region)),),
    "segmentation": (("segmentation", type(PipelineConfig().segmentation)), ("early", EarlyConfig)),
}
# The graph's plain parameters (declared with ros/params.py declare), by node: name -> default, whose type is the
# parameter's. tests/ros/test_params_file_nodes.py checks this against the nodes.
PLAIN: dict[str, dict[str, Any]] = {
    "optical_flow": {"image_transport": "auto", "frame_id": "", "camera_queue_depth": 1},
    "velocity": {},
    "segmentation": {},
    "classifier": {"model": ""},
    "camera_source": {"source": "synthetic", "fps": 30.0, "scenario": "shelves", "seed": 0, "compressed": False,
                      "bag": "", "rate": 1.0, "loop": False, "restamp": True, "frame_id": "camera_optical_frame"},
    "carefulness_behaviour_example": {"min_confidence": 0.6, "min_early_confidence": 0.8},
}
EVERY_NODE = {"use_sim_time": False, "start_type_description_service": True}  # rclpy declares these itself
NODES = tuple(PLAIN)
PARAMETERS = "ros__parameters"


class ParamsFileError(IoError):
    """A parameter file the nodes would refuse; the message names the file and the parameter."""


def read_pipeline_config(path: Path, base: PipelineConfig | None = None,
                         namespace: str | None = None) -> PipelineConfig:
    """`base` (default: the dataclass defaults) with the front-end parameters the file sets, validated as the nodes
    validate them; ParamsFileError naming the file and the parameter on an unknown name, a wrong type, a value out
    of range, malformed YAML or a missing file. `namespace` is the graph's ("" for the root); None matches the
    file's entries by node name in any namespace (offline, there is no graph)."""
    base = base or PipelineConfig()
    overrides = node_parameters(path, namespace)
    sections = {f.name for f in dataclasses.fields(base)}
    changes: dict[str, Any] = {}
    for node, stages in STAGES.items():
        values = overrides.get(node, {})
        for prefix, config_type in stages:
            mine = {name[len(prefix) + 1:]: v for name, v in values.items() if name.startswith(prefix + ".")}
            current = getattr(base, prefix) if prefix in sections else config_type()
            try:
                built = dataclasses.replace(current, **mine)  # the stage's own validation, as the node's
            except ConfigError as err:
                raise ParamsFileError(f"{path}: {prefix}.{str(err).rstrip('.')} (the {node} node refuses "
                                      "it)") from None
            if prefix in sections:
                changes[prefix] = built
    return dataclasses.replace(base, **changes)


def node_parameters(path: Path, namespace: str | None = None) -> dict[str, dict[str, Any]]:
    """node -> {parameter: value} the file gives it, names and types checked, later entries winning as in rcl
    (values are checked against the stages' ranges by read_pipeline_config)."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ParamsFileError(f"{path}: no such parameter file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ParamsFileError(f"{path}: cannot be read as a parameter file ({err})") from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ParamsFileError(f"{path}: not valid YAML{where} ({problem})") from None
    if not isinstance(document, dict) or not document:
        raise ParamsFileError(f"{path}: holds no node entries; a ROS 2 parameter file looks like "
                              f"'velocity: {{ros__parameters: {{region.magnitude_threshold: 6.0}}}}'")
    out: dict[str, dict[str, Any]] = {}
    for pattern, parameters in _entries(path, document, []):
        if not any(fnmatch.fnmatchcase(n, pattern[-1]) for n in NODES):
            raise ParamsFileError(f"{path}: '{'/'.join(pattern)}' names no node of the graph "
                                  f"({', '.join(NODES)})")
        # an entry for another namespace is for another graph: the nodes ignore it, and so does this
        nodes = [n for n in NODES if _matches(pattern, n, namespace)]
        for name, value in parameters.items():
            declared = [n for n in nodes if name in _declared(n)]
            if nodes and not declared:
                raise ParamsFileError(_unknown(path, name, nodes))
            for node in declared:
                _check_type(path, node, name, value, _declared(node)[name])
                out.setdefault(node, {})[name] = value
    return out


def _entries(path: Path, tree: dict[Any, Any], prefix: list[str]) -> list[tuple[list[str], dict[str, Any]]]:
    """(node name tokens, flattened parameters) of every `ros__parameters` in the file, in file order."""
    found = []
    for key, value in tree.items():
        if key == PARAMETERS:
            if not prefix:
                raise ParamsFileError(f"{path}: ros__parameters must sit under a node name (or /**)")
            if not isinstance(value, dict):
                raise ParamsFileError(f"{path}: {'/'.join(prefix)}: ros__parameters must be a mapping of "
                                      f"parameter names to values")
            found.append((prefix, _flatten(value, "")))
            continue
        tokens = [t for t in str(key).split("/") if t]
        if not isinstance(value, dict) or not tokens:
            raise ParamsFileError(f"{path}: '{key}' is not a node entry (expected 'NODE: {{ros__parameters: "
                                  f"{{...}}}}')")
        found += _entries(path, value, prefix + tokens)
    return found


def _flatten(tree: dict[Any, Any], prefix: str) -> dict[str, Any]:
    """Nested mappings under ros__parameters are dotted names, as rcl's parser reads them."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _matches(pattern: list[str], node: str, namespace: str | None) -> bool:
    """rcl's matching of a node-name pattern (`*` one token, `**` any number) against /namespace/node; without a
    namespace, the node name alone."""
    if namespace is None:
        return fnmatch.fnmatchcase(node, pattern[-1])
    return _match_tokens(pattern, [t for t in namespace.split("/") if t] + [node])


def _match_tokens(pattern: list[str], fqn: list[str]) -> bool:
    if not pattern:
        return not fqn
    head, rest = pattern[0], pattern[1:]
    if head == "**":
        return any(_match_tokens(rest, fqn[i:]) for i in range(len(fqn) + 1))
    return bool(fqn) and fnmatch.fnmatchcase(fqn[0], head) and _match_tokens(rest, fqn[1:])


def _declared(node: str) -> dict[str, Any]:
    """Every parameter the node declares, with its default."""
    names = {**EVERY_NODE, **PLAIN[node]}
    for prefix, config_type in STAGES.get(node, ()):
        defaults = config_type()
        names.update({f"{prefix}.{f.name}": getattr(defaults, f.name) for f in dataclasses.fields(defaults)})
    return names


def _unknown(path: Path, name: str, nodes: list[str]) -> str:
    known = sorted({n for node in nodes for n in _declared(node)})
    close = difflib.get_close_matches(name, known, n=1)
    hint = f"; did you mean {close[0]}?" if close else f"; {'/'.join(nodes)} declare {', '.join(known)}"
    where = nodes[0] if len(nodes) == 1 else "any node of the graph"
    return f"{path}: {name} is not a parameter of {where}{hint}"


_TYPE_NAMES = {bool: "a boolean (true or false)", int: "an integer", float: "a floating-point number",
               str: "a string"}


def _check_type(path: Path, node: str, name: str, value: Any, default: Any) -> None:
    """rclpy refuses a value whose type is not the declared default's (an integer for a double included)."""
    expected = type(default)
    if type(value) is expected:
        return
    hint = f" (write {value}.0: the node refuses an integer for a double)" if expected is float and \
        type(value) is int else ""
    raise ParamsFileError(f"{path}: {node}'s {name} must be {_TYPE_NAMES.get(expected, expected.__name__)}, "
                          f"not {value!r}{hint}")


def config_to_dict(config: PipelineConfig) -> dict[str, dict[str, Any]]:
    """{section: {field: value}}, as a model card records the front end."""
    return dataclasses.asdict(config)


def config_from_dict(data: dict[str, Any], base: PipelineConfig) -> PipelineConfig:
    """`base` with the fields config_to_dict wrote; fields this version no longer has are ignored, fields it has
    gained keep base's value. ValueError (ConfigError) on a malformed or invalid entry."""
    changes = {}
    for f in dataclasses.fields(base):
        section = data.get(f.name, {})
        if not isinstance(section, dict):
            raise ValueError(f"{f.name} is not an object")
        current = getattr(base, f.name)
        known = {g.name for g in dataclasses.fields(current)}
        try:
            changes[f.name] = dataclasses.replace(current, **{k: v for k, v in section.items() if k in known})
        except ConfigError as err:
            raise ConfigError(f"{f.name}.{err}") from None
    return dataclasses.replace(base, **changes)


# Fields added after models were first released, with the value every card written before them was trained on
# (a card that lacks one read the features its way, not with the new default)
BEFORE_FIELD = {"flow": {"brightness_model": "gain"},
                "region": {"reversal_test": False, "follow_radius": 0.0, "follow_window": 0.0},
                "segmentation": {"follow_fallback": False, "follow_span_s": 0.0}}
# Parameters that change nothing unless the region follows the hand (region.follow_radius > 0): without it the
# velocity node's two series are the same
ONLY_WHILE_FOLLOWING = ("region.follow_window", "segmentation.follow_fallback", "segmentation.follow_span_s")


def card_front_end(features: dict[str, Any]) -> PipelineConfig:
    """The front end a model card's `features` section records: its `pipeline` dict over the named front end
    (cards without it: that front end, `front_end`, default paper, with the card's flow method)."""
    base = front_end(str(features.get("front_end", "paper")), str(features.get("flow_method", "farneback")))
    recorded = features.get("pipeline")
    if recorded is None:
        return base
    recorded = {k: dict(v) if isinstance(v, dict) else v for k, v in recorded.items()}
    for section, olds in BEFORE_FIELD.items():
        if isinstance(recorded.get(section), dict):
            recorded[section] = olds | recorded[section]
    return config_from_dict(recorded, base)


def differences(a: PipelineConfig, b: PipelineConfig) -> list[tuple[str, Any, Any]]:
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
