"""/diagnostics from every node: rate, processing time and drop counters, once a second."""

from __future__ import annotations

import time
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import QoSProfile


class StageMonitor:
    """Counts processed messages and their processing time; publishes a DiagnosticStatus each second."""

    def __init__(self, node: Node, name: str, counters: Callable[[], dict[str, int]]) -> None:
        self._node = node
        self._name = f"{node.get_fully_qualified_name()}: {name}"
        self._counters = counters
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", QoSProfile(depth=10))
        self._count = 0
        self._busy = 0.0
        self._max = 0.0
        self._last_drops = 0
        self._window_start = time.monotonic()
        self._throttle: dict[str, float] = {}
        node.create_timer(1.0, self._publish)

    def processed(self, seconds: float) -> None:
        """Record one processed message (processing time measured by the caller)."""
        self._count += 1
        self._busy += seconds
        self._max = max(self._max, seconds)

    def warn(self, key: str, text: str, period_s: float = 5.0) -> None:
        """A throttled warning: at most one per `key` every `period_s`."""
        now = time.monotonic()
        if now - self._throttle.get(key, -1e9) >= period_s:
            self._throttle[key] = now
            self._node.get_logger().warning(text)

    def _publish(self) -> None:
        now = time.monotonic()
        elapsed = max(now - self._window_start, 1e-6)
        counters = self._counters()
        drops = sum(v for k, v in counters.items() if "drop" in k or "invalid" in k)
        status = DiagnosticStatus(name=self._name, hardware_id="carefulness_ros")
        if drops > self._last_drops:
            status.level = DiagnosticStatus.WARN
            status.message = f"{drops - self._last_drops} dropped in the last {elapsed:.1f} s"
        else:
            status.level, status.message = DiagnosticStatus.OK, "ok"
        mean_ms = self._busy / self._count * 1e3 if self._count else 0.0
        values = {"rate_hz": f"{self._count / elapsed:.2f}", "processing_ms_mean": f"{mean_ms:.2f}",
                  "processing_ms_max": f"{self._max * 1e3:.2f}", **{k: str(v) for k, v in counters.items()}}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)
        self._count, self._busy, self._max, self._window_start = 0, 0.0, 0.0, now
        self._last_drops = drops
