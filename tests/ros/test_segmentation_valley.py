"""The segmentation node with the valley rule: declared with its range, and two movements a background glues."""

from __future__ import annotations

import pytest
from carefulness_msgs.msg import MotionSegment, TangentialVelocity
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from carefulness_ros.ros import qos
from carefulness_ros.ros.segmentation import SegmentationNode
from tests.ros.harness import ros

NS = 1_000_000_000
pytestmark = pytest.mark.ros


def test_valley_parameters_are_declared_and_checked() -> None:
    with ros() as h:
        node = h.add(SegmentationNode(context=h.context))
        d = node.describe_parameter("segmentation.valley_depth")
        assert "valley" in d.description and d.type == ParameterType.PARAMETER_DOUBLE
        assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 1.0)
        assert node.describe_parameter("segmentation.valley_samples").type == ParameterType.PARAMETER_INTEGER
        refused = node.set_parameters([Parameter("segmentation.valley_depth", Parameter.Type.DOUBLE, 1.5)])[0]
        assert not refused.successful and "valley_depth" in refused.reason


def test_the_node_cuts_two_movements_at_the_valley_between_them() -> None:
    with ros(["test", "--ros-args", "-p", "segmentation.valley_depth:=0.45"]) as h:
        h.add(SegmentationNode(context=h.context))
        out = h.collect(MotionSegment, "carefulness/segments", qos.STAGE)
        pub = h.publisher(TangentialVelocity, "carefulness/velocity", qos.STAGE)
        # the arm at 60 px/s twice, someone behind it at 10-12 px/s between: V never falls below tau
        speeds = [0.1] * 5 + [60.0] * 20 + [12.0] * 4 + [10.0] + [12.0] * 6 + [60.0] * 20 + [0.1] * 5
        h.publish_speeds(pub, speeds)
        assert h.spin_until(lambda: len(out) >= 2)
        first, second = out[:2]
        assert first.end.sec * NS + first.end.nanosec == 29 * NS // 15  # the valley's lowest sample
        assert second.start.sec * NS + second.start.nanosec == 29 * NS // 15
        assert (len(first.speed), len(second.speed)) == (25, 27)
