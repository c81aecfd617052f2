"""The publishing end of `carefulness bench --transport`, in its own process (so it has its own DDS profile)."""

from __future__ import annotations

import sys
import time

from carefulness_ros.benchmark.transport import hop_qos


def publish_hops(size: int, reliability: str, count: int, rate_hz: float) -> None:
    """Publish `count` messages of `size` bytes at `rate_hz` once a subscriber has matched."""
    from rclpy.node import Node
    from sensor_msgs.msg import Image

    from carefulness_ros.ros.convert import to_time
    from carefulness_ros.ros.spin import spinning

    with spinning(lambda context: Node("carefulness_hop_pub", context=context), ["hop"]) as node:
        pub = node.create_publisher(Image, "carefulness_bench/hop", hop_qos(reliability == "reliable"))
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                raise SystemExit("no subscriber matched within 30 s")
            time.sleep(0.02)
        time.sleep(1.0)  # Fast DDS drops best-effort samples sent right after matching
        data = bytes(size)
        start = time.monotonic()
        for i in range(count):
            msg = Image(height=1, width=size, encoding="mono8", step=size)
            msg.data = data
            msg.header.stamp = to_time(node.get_clock().now().nanoseconds)
            pub.publish(msg)
            time.sleep(max(0.0, start + (i + 1) / rate_hz - time.monotonic()))
        time.sleep(0.5)


if __name__ == "__main__":  # started by transport._hop()
    if len(sys.argv) != 5 or sys.argv[2] not in ("reliable", "best_effort"):
        raise SystemExit("usage: python -m carefulness_ros.benchmark.hop_publisher BYTES reliable|best_effort COUNT HZ")
    publish_hops(int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
