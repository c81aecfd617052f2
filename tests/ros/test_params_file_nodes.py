"""io.params_file reads a parameter file as the nodes do: the same names, types, values and refusals."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from carefulness_ros.core.front_end import NODE_SECTIONS
from carefulness_ros.io.params_file import EVERY_NODE, FEATURE_RATE, PLAIN, ParamsFileError, _declared, read_front_end
from carefulness_ros.ros.behaviour_example import BehaviourExample
from carefulness_ros.ros.camera_source import CameraSourceNode
from carefulness_ros.ros.classifier import ClassifierNode
from carefulness_ros.ros.graph import NODES
from carefulness_ros.ros.optical_flow import OpticalFlowNode
from carefulness_ros.ros.segmentation import SegmentationNode
from carefulness_ros.ros.velocity import VelocityNode
from tests.ros.harness import ros

STAGE_NODES: dict[str, Any] = {"carefulness_optical_flow": OpticalFlowNode, "carefulness_velocity": VelocityNode,
                               "carefulness_segmentation": SegmentationNode}


def _args(params: Path | None = None, namespace: str = "") -> list[str]:
    args = ["test", "--ros-args"]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    return args + (["--params-file", str(params)] if params else [])


def test_the_table_of_parameters_is_what_the_nodes_declare() -> None:
    classes: dict[str, Any] = {**STAGE_NODES, "carefulness_classifier": ClassifierNode,
                               "carefulness_camera_source": CameraSourceNode,
                               "carefulness_behaviour_example": BehaviourExample}
    assert set(classes) == set(PLAIN) and set(NODE_SECTIONS) <= set(PLAIN)
    with ros(_args()) as h:
        for name, cls in classes.items():
            node = h.add(cls(context=h.context))
            assert node.get_name() == name
            declared = {p: node.get_parameter(p).value for p in node._parameters}
            expected = _declared(name)
            assert set(declared) == set(expected), name
            assert {p: type(v) for p, v in declared.items()} == {p: type(v) for p, v in expected.items()}, name
            # what takes effect only at start-up is read-only, so `ros2 param set` cannot pretend to change it
            read_only = {p for p in declared if node.describe_parameter(p).read_only} - set(EVERY_NODE)
            assert read_only == set(PLAIN[name]) | ({FEATURE_RATE} & set(declared)), name
    assert set(EVERY_NODE) <= set(declared)
    assert set(PLAIN) == {*NODES, "carefulness_behaviour_example"}  # the launcher's table names the same nodes


def _stage_configs(h: Any) -> dict[str, Any]:
    out = {}
    for name, cls in STAGE_NODES.items():
        node = h.add(cls(context=h.context))
        out[name] = node._params.config
        if name == "carefulness_segmentation":
            out["early"] = node._early_params.config
    return out


FILE = """
/**:
  ros__parameters:
    region.magnitude_threshold: 9.0
    flow.feature_rate_hz: 10.0
    use_sim_time: false
carefulness_velocity:
  ros__parameters:
    region:
      release_threshold: 2.0
    region.min_component_area: 90
/robot1/carefulness_segmentation:
  ros__parameters:
    segmentation.tau: 6.5
/**/carefulness_segmentation:
  ros__parameters: {segmentation.min_duration_s: 0.75, early.period_s: 0.3}
carefulness_optical_flow:
  ros__parameters: {flow.method: dis, image_transport: raw, flow.brightness_compensation: false}
"""


@pytest.mark.parametrize("namespace", ["", "/robot1"])
def test_a_file_gives_the_nodes_configuration(tmp_path: Path, namespace: str) -> None:
    params = tmp_path / "params.yaml"
    params.write_text(FILE)
    config = read_front_end(params, namespace=namespace)
    with ros(_args(params, namespace)) as h:
        nodes = _stage_configs(h)
    assert (nodes["carefulness_optical_flow"], nodes["carefulness_velocity"], nodes["carefulness_segmentation"]) == (
        config.flow, config.region, config.segmentation)
    # relative node names are the root namespace's; /robot1/... and /**/... entries reach /robot1's nodes
    assert (config.region.release_threshold, config.segmentation.tau) == ((2.0, 5.25) if not namespace else
                                                                          (3.0, 6.5))
    assert config.region.magnitude_threshold == 9.0 and config.segmentation.min_duration_s == 0.75
    assert nodes["carefulness_optical_flow"].feature_rate_hz == 10.0 and config.segmentation.sample_period_s == 0.1


@pytest.mark.parametrize("line", ["region.magnitude_threshold: 9", "region.min_component_area: 90.0",
                                  "region.magnitude_threshold: -1.0", "region.region_speed: mean",
                                  "region.release_threshold: 9.0"])
def test_a_value_the_node_refuses_is_refused(tmp_path: Path, line: str) -> None:
    params = tmp_path / "params.yaml"
    params.write_text(f"carefulness_velocity:\n  ros__parameters:\n    {line}\n")
    with pytest.raises(ParamsFileError, match=re.escape(line.split(":", maxsplit=1)[0])):
        read_front_end(params)
    with ros(_args(params)) as h, pytest.raises(Exception):  # noqa: B017 - rclpy's and the stage's exceptions
        h.add(VelocityNode(context=h.context))
