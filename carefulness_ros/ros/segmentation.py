"""carefulness_segmentation node: V(t) in, movements out when they end (and the open one while it lasts).

carefulness/segments carries each finished movement. carefulness/open_segment carries, every early.period_s
of stamp time once early.min_elapsed_s of movement has passed, the movement under way as seen so far (the
classifier answers with provisional labels), and a notice with no samples when an open movement was
aborted, so no provisional series is left without an end.

The period of V(t) is not a parameter of its own: the node reads the optical flow node's flow.feature_rate_hz
(give both the same value, e.g. under /** in a parameter file) and warns when the samples' spacing says otherwise.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from typing import Any

import numpy as np
from carefulness_msgs.msg import MotionSegment, TangentialVelocity
from rclpy.node import Node

from carefulness_ros.core.early import ANY_SERIES, Cancellation, EarlyConfig, EarlyEvent, EarlyRecognition
from carefulness_ros.core.flow import FlowConfig
from carefulness_ros.core.segmentation import SegmentationConfig, Segmenter, readable_speed
from carefulness_ros.io.images import stamp_ns
from carefulness_ros.ros import qos
from carefulness_ros.ros.convert import early_to_msg, segment_to_msg
from carefulness_ros.ros.diagnostics import StageMonitor
from carefulness_ros.ros.params import StageParameters, declare_field
from carefulness_ros.ros.spin import main_for

# V(t)'s spacing is checked over this many samples: their median dt further than RATE_TOLERANCE from the period
# 1 / flow.feature_rate_hz means another rate upstream (or a camera slower than it)
RATE_CHECK_SAMPLES = 15
RATE_TOLERANCE = 0.25


class SegmentationNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("carefulness_segmentation", **kwargs)
        self._rate = declare_field(self, FlowConfig, "flow", "feature_rate_hz", "Rate of the V(t) series this node "
                                   "receives: the optical flow node's flow.feature_rate_hz, of which the period of "
                                   "V(t) is the inverse; give both nodes the same value (e.g. under /**) [Hz]")
        self._params = StageParameters(self, SegmentationConfig, "segmentation", on_change=self._rebuild,
                                       fixed={"sample_period_s": 1.0 / self._rate})
        self._spacing: deque[float] = deque(maxlen=RATE_CHECK_SAMPLES)
        self._early_params = StageParameters(self, EarlyConfig, "early", on_change=self._rebuild_early)
        self._stage = Segmenter(self._params.config)
        self._early = EarlyRecognition(self._early_params.config)
        self._restart_notice: Cancellation | None = None  # held until the classifier is there to hear it
        self._invalid = 0
        self._notices = 0
        self._pub = self.create_publisher(MotionSegment, "carefulness/segments", qos.STAGE)
        self._open_pub = self.create_publisher(MotionSegment, "carefulness/open_segment", qos.STAGE)
        self.create_subscription(TangentialVelocity, "carefulness/velocity", self._on_velocity, qos.STAGE)
        self._monitor = StageMonitor(self, "segmentation", lambda: {
            "invalid_samples": self._invalid, "open_segment_messages": self._notices,
            **dataclasses.asdict(self._stage.counters)})

    def _rebuild(self, config: SegmentationConfig) -> None:
        self._stage = Segmenter(config)  # the open movement is dropped: the next sample cancels its series

    def _rebuild_early(self, config: EarlyConfig) -> None:
        self._early = EarlyRecognition(config)  # announces itself: any series open downstream is cancelled

    def _on_velocity(self, msg: TangentialVelocity) -> None:
        t0 = time.perf_counter()
        speed, speed_all = float(msg.speed), float(msg.speed_all)
        if readable_speed(speed) != speed or readable_speed(speed_all) != speed_all:
            self._invalid += 1
            self._monitor.warn("invalid", f"velocity sample with speed={speed}, speed_all={speed_all} read as rest")
            speed, speed_all = readable_speed(speed), readable_speed(speed_all)
        self._check_rate(float(msg.dt))
        segment = self._stage.update(stamp_ns(msg.header), speed, speed_all)
        if segment is not None:
            self._pub.publish(segment_to_msg(segment, msg.header.frame_id))  # first: the final label waits for it
            self.get_logger().debug(f"segment {segment.sequence}: {segment.duration_s:.2f} s")
        self._publish_early(self._early.update(stamp_ns(msg.header), self._stage.open_segment, segment),
                            msg.header.frame_id)
        self._monitor.processed(time.perf_counter() - t0)

    def _check_rate(self, dt: float) -> None:
        if not dt > 0:
            return
        self._spacing.append(dt)
        if len(self._spacing) < RATE_CHECK_SAMPLES or self._stage.counters.samples % RATE_CHECK_SAMPLES:
            return
        spacing = float(np.median(self._spacing))
        if abs(spacing * self._rate - 1.0) > RATE_TOLERANCE:
            self._monitor.warn("rate", f"V(t) arrives every {spacing * 1e3:.0f} ms, but flow.feature_rate_hz here is "
                               f"{self._rate:g} Hz ({1e3 / self._rate:.0f} ms): the camera or the optical flow node is "
                               "slower than that rate, or this node was not given the optical flow node's "
                               "flow.feature_rate_hz", period_s=30.0)

    def _publish_early(self, events: list[EarlyEvent], frame_id: str) -> None:
        if self._restart_notice is not None:
            events = [self._restart_notice, *events]
            self._restart_notice = None
        for event in events:
            if (isinstance(event, Cancellation) and event.start_ns == ANY_SERIES
                    and self._open_pub.get_subscription_count() == 0):
                self._restart_notice = event  # a restart notice nobody hears cannot close a stale series
                continue
            self._open_pub.publish(early_to_msg(event, frame_id, self._stage.config.sample_period_s))
            self._notices += 1


main = main_for(SegmentationNode)

if __name__ == "__main__":
    main()
