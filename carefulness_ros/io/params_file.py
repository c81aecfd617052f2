"""A ROS 2 parameter file read into the front end's FrontEndConfig exactly as the nodes read it."""

from __future__ import annotations

import dataclasses
import difflib
import fnmatch
import re
from pathlib import Path
from typing import Any

import yaml

from carefulness_ros.core.errors import ConfigError
from carefulness_ros.core.front_end import NODE_SECTIONS, SECTION_TYPES, FrontEndConfig, with_flow_method
from carefulness_ros.io.errors import IoError

# The graph's nodes by their ROS names, and the plain parameters each declares (ros/params.py declare): name ->
# default, whose type is the parameter's. tests/ros/test_params_file_nodes.py checks this against the nodes.
PLAIN: dict[str, dict[str, Any]] = {
    "carefulness_optical_flow": {"image_transport": "raw", "camera_reliability": "best_effort", "frame_id": "",
                                 "camera_queue_depth": 1},
    "carefulness_velocity": {},
    "carefulness_segmentation": {},
    "carefulness_classifier": {"model": ""},
    "carefulness_camera_source": {"source": "synthetic", "fps": 30.0, "scenario": "shelves", "seed": 0,
                                  "compressed": False, "bag": "", "rate": 1.0, "loop": False, "restamp": True,
                                  "frame_id": "camera_optical_frame"},
    "carefulness_behaviour_example": {"min_confidence": 0.6, "min_early_confidence": 0.8},
}
EVERY_NODE = {"use_sim_time": False, "start_type_description_service": True}  # rclpy declares these itself
NODES = tuple(PLAIN)
PARAMETERS = "ros__parameters"
# What the nodes were called before their names said whose they are; a parameter file may still use these.
FORMER_NAMES = {"optical_flow": "carefulness_optical_flow", "velocity": "carefulness_velocity",
                "segmentation": "carefulness_segmentation", "classifier": "carefulness_classifier",
                "camera_source": "carefulness_camera_source"}
# The period of V(t) is 1 / the optical flow node's feature rate, which the segmentation node declares too (one
# value, given to both, e.g. under /**); segmentation.sample_period_s is derived from it, not a parameter.
FEATURE_RATE = "flow.feature_rate_hz"
SAMPLE_PERIOD = "segmentation.sample_period_s"
RATE_READERS = ("carefulness_optical_flow", "carefulness_segmentation")


class ParamsFileError(IoError):
    """A parameter file the nodes would refuse; the message names the file and the parameter."""


def resolve_front_end(base: FrontEndConfig, params: Path | None = None, flow_method: str | None = None,
                      namespace: str | None = None) -> FrontEndConfig:
    """The front end a run uses: `base` (a preset, or the model's), the parameter file's front-end parameters over
    it, then `flow_method`. Every command that runs the front end resolves it here."""
    return with_flow_method(read_front_end(params, base, namespace) if params is not None else base, flow_method)


def read_front_end(path: Path, base: FrontEndConfig | None = None, namespace: str | None = None) -> FrontEndConfig:
    """`base` (default: the dataclass defaults) with the front-end parameters the file sets, validated as the nodes
    validate them; ParamsFileError naming the file and the parameter on an unknown name, a wrong type, a value out
    of range, two feature rates, malformed YAML or a missing file. `namespace` is the graph's ("" for the root);
    None matches the file's entries by node name in any namespace (offline, there is no graph)."""
    base = base or FrontEndConfig()
    overrides = node_parameters(path, namespace)
    changes: dict[str, Any] = {}
    for node, sections in NODE_SECTIONS.items():
        values = overrides.get(node, {})
        for prefix in sections:
            mine = {name[len(prefix) + 1:]: v for name, v in values.items() if name.startswith(prefix + ".")}
            try:
                changes[prefix] = dataclasses.replace(getattr(base, prefix), **mine)  # the stage's own validation
            except ConfigError as err:
                raise ParamsFileError(f"{path}: {prefix}.{str(err).rstrip('.')} (the {node} node refuses "
                                      "it)") from None
    rates = {node: overrides.get(node, {}).get(FEATURE_RATE, base.flow.feature_rate_hz) for node in RATE_READERS}
    (flow_node, flow_rate), (segmentation_node, segmentation_rate) = rates.items()
    if flow_rate != segmentation_rate:
        raise ParamsFileError(f"{path}: {FEATURE_RATE} is {flow_rate} for {flow_node} but {segmentation_rate} for "
                              f"{segmentation_node}, which takes the period of V(t) from it; set it once, under /**")
    if flow_rate != base.flow.feature_rate_hz:
        changes["segmentation"] = dataclasses.replace(changes["segmentation"], sample_period_s=1.0 / flow_rate)
    return dataclasses.replace(base, **changes)


