"""docs/foxglove_layout.json shows what the graph publishes: every panel's topic and field exists."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from rclpy.parameter import Parameter

from carefulness_ros.core.segmentation import SegmentationConfig
from carefulness_ros.ros.camera_source import CameraSourceNode
from carefulness_ros.ros.classifier import ClassifierNode
from carefulness_ros.ros.optical_flow import OpticalFlowNode
from carefulness_ros.ros.segmentation import SegmentationNode
from carefulness_ros.ros.velocity import VelocityNode
from tests.conftest import REPO
from tests.ros.harness import ros

pytestmark = pytest.mark.ros
LAYOUT = json.loads((REPO / "docs" / "foxglove_layout.json").read_text())


def _panels(tree: Any) -> list[str]:
    return [tree] if isinstance(tree, str) else [*_panels(tree["first"]), *_panels(tree["second"])]


def _paths(config: dict[str, Any]) -> list[str]:
    """The message paths (topic.field...) and topics a panel shows."""
    if "imageMode" in config:
        return [config["imageMode"]["imageTopic"]]
    if "topicPath" in config:
        return [config["topicPath"]]
    return [p["value"] for p in config["paths"]]


def test_the_layout_shows_topics_and_fields_the_graph_publishes(random_model: Path) -> None:
    assert sorted(_panels(LAYOUT["layout"])) == sorted(LAYOUT["configById"])
    with ros() as h:
        nodes = [h.add(cls(context=h.context)) for cls in (CameraSourceNode, OpticalFlowNode, VelocityNode,
                                                            SegmentationNode)]
        nodes.append(h.add(ClassifierNode(context=h.context, parameter_overrides=[
            Parameter("model", value=str(random_model))])))
        published: dict[str, Any] = {p.topic_name: p.msg_type for n in nodes for p in n.publishers}
    shown, references = set(), []
    for panel, config in LAYOUT["configById"].items():
        for path in _paths(config):
            if re.fullmatch(r"[0-9.]+", path):
                references.append(float(path))
                continue
            topic, _, fields = path.partition(".")
            assert topic in published, (panel, topic)
            shown.add(topic)
            msg_type = published[topic]
            for name in [f.removesuffix("[:]") for f in fields.split(".") if f]:
                assert name in msg_type.get_fields_and_field_types(), (panel, path)
            if panel.startswith("Image!"):
                assert published[topic].__name__ == "Image", panel
    assert references == [SegmentationConfig().tau]  # tau, as a reference line
    assert {"/camera/image_raw", "/carefulness/debug/flow_image", "/carefulness/velocity", "/carefulness/segments",
            "/carefulness/labels"} <= shown
