"""A ROS 2 parameter file read into the front end's configuration (tests/ros/test_params_file_nodes.py checks
the same files against the nodes themselves)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from carefulness_ros.core.front_end import NODE_SECTIONS, SECTION_TYPES, FrontEndConfig, differences, preset
from carefulness_ros.io.params_file import (
    FORMER_NAMES,
    SAMPLE_PERIOD,
    ParamsFileError,
    former_names_warning,
    read_front_end,
    resolve_front_end,
    with_current_names,
)


def _file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return path


def test_a_file_overrides_the_base_front_end(tmp_path: Path) -> None:
    path = _file(tmp_path, """
/**:
  ros__parameters:
    segmentation.tau: 7.5
carefulness_velocity:
  ros__parameters:
    region: {magnitude_threshold: 25.0}
carefulness_optical_flow:
  ros__parameters: {flow.method: dis, image_transport: compressed}
carefulness_classifier:
  ros__parameters: {model: models/elsewhere}
""")
    config = read_front_end(path, base=preset("paper"))
    assert differences(preset("paper"), config) == [("flow.method", "farneback", "dis"),
                                                       ("region.magnitude_threshold", 20.0, 25.0),
                                                       ("segmentation.tau", 5.25, 7.5)]
    assert read_front_end(path).region.release_threshold == FrontEndConfig().region.release_threshold


def test_every_field_of_every_stage_is_a_parameter(tmp_path: Path) -> None:
    """Generic over the dataclasses: a file setting every field to its default changes nothing."""
    lines = []
    for node, sections in NODE_SECTIONS.items():
        lines += [f"{node}:", "  ros__parameters:"]
        for prefix in sections:
            defaults = SECTION_TYPES[prefix]()
            for f in dataclasses.fields(defaults):
                if f"{prefix}.{f.name}" == SAMPLE_PERIOD:  # derived from flow.feature_rate_hz, not a parameter
                    continue
                value = getattr(defaults, f.name)
                text = ("true" if value else "false") if isinstance(value, bool) else repr(value)
                lines.append(f"    {prefix}.{f.name}: {text}")
    assert read_front_end(_file(tmp_path, "\n".join(lines) + "\n")) == FrontEndConfig()


@pytest.mark.parametrize(("text", "says"), [
    ("carefulness_velocity:\n  ros__parameters:\n    region.magnitude_treshold: 9.0\n",
     "region.magnitude_treshold is not a parameter of carefulness_velocity; did you mean region.magnitude_threshold?"),
    ("/**:\n  ros__parameters:\n    flow.speed: 9.0\n", "flow.speed is not a parameter of any node of the graph"),
    ("carefulness_velocty:\n  ros__parameters:\n    region.magnitude_threshold: 9.0\n",
     "'carefulness_velocty' names no node of the graph (carefulness_optical_flow, carefulness_velocity"),
    ("carefulness_velocity:\n  ros__parameters:\n    region.magnitude_threshold: 9\n",
     "carefulness_velocity's region.magnitude_threshold must be a floating-point number, not 9 (write 9.0"),
    ("velocity:\n  ros__parameters:\n    region.min_component_area: big\n",  # a former name: the node's messages
     "carefulness_velocity's region.min_component_area must be an integer, not 'big'"),
    ("carefulness_optical_flow:\n  ros__parameters:\n    flow.brightness_compensation: 1\n",
     "flow.brightness_compensation must be a boolean"),
    ("carefulness_velocity:\n  ros__parameters:\n    region.magnitude_threshold: -1.0\n",
     "region.magnitude_threshold=-1.0 is below its minimum"),
    ("carefulness_optical_flow:\n  ros__parameters:\n    flow.method: lucas\n",
     "flow.method='lucas' is not one of farneback, dis"),
    ("carefulness_velocity:\n  ros__parameters:\n    region.release_threshold: 9.0\n",
     "region.release_threshold=9.0 must not exceed magnitude_threshold=6.0"),
    ("carefulness_velocity:\n  ros__parameters: [1, 2]\n", "ros__parameters must be a mapping"),
    ("carefulness_velocity:\n  ros__parameters:\n    region.magnitude_threshold: [1.0\n", "not valid YAML at line"),
    ("carefulness_optical_flow:\n  ros__parameters:\n    flow.feature_rate_hz: 10.0\n",
     "flow.feature_rate_hz is 10.0 for carefulness_optical_flow but 15.0 for carefulness_segmentation, which takes the "
     "period of V(t) from it; set it once, under /**"),
    ("carefulness_segmentation:\n  ros__parameters:\n    segmentation.sample_period_s: 0.1\n",
     "segmentation.sample_period_s is no longer a parameter: the segmentation node takes the period of V(t) from "
     "flow.feature_rate_hz"),
    ("", "holds no node entries"),
    ("segmentation:\n  ros__parameters:\n    segmentation.valley_depth: 0.45\n",
     "segmentation.valley_depth was removed from the front end (it lost on held-out data); delete it"),
    ("ros__parameters: {segmentation.tau: 6.0}\n", "must sit under a node name"),
])
def test_a_bad_file_is_one_sentence_naming_the_file_and_the_parameter(tmp_path: Path, text: str, says: str) -> None:
    path = _file(tmp_path, text)
    with pytest.raises(ParamsFileError) as err:
        read_front_end(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and says in message and "\n" not in message


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ParamsFileError, match=r"nope\.yaml: no such parameter file"):
        read_front_end(tmp_path / "nope.yaml")


def test_an_entry_for_another_namespace_is_left_to_that_graph(tmp_path: Path) -> None:
    path = _file(tmp_path, "/robot2/carefulness_velocity:\n  ros__parameters:\n    region.magnitude_threshold: 9.0\n")
    assert read_front_end(path, namespace="/robot1") == FrontEndConfig()
    assert read_front_end(path, namespace="/robot2").region.magnitude_threshold == 9.0
    assert read_front_end(path).region.magnitude_threshold == 9.0  # offline: any namespace


def test_the_resolver_puts_the_file_over_the_base_and_the_flow_method_last(tmp_path: Path) -> None:
    path = _file(tmp_path, "carefulness_optical_flow:\n  ros__parameters: {flow.method: dis, flow.change_gate: 4.0}\n")
    resolved = resolve_front_end(preset("paper"), path, "farneback")
    assert resolved.flow.method == "farneback" and resolved.flow.change_gate == 4.0
    assert resolved.region == preset("paper").region
    assert resolve_front_end(preset("paper")) == preset("paper")
    assert resolve_front_end(FrontEndConfig(), None, "dis").flow.method == "dis"


def test_provisional_label_timing_is_part_of_the_front_end(tmp_path: Path) -> None:
    path = _file(tmp_path, "carefulness_segmentation:\n  ros__parameters: {early.period_s: 0.4}\n")
    assert read_front_end(path).early.period_s == 0.4


def test_the_feature_rate_given_once_sets_the_period_of_v_t(tmp_path: Path) -> None:
    path = _file(tmp_path, "/**:\n  ros__parameters: {flow.feature_rate_hz: 10.0}\n")
    config = read_front_end(path)
    assert config.flow.feature_rate_hz == 10.0 and config.segmentation.sample_period_s == 0.1
    both = _file(tmp_path, "carefulness_optical_flow:\n  ros__parameters: {flow.feature_rate_hz: 10.0}\n"
                           "carefulness_segmentation:\n  ros__parameters: {flow.feature_rate_hz: 10.0}\n")
    assert read_front_end(both) == config
    # without it, the offline default stays bit for bit what it was
    tau = _file(tmp_path, "carefulness_segmentation:\n  ros__parameters: {segmentation.tau: 6.0}\n")
    untouched = read_front_end(tau)
    assert untouched.segmentation.sample_period_s == FrontEndConfig().segmentation.sample_period_s == 1.0 / 15.0


OLD = """# a parameter file of the previous release
/**:
  ros__parameters: {use_sim_time: false}
optical_flow:
  ros__parameters:
    flow.method: dis     # cheaper
    flow.change_gate: 4.0
"/robot1/velocity": {ros__parameters: {region.magnitude_threshold: 7.5}}
robot2:
  segmentation:
    ros__parameters: {segmentation.tau: 6.0, early.period_s: 4e-1}
classifier: {ros__parameters: {model: segmentation/velocity}}
"""


def test_entries_for_former_node_names_are_read_as_the_current_names(tmp_path: Path) -> None:
    old = _file(tmp_path, OLD)
    renamed = tmp_path / "renamed.yaml"
    text = OLD
    for former, current in FORMER_NAMES.items():
        text = text.replace(f"{former}:", f"{current}:").replace(f"/{former}\"", f"/{current}\"")
    renamed.write_text(text)
    assert read_front_end(old) == read_front_end(renamed)
    assert read_front_end(old, namespace="/robot1").region.magnitude_threshold == 7.5
    assert read_front_end(old, namespace="/robot2").segmentation.tau == 6.0


def test_a_copy_with_the_current_names_changes_nothing_else(tmp_path: Path) -> None:
    old = _file(tmp_path, OLD)
    copy, former = with_current_names(old, tmp_path / "scratch")
    assert former == ["optical_flow", "velocity", "segmentation", "classifier"]
    assert copy.parent == tmp_path / "scratch" and old.read_text() == OLD  # the user's file is left as it is
    expected = (OLD.replace("\noptical_flow:", "\ncarefulness_optical_flow:")
                .replace('"/robot1/velocity"', '"/robot1/carefulness_velocity"')
                .replace("  segmentation:\n", "  carefulness_segmentation:\n")
                .replace("classifier: {", "carefulness_classifier: {"))
    assert copy.read_text() == expected  # comments, layout and values (4e-1, the model path) as written
    warning = former_names_warning(old, former)
    assert "optical_flow as carefulness_optical_flow" in warning and "\n" not in warning
    current = _file(tmp_path, "carefulness_velocity:\n  ros__parameters: {region.magnitude_threshold: 7.5}\n")
    assert with_current_names(current, tmp_path / "unused") == (current, [])
    assert not (tmp_path / "unused").exists()
    with pytest.raises(ParamsFileError, match="no such parameter file"):
        with_current_names(tmp_path / "nope.yaml", tmp_path / "scratch")
