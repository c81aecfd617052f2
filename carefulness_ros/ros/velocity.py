"""carefulness_velocity node: flow fields in, tangential velocity V(t) of the moving region out."""

from __future__ import annotations

import time
from typing import Any

from carefulness_msgs.msg import FlowField, TangentialVelocity
from rclpy.node import Node
from sensor_msgs.msg import Image

from carefulness_ros.core.velocity import RegionConfig, VelocityStage
from carefulness_ros.io.errors import ImageError
from carefulness_ros.ros import qos
from carefulness_ros.ros.convert import msg_to_flow, velocity_to_msg
from carefulness_ros.ros.diagnostics import StageMonitor
from carefulness_ros.ros.params import StageParameters
from carefulness_ros.ros.spin import main_for


class VelocityNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("carefulness_velocity", **kwargs)
        self._params = StageParameters(self, RegionConfig, "region", on_change=self._rebuild)
        self._stage = VelocityStage(self._params.config)
        self._counters = {"invalid_flows": 0, "backwards_resets": 0}
        self._last_ns: int | None = None
        self._pub = self.create_publisher(TangentialVelocity, "carefulness/velocity", qos.STAGE)
        self._mask_pub = self.create_publisher(Image, "carefulness/debug/moving_region", qos.DEBUG)
        self.create_subscription(FlowField, "carefulness/flow", self._on_flow, qos.STAGE)
        self._monitor = StageMonitor(self, "velocity", lambda: {
            **self._counters, "stage_samples": self._stage.counters.samples,
            "stage_invalid_non_finite": self._stage.counters.non_finite_flows})

    def _rebuild(self, config: RegionConfig) -> None:
        self._stage = VelocityStage(config)

    def _on_flow(self, msg: FlowField) -> None:
        t0 = time.perf_counter()
        try:
            stamp, flow, dt = msg_to_flow(msg)
        except ImageError as err:
            self._counters["invalid_flows"] += 1
            self._monitor.warn("invalid", f"dropped a flow field: {err}")
            return
        if self._last_ns is not None and stamp <= self._last_ns:
            self._counters["backwards_resets"] += 1
            self._stage.reset()
        self._last_ns = stamp
        non_finite = self._stage.counters.non_finite_flows
        sample = self._stage.update(stamp, flow, dt)
        if self._stage.counters.non_finite_flows > non_finite:
            self._monitor.warn("nonfinite", "a flow field held NaN/inf values; they were read as no motion "
                               "(count in /diagnostics as stage_invalid_non_finite)")
        self._pub.publish(velocity_to_msg(sample, msg.header.frame_id))
        if self._mask_pub.get_subscription_count() > 0 and self._stage.mask is not None:
            mask = self._stage.mask * 255  # the region this sample's speed was read from
            out = Image(height=mask.shape[0], width=mask.shape[1], encoding="mono8", step=mask.shape[1])
            out.header = msg.header
            out.data = mask.tobytes()
            self._mask_pub.publish(out)
        self._monitor.processed(time.perf_counter() - t0)


main = main_for(VelocityNode)

if __name__ == "__main__":
    main()
