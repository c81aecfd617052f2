"""carefulness_optical_flow node: camera images in (raw or compressed), dense flow in px/s out at 15 Hz."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import deque
from typing import Any

import cv2
import numpy as np
from carefulness_msgs.msg import FlowField
from rclpy.node import Node
from sensor_msgs.msg import CompressedImage, Image

from carefulness_ros.core.flow import FlowConfig, OpticalFlowStage
from carefulness_ros.io.errors import ImageError
from carefulness_ros.io.images import message_to_gray, stamp_ns
from carefulness_ros.ros import qos
from carefulness_ros.ros.convert import flow_to_msg
from carefulness_ros.ros.diagnostics import StageMonitor
from carefulness_ros.ros.graph import RELIABILITIES, TRANSPORTS
from carefulness_ros.ros.params import StageParameters, declare
from carefulness_ros.ros.spin import main_for

# Kept (15 Hz) camera frames that may wait for the flow worker. A camera (or its host) that stalls for a few
# periods then delivers the frames it held back as one burst, faster than the worker can take them: measured,
# a 160 ms stall upstream followed by 5 frames within 20 ms, 3 of them kept. Four absorb a stall of about
# a quarter of a second; the worker then catches up at about twice real time.
PENDING_FRAMES = 4
# With no camera frame yet after this long, the node looks for the camera on the other transport and says so.
TRANSPORT_HINT_S = 5.0


def flow_to_bgr(flow: np.ndarray, full_scale: float = 200.0) -> np.ndarray:
    """Colour-coded flow: hue is direction, brightness is speed (saturating at `full_scale` px/s)."""
    flow = np.asarray(flow, np.float32)
    mag, ang = cv2.cartToPolar(flow[..., 0], flow[..., 1], angleInDegrees=True)
    hsv = np.empty((*flow.shape[:2], 3), np.uint8)
    hsv[..., 0] = (ang / 2).astype(np.uint8)
    hsv[..., 1] = 255
    hsv[..., 2] = np.clip(mag * (255.0 / full_scale), 0, 255).astype(np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


class OpticalFlowNode(Node):
    """Newest frame wins: frames arriving while one is being processed replace it, and are counted."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("carefulness_optical_flow", **kwargs)
        transport = declare(self, "image_transport", "raw", "How camera images arrive, as image_transport names it: "
                            "raw (sensor_msgs/Image on camera/image_raw) or compressed (CompressedImage on "
                            "camera/image_raw/compressed); remap camera/image_raw to move both",
                            choices=TRANSPORTS, former={"auto": "raw"})
        reliability = declare(self, "camera_reliability", "best_effort", "QoS reliability of the camera "
                              "subscription: best_effort (camera drivers' default; a reliable driver serves it too) or "
                              "reliable (large frames a reliable driver resends instead of losing them; a best-effort "
                              "driver serves nothing to it)", choices=RELIABILITIES)
        self._frame_id = declare(self, "frame_id", "", "frame_id of the outputs (empty: the camera's)")
        depth = declare(self, "camera_queue_depth", 1, "Camera frames the subscription holds while this node is "
                        "busy: 1, live, keeps only the newest; through-ROS evaluation sets 10, so that a loaded "
                        "machine does not lose frames a recorded bag holds", low=1, high=100)
        self._params = StageParameters(self, FlowConfig, "flow", on_change=self._rebuild,
                                       read_only=("feature_rate_hz",))  # the segmentation node reads it at start-up
        self._stage = OpticalFlowStage(self._params.config)
        self._counters = {"frames": 0, "dropped_superseded": 0, "invalid_images": 0, "errors": 0}
        self._pub = self.create_publisher(FlowField, "carefulness/flow", qos.STAGE)
        self._debug = self.create_publisher(Image, "carefulness/debug/flow_image", qos.DEBUG)
        self._transport = transport
        self._camera = qos.camera_topic(self, transport)
        self.create_subscription(Image if transport == "raw" else CompressedImage, self._camera, self._on_image,
                                 qos.camera_in(depth, reliability))
        self._hint_timer = self.create_timer(TRANSPORT_HINT_S, self._hint_transport)
        self._monitor = StageMonitor(self, "optical flow", self._all_counters)
        self._lock = threading.Condition()
        # kept frames waiting for the worker (see PENDING_FRAMES); beyond that the oldest is dropped
        self._pending: deque[Any] = deque()
        self._running = True
        self._worker = threading.Thread(target=self._work, name="optical_flow", daemon=True)
        self._worker.start()

    def _all_counters(self) -> dict[str, int]:
        return {**self._counters, **{f"stage_{k}": v for k, v in dataclasses.asdict(self._stage.counters).items()}}

    def _hint_transport(self) -> None:
        if self._counters["frames"]:
            self._hint_timer.cancel()
            return
        other = next(t for t in TRANSPORTS if t != self._transport)
        elsewhere = qos.camera_topic(self, other)
        if self.count_publishers(self._camera) == 0 and self.count_publishers(elsewhere) > 0:
            self._monitor.warn("transport", f"no camera images: nothing publishes {self._camera}, but {elsewhere} "
                               f"has a publisher; set image_transport: {other}", period_s=30.0)

    def _rebuild(self, config: FlowConfig) -> None:
        with self._lock:
            self._stage = OpticalFlowStage(config)

    def _on_image(self, msg: Any) -> None:
        self._counters["frames"] += 1
        stamp = stamp_ns(msg.header)
        if not self._stage.accepts(stamp):
            self._stage.skip()
            return
        with self._lock:
            if len(self._pending) == PENDING_FRAMES:
                self._pending.popleft()
                self._counters["dropped_superseded"] += 1
                self._monitor.warn("superseded", "optical flow cannot keep up: frames are being replaced by newer "
                                   "ones (count in /diagnostics)")
            self._pending.append(msg)
            self._lock.notify()

    def _work(self) -> None:
        while True:
            with self._lock:
                while not self._pending and self._running:
                    self._lock.wait(0.5)
                if not self._running:
                    return
                msg = self._pending.popleft()
                stage = self._stage
            try:
                self._process(stage, msg)
            except Exception as err:  # the worker must outlive one bad frame
                if not self.context.ok():
                    return  # SIGTERM shut the context down while this frame was being published
                self._counters["errors"] += 1
                self.get_logger().error(f"optical flow failed on a frame and skipped it: {err!r}")

    def _process(self, stage: OpticalFlowStage, msg: Any) -> None:
        t0 = time.perf_counter()
        try:
            gray = message_to_gray(msg)
        except ImageError as err:
            self._counters["invalid_images"] += 1
            self._monitor.warn("invalid", f"dropped a camera image: {err}")
            return
        stamp = stamp_ns(msg.header)
        sample = stage.update(stamp, gray)
        if sample is None:
            return
        # NaN/inf in the field are counted and cleaned once, by the velocity stage that receives it
        frame_id = self._frame_id or msg.header.frame_id
        self._pub.publish(flow_to_msg(sample, frame_id))
        if self._debug.get_subscription_count() > 0:
            debug = flow_to_bgr(sample.flow)
            out = Image(height=debug.shape[0], width=debug.shape[1], encoding="bgr8", step=debug.shape[1] * 3)
            out.header = msg.header
            out.data = debug.tobytes()
            self._debug.publish(out)
        self._monitor.processed(time.perf_counter() - t0)

    def close(self) -> None:
        with self._lock:
            self._running = False
            self._lock.notify()
        self._worker.join(timeout=2.0)


main = main_for(OpticalFlowNode)

if __name__ == "__main__":
    main()
