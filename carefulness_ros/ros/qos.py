"""QoS profiles, named once (best-effort sensor data for the camera, reliable downstream), and the camera topics."""

from __future__ import annotations

from typing import Any

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from carefulness_ros.ros.graph import CAMERA_TOPIC, RELIABILITIES

# camera_reliability parameter values
CAMERA_RELIABILITY = dict(zip(RELIABILITIES, (ReliabilityPolicy.BEST_EFFORT, ReliabilityPolicy.RELIABLE), strict=True))


def camera_topic(node: Any, transport: str) -> str:
    """The topic `transport` uses for the node's camera: the base topic (remapped) or a sub-topic of it."""
    base = node.resolve_topic_name(CAMERA_TOPIC)
    return base if transport == "raw" else f"{base.rstrip('/')}/{transport}"


def camera_in(depth: int = 1, reliability: str = "best_effort") -> QoSProfile:
    """Camera input, holding `depth` frames that arrive while the node's callback is busy: best effort, what camera
    drivers publish (and a reliable publisher serves too), or reliable, for a driver that publishes large frames
    reliably (their fragments are then resent instead of the frame being lost; a best-effort driver serves
    nothing to it)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=CAMERA_RELIABILITY[reliability],
                      durability=DurabilityPolicy.VOLATILE)


# Depth 1: the newest frame wins.
CAMERA_IN = camera_in(1)
# What the camera source publishes: the standard sensor-data profile.
CAMERA_OUT = qos_profile_sensor_data
# Pipeline topics between our nodes: reliable, a few samples of slack.
STAGE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=30, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
# Labels: reliable, keep last 50 (>= 10 as promised to subscribers).
LABELS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
# Debug images and plots: best effort, never slow the pipeline.
DEBUG = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2, reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.VOLATILE)