def node_parameters(path: Path, namespace: str | None = None) -> dict[str, dict[str, Any]]:
    """node -> {parameter: value} the file gives it, names and types checked, later entries winning as in rcl
    (values are checked against the stages' ranges by read_front_end). An entry for a node's former name (see
    FORMER_NAMES) is read as one for its current name, as the nodes read it."""
    document = _load(path)
    if not isinstance(document, dict) or not document:
        raise ParamsFileError(f"{path}: holds no node entries; a ROS 2 parameter file looks like "
                              f"'carefulness_velocity: {{ros__parameters: {{region.magnitude_threshold: 6.0}}}}'")
    out: dict[str, dict[str, Any]] = {}
    for written, parameters in _entries(path, document, []):
        pattern = [*written[:-1], FORMER_NAMES.get(written[-1], written[-1])]
        if not any(fnmatch.fnmatchcase(n, pattern[-1]) for n in NODES):
            raise ParamsFileError(f"{path}: '{'/'.join(pattern)}' names no node of the graph "
                                  f"({', '.join(NODES)})")
        # an entry for another namespace is for another graph: the nodes ignore it, and so does this
        nodes = [n for n in NODES if _matches(pattern, n, namespace)]
        for name, value in parameters.items():
            if name == SAMPLE_PERIOD:
                raise ParamsFileError(f"{path}: {SAMPLE_PERIOD} is no longer a parameter: the segmentation node "
                                      f"takes the period of V(t) from {FEATURE_RATE} (1/15 s at 15 Hz); remove the "
                                      f"line, and set {FEATURE_RATE} under /** to change the rate")
            declared = [n for n in nodes if name in _declared(n)]
            if nodes and not declared:
                raise ParamsFileError(_unknown(path, name, nodes))
            for node in declared:
                _check_type(path, node, name, value, _declared(node)[name])
                out.setdefault(node, {})[name] = value
    return out


def with_current_names(path: Path, directory: Path) -> tuple[Path, list[str]]:
    """(`path`, []) when the file uses only current node names; else (a copy written into `directory` that uses
    the current ones, the former names it used). Only the names change: comments, layout and every value's text
    stay as they are, so rcl reads the same types. ParamsFileError on a missing file or malformed YAML."""
    text = _read(path)
    keys = _former_keys(path, text)
    if not keys:
        return path, []
    for old, start, end in sorted(keys, key=lambda k: k[1], reverse=True):
        written = text[start:end]
        at = written.rfind(old)
        text = text[:start] + written[:at] + FORMER_NAMES[old] + written[at + len(old):] + text[end:]
    directory.mkdir(parents=True, exist_ok=True)
    copy = directory / path.name
    copy.write_text(text)
    return copy, list(dict.fromkeys(old for old, _start, _end in keys))


def former_names_warning(path: Path, names: list[str]) -> str:
    """One line telling the user that `names` in `path` were read as the nodes' current names."""
    renamed = ", ".join(f"{old} as {FORMER_NAMES[old]}" for old in names)
    return (f"{path} addresses nodes by their former names; read {renamed} (rename the entries to silence this "
            "warning)")


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except FileNotFoundError:
        raise ParamsFileError(f"{path}: no such parameter file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ParamsFileError(f"{path}: cannot be read as a parameter file ({err})") from None


def _yaml_error(path: Path, err: yaml.YAMLError) -> ParamsFileError:
    mark = getattr(err, "problem_mark", None)
    where = f" at line {mark.line + 1}" if mark is not None else ""
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    return ParamsFileError(f"{path}: not valid YAML{where} ({problem})")


class _RclLoader(yaml.SafeLoader):
    """YAML as rcl types it: also 1e3 and 4e-1 are doubles (YAML 1.1, and so PyYAML, reads them as strings)."""


_RclLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def _load(path: Path) -> Any:
    try:
        return yaml.load(_read(path), Loader=_RclLoader)  # a SafeLoader
    except yaml.YAMLError as err:
        raise _yaml_error(path, err) from None


def _former_keys(path: Path, text: str) -> list[tuple[str, int, int]]:
    """(former name, start, end of the key's text) of every node entry (a key holding ros__parameters) whose last
    name token is a former node name."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as err:
        raise _yaml_error(path, err) from None
    found: list[tuple[str, int, int]] = []

    def walk(node: Any) -> None:
        if not isinstance(node, yaml.MappingNode):
            return
        for key, value in node.value:
            if not isinstance(key, yaml.ScalarNode) or key.value == PARAMETERS:
                continue
            last = str(key.value).rstrip("/").rpartition("/")[2]
            holds_parameters = isinstance(value, yaml.MappingNode) and any(
                isinstance(k, yaml.ScalarNode) and k.value == PARAMETERS for k, _v in value.value)
            if holds_parameters and last in FORMER_NAMES:
                found.append((last, key.start_mark.index, key.end_mark.index))
            walk(value)

    walk(root)
    return found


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
    for prefix in NODE_SECTIONS.get(node, ()):
        defaults = SECTION_TYPES[prefix]()
        names.update({f"{prefix}.{f.name}": getattr(defaults, f.name) for f in dataclasses.fields(defaults)})
    if node in RATE_READERS:
        names[FEATURE_RATE] = SECTION_TYPES["flow"]().feature_rate_hz
    names.pop(SAMPLE_PERIOD, None)
    return names


# Parameters of earlier releases that were removed because they lost on held-out data
RETIRED = ("segmentation.valley_depth", "segmentation.valley_samples", "segmentation.valley_rise",
           "region.follow_window", "flow.brightness_model")


def _unknown(path: Path, name: str, nodes: list[str]) -> str:
    if name in RETIRED:
        return (f"{path}: {name} was removed from the front end (it lost on held-out data); delete it from the file, "
                "the rest of the front end is as it was")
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
