"""segmentation node: V(t) in, movements (MotionSegment) out when they end."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

from carefulness_msgs.msg import MotionSegment, TangentialVelocity
from rclpy.node import Node

from carefulness_ros.core.segmentation import SegmentationConfig, Segmenter
from carefulness_ros.io.images import stamp_ns
from carefulness_ros.ros import qos
from carefulness_ros.ros.convert import segment_to_msg
from carefulness_ros.ros.diagnostics import StageMonitor
from carefulness_ros.ros.params import StageParameters
from carefulness_ros.ros.spin import main_for


class SegmentationNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("segmentation", **kwargs)
        self._params = StageParameters(self, SegmentationConfig, "segmentation", on_change=self._rebuild)
        self._stage = Segmenter(self._params.config)
        self._invalid = 0
        self._pub = self.create_publisher(MotionSegment, "carefulness/segments", qos.STAGE)
        self.create_subscription(TangentialVelocity, "carefulness/velocity", self._on_velocity, qos.STAGE)
        self._monitor = StageMonitor(self, "segmentation", lambda: {
            "invalid_samples": self._invalid, **dataclasses.asdict(self._stage.counters)})

    def _rebuild(self, config: SegmentationConfig) -> None:
        self._stage = Segmenter(config)

    def _on_velocity(self, msg: TangentialVelocity) -> None:
        t0 = time.perf_counter()
        speed = float(msg.speed)
        if not math.isfinite(speed) or speed < 0:
            self._invalid += 1
            self._monitor.warn("invalid", f"velocity sample with speed={speed} read as rest")
            speed = 0.0
        segment = self._stage.update(stamp_ns(msg.header), speed)
        if segment is not None:
            self._pub.publish(segment_to_msg(segment, msg.header.frame_id))
            self.get_logger().debug(f"segment {segment.sequence}: {segment.duration_s:.2f} s")
        self._monitor.processed(time.perf_counter() - t0)


main = main_for(SegmentationNode)

if __name__ == "__main__":
    main()
