"""One DDS hop between two processes per message size, QoS and Fast DDS profile."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from carefulness_ros.benchmark.errors import BenchError
from carefulness_ros.benchmark.stats import percentile

LARGE_FRAMES_PROFILE = Path(__file__).resolve().parents[2] / "launch_scripts" / "fastdds_large_frames.xml"
TRANSPORT_SIZES = (230_400, 307_200, 614_400, 921_600)  # bgr8 320x240, half-float flow, float32 flow, bgr8 640x480


def measure_transport(sizes: tuple[int, ...] = TRANSPORT_SIZES, count: int = 120, rate_hz: float = 15.0,
                      log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """One hop between two processes per message size, reliable and best effort, without and with the
    large-frames Fast DDS profile on the publishing side: delivered fraction and arrival − stamp."""
    rows = []
    for size in sizes:
        for reliable in (True, False):
            for profile in (None, LARGE_FRAMES_PROFILE):
                row = _hop(size, reliable, profile, count, rate_hz)
                log(f"{size:>8} B {'reliable' if reliable else 'best effort':<11} "
                    f"{'large-frames profile' if profile else 'Fast DDS defaults':<20} delivered "
                    f"{row['delivered']}/{count}, median {row['median_ms']:.2f} ms, p90 {row['p90_ms']:.2f} ms")
                rows.append(row)
    return rows


def hop_qos(reliable: bool) -> Any:
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=30,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)


def _hop(size: int, reliable: bool, profile: Path | None, count: int, rate_hz: float) -> dict[str, Any]:
    from rclpy.node import Node
    from sensor_msgs.msg import Image

    from carefulness_ros.io.images import stamp_ns
    from carefulness_ros.ros.spin import spinning

    env = dict(os.environ)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if profile is not None:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    ages: list[float] = []
    with spinning(lambda context: Node("carefulness_hop_sub", context=context), ["hop"]) as node:
        def on_msg(msg: Any) -> None:
            ages.append((node.get_clock().now().nanoseconds - stamp_ns(msg.header)) / 1e6)

        node.create_subscription(Image, "carefulness_bench/hop", on_msg, hop_qos(reliable))
        try:
            peer = subprocess.run([sys.executable, "-m", "carefulness_ros.benchmark.hop_publisher", str(size),
                                   "reliable" if reliable else "best_effort", str(count), str(rate_hz)],
                                  check=False, env=env, capture_output=True, text=True, timeout=120)
        except subprocess.TimeoutExpired:
            raise BenchError("the publishing process did not finish within 120 s") from None
        if peer.returncode != 0:
            last = (peer.stderr.strip().splitlines() or ["no message"])[-1]
            raise BenchError(f"the publishing process failed: {last}")
        time.sleep(0.5)  # the last messages in flight
    return {"bytes": size, "reliable": reliable, "profile": profile is not None, "sent": count,
            "delivered": len(ages), "median_ms": percentile(ages, 50), "p90_ms": percentile(ages, 90)}
